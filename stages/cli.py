"""`pave-stage`: one command per DVC stage, plus `show` and `verify` for any artifact."""

from __future__ import annotations

import contextlib
import importlib
import time
from pathlib import Path

import typer
import yaml

from pave_core.episodes.lerobot_v3 import DEFAULT_ID_OFFSET, DEFAULT_VCODEC, PRESETS
from stages.common import DATA_ROOT, StageError, artifact_dir, one_line_errors
from stages.plan import dvc_stage, record_timing

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Run one PAVE pipeline stage (what dvc.yaml calls), or inspect artifacts.")

PARAMS = typer.Option(Path("params.yaml"), "--params", help="params file to read")
ROUND = typer.Option(0, "--round", min=0, help="round: 0 = demonstrations / base actor")
BLIND = typer.Option(False, "--blind", help="the blind control (proprio only, data/blind) instead of the base actor; "
                                            "round 0 only")


# command -> (stage module of round 0, stage module of rounds >= 1, help); each module's
# run(round, params_file) is what dvc.yaml calls through `pave-stage COMMAND --round R`.
ROUND_STAGES = {
    "collect": ("collect", "rollouts", "Collect episodes: scripted demos (round 0) or rollouts of the previous round's actor."),
    "encode": ("encode", "encode", "Frozen features and paired transition targets of a collection (once per frame)."),
    "pool": ("pool", "pool", "The cumulative pool D_<=r: the previous pool plus this round's rollout features."),
    "critic": (None, "critic", "A fresh value critic on the pool; its values V(s_t) and calibration."),
    "advantages": (None, "advantages", "N-step advantages of every pooled step (advantages.parquet)."),
    "relabel": (None, "relabel", "Positive/negative/null labels of the pool and the demos (labels.parquet)."),
    "robustness": ("robustness", "robustness", "The round's actor under each perturbation dimension; data/r<R>/robustness.json."),
    "conditions": (None, "conditions", "The round's actor under positive, negative and null on the same states (Table 8)."),
}


@contextlib.contextmanager
def _timed(command: str, round: int = 0, blind: bool = False):
    """Append the stage's wall time to data/timings.jsonl when it succeeds (the rates of `plan`)."""
    start = time.perf_counter()
    yield
    record_timing(dvc_stage(command, round, blind), time.perf_counter() - start, DATA_ROOT)


def _round_command(name: str, base: str | None, later: str, doc: str) -> None:
    def command(round: int = ROUND, params: Path = PARAMS) -> None:
        module = base if round == 0 else later
        if module is None:
            raise StageError(f"{name} --round 0: there is no round-0 {name}; rounds start at 1")
        with _timed(name, round):
            typer.echo(importlib.import_module(f"stages.{module}").run(round, params))

    command.__doc__ = doc
    app.command(name)(one_line_errors(command))


for _name, (_base, _later, _doc) in ROUND_STAGES.items():
    _round_command(_name, _base, _later, _doc)


@app.command()
@one_line_errors
def actor(round: int = ROUND, params: Path = PARAMS, blind: bool = BLIND) -> None:
    """Train an actor: round 0 the base on demos; round r from the base on demos + labelled pool."""
    artifact_dir("actor", round, blind=blind)  # refuses --blind past round 0
    with _timed("actor", round, blind):
        if round == 0:
            from stages.actor import run

            typer.echo(run(0, params, blind=blind))
        else:
            from stages.evolve import run

            typer.echo(run(round, params))


@app.command()
@one_line_errors
def evaluate(round: int = ROUND, params: Path = PARAMS,
             manifest: Path = typer.Option(None, help="CSV/Parquet of (task, init_state_id) held-out states "
                                                      "to evaluate instead of the default manifest"),
             blind: bool = BLIND,
             split: str = typer.Option(None, help="dev or heldout: evaluate on this split instead of "
                                                  "evaluate.split, beside the DVC outputs (eval-dev/, metrics-dev.json)")) -> None:
    """Roll the round's actor out on evaluate.split; writes data/r<R>/metrics.json and outcomes.json."""
    from pave_core.episodes.splits import SplitIsolationError

    if split not in (None, "dev", "heldout"):
        raise SplitIsolationError(f"--split {split}: evaluation reads dev or heldout states only")
    side = manifest is not None or split is not None  # a side evaluation is no DVC stage: not timed
    with contextlib.nullcontext() if side else _timed("evaluate", round, blind):
        from stages.evaluate import run

        typer.echo(run(round, params, manifest=manifest, blind=blind, split=split))


@app.command()
@one_line_errors
def weights(params: Path = PARAMS) -> None:
    """Prepare the frozen encoder's weights once (data/r0/weights): random init, local folder or a package's."""
    with _timed("weights"):
        from stages.weights import run

        typer.echo(run(params))


@app.command()
@one_line_errors
def report(params: Path = PARAMS) -> None:
    """Write data/report/report.md and plots from the artifacts of rounds 0..rounds."""
    with _timed("report"):
        from stages.report import run

        run(params)


@app.command()
@one_line_errors
def plan(workspace: Path = typer.Option(Path("."), help="a DVC workspace: its dvc.yaml and params.yaml decide "
                                        "both the stages and their estimates (an experiment's temp copy, say)"),
         rates: Path = typer.Option(Path("docs/rates.json"), help="measured rates")) -> None:
    """Print the stages `dvc repro` will run, their outputs and time estimates (`make run` does first)."""
    from pave_core.config import load_params
    from stages.plan import Rates, render_plan, stages_to_run

    typer.echo(render_plan(stages_to_run(workspace), load_params(workspace / "params.yaml"), Rates.load(rates)))


@app.command("rates")
@one_line_errors
def measure_rates(
    run: list[Path] = typer.Option([Path(".")], help="a finished run's workspace (its params.yaml and data/); repeat "
                                   "for runs of other sizes, e.g. a smoke run and the first stages of `make run`"),
    out: Path = typer.Option(Path("docs/rates.json"), help="file to write"),
    finished_before: list[str] = typer.Option([], help="RUN=TIME: fit only RUN's stages that finished before TIME "
                                              "(UTC, ISO 8601, e.g. .=2026-12-24T04:00), so that its later ones "
                                              "check the rates out of sample (`scripts/docs.py plan-check` says "
                                              "which were fitted)"),
) -> None:
    """Rates per kind of stage and episode lengths of finished runs (data/timings.jsonl), for `plan`."""
    import json
    from datetime import datetime, timezone

    from pave_core.artifacts import write_bytes_atomic
    from pave_core.config import load_params
    from stages.plan import TIMINGS_FILE, calibrate

    for workspace in run:
        if not (workspace / DATA_ROOT / TIMINGS_FILE).is_file():
            raise StageError(f"{workspace / DATA_ROOT / TIMINGS_FILE}: no timed stages (run `dvc repro` there first)")
    before = {}
    for pair in finished_before:
        named, _, time = pair.rpartition("=")  # an ISO time has no "=", a path may
        workspace = next((w for w in run if named and w.resolve() == Path(named).resolve()), None)
        if workspace is None:
            raise StageError(f"--finished-before {pair!r}: {named!r} is none of the --run workspaces")
        try:
            when = datetime.fromisoformat(time)
        except ValueError:
            raise StageError(f"--finished-before {pair!r}: {time!r} is not an ISO 8601 time") from None
        before[workspace / DATA_ROOT] = (when if when.tzinfo else when.replace(tzinfo=timezone.utc)).timestamp()
    rates = calibrate([(workspace / DATA_ROOT, load_params(workspace / "params.yaml")) for workspace in run],
                      finished_before=before)
    write_bytes_atomic(out, (json.dumps(rates, indent=2, sort_keys=True) + "\n").encode())
    typer.echo(f"wrote {out} from {rates['stages_timed']} timed stages")


@app.command("params")
@one_line_errors
def compose_params(
    out: Path = typer.Option(Path("params.yaml"), help="file to write"),
    profile: str = typer.Option(None, help="a profile from conf/profile/, e.g. smoke"),
    overrides: list[str] = typer.Argument(None, help="Hydra overrides, e.g. rounds=5"),
) -> None:
    """Regenerate params.yaml from conf/ (what `dvc exp run -S` does), validated before writing."""
    from pave_core.artifacts import write_bytes_atomic
    from pave_core.config import compose_params_yaml, parse_params

    overrides = list(overrides or []) + ([f"profile={profile}"] if profile else [])
    text = compose_params_yaml("conf", overrides)
    parse_params(yaml.safe_load(text), str(out))
    write_bytes_atomic(out, text.encode())
    typer.echo(f"wrote {out}")


@app.command("import-lerobot")
@one_line_errors
def import_lerobot(
    src: Path = typer.Argument(..., help="a LeRobotDataset v3 folder (meta/info.json, data/, videos/)"),
    out: Path = typer.Argument(..., help="the collection artifact to write (must not exist)"),
    preset: str = typer.Option("libero", help=f"default keys: {' or '.join(PRESETS)} (openpi's LIBERO, our export)"),
    agentview_key: str = typer.Option(None, help="feature of the global camera (libero: image)"),
    wrist_key: str = typer.Option(None, help="feature of the wrist camera (libero: wrist_image)"),
    state_key: str = typer.Option(None, help="feature of the proprio (libero: state)"),
    action_key: str = typer.Option(None, help="feature of the 7-D action (libero: actions)"),
    state_layout: str = typer.Option(None, help="pave9 (ours) or libero8 (eef pos, axis-angle, gripper qpos 2)"),
    mirror: bool = typer.Option(None, "--mirror/--no-mirror",
                                help="mirror the images left-right (libero: yes, openpi's are ours mirrored)"),
    task: str = typer.Option(None, help="task name of every episode (default: the registered task with the "
                                        "source task string, else its slug)"),
    id_offset: int = typer.Option(DEFAULT_ID_OFFSET, min=0, help="first fresh demo id, counted into the demo block"),
) -> None:
    """Import a LeRobotDataset v3 (e.g. LIBERO's demos) as demo episodes + manifest (docs/lerobot.md)."""
    from dataclasses import replace

    from pave_core.episodes.lerobot_v3 import import_dataset

    if preset not in PRESETS:
        raise StageError(f"--preset {preset}: known presets are {', '.join(PRESETS)}")
    chosen = {"agentview": agentview_key, "wrist": wrist_key, "state": state_key, "action": action_key,
              "state_layout": state_layout, "mirror": mirror}
    keys = replace(PRESETS[preset], **{name: value for name, value in chosen.items() if value is not None})
    typer.echo(import_dataset(src, out, keys, task=task, id_offset=id_offset))


@app.command("export-lerobot")
@one_line_errors
def export_lerobot(
    episodes: Path = typer.Argument(..., help="a collection artifact, e.g. data/demo"),
    out: Path = typer.Argument(..., help="the LeRobotDataset v3 folder to write (must not exist)"),
    video: bool = typer.Option(False, help="cameras as MP4 videos instead of PNG images in the Parquet"),
    vcodec: str = typer.Option(DEFAULT_VCODEC, help="video encoder (PyAV's name), with --video"),
) -> None:
    """Export a collection as a LeRobotDataset v3 that LeRobot's tools open (docs/lerobot.md)."""
    from pave_core.episodes.lerobot_v3 import export_collection

    typer.echo(export_collection(episodes, out, video=video, vcodec=vcodec))


@app.command()
@one_line_errors
def show(path: Path = typer.Argument(..., help="an artifact dir or a file inside one"),
         head: int = typer.Option(5, help="rows of a Parquet file to print")) -> None:
    """Print an artifact's lineage and a summary of the file (Parquet: schema, rows, head)."""
    from pave_core.summary import describe

    typer.echo(describe(path, head=head))


@app.command()
@one_line_errors
def verify(path: Path = typer.Argument(DATA_ROOT, help="an artifact, or a folder to search")) -> None:
    """Re-hash every file of every artifact under PATH; exit 2 on any mismatch."""
    from pave_core.artifacts import ArtifactError, open_artifact
    from pave_core.summary import find_artifacts

    roots = find_artifacts(path)
    if not roots:
        raise StageError(f"{path}: no artifacts found")
    failures = 0
    for root in roots:
        try:
            artifact = open_artifact(root)
            artifact.verify()
            typer.echo(f"ok    {root}  ({len(artifact.files)} files, artifact {artifact.hash[:12]})")
        except ArtifactError as err:
            failures += 1
            typer.echo(f"FAIL  {err}")
    if failures:
        raise StageError(f"{failures} of {len(roots)} artifacts failed verification")


if __name__ == "__main__":  # `torchrun ... -m stages.cli actor --round 0` on several machines
    app()
