"""evaluate: roll an actor out on the evaluation split (evaluate.split: heldout for the report, dev
for tuning); episodes + manifest, a few GIFs, metrics.json for DVC (success per task, with the
split, condition and execution horizon it was measured under) and outcomes.json (each episode's
success, for paired statistics) in data/r<R>/.

``--split dev`` evaluates on the dev states whatever params.yaml says, into data/r<R>/eval-dev/
with metrics-dev.json and outcomes-dev.json beside it: the DVC outputs are left alone.
``--manifest FILE`` (CSV or Parquet with columns ``task, init_state_id``, states of the split only)
evaluates a user's own episode list instead, into data/r<R>/eval-<name>-<hash>/ with
metrics-<name>-<hash>.json. ``--blind`` evaluates the blind control's actor into data/blind/."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl

from pave_core.artifacts import Artifact, ArtifactWriter, open_artifact, sha256_json, write_bytes_atomic
from pave_core.collect import EnvSpec, EpisodeJob, collect_to_artifact
from pave_core.config import EvaluateParams, Params, config_hash, parse_params
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.splits import SPLIT_BLOCK, SplitIsolationError, init_state_ids, split_of
from pave_core.evaluation import success_metrics
from pave_core.media import write_episode_gif
from pave_core.policy import PolicySpec
from pave_core.sim.tasks import LIBERO_FIXED_STATES, get_task
from stages.collect import rollout_backend, settings_for
from stages.common import (DATA_ROOT, StageError, artifact_dir, existing_output, runtime_lineage,
                           stage_params, stage_runtime)

READS = ("sim", "evaluate", "runtime", "cluster")
METRICS_FILE = "metrics.json"
OUTCOMES_FILE = "outcomes.json"
SUCCESS_FILE = "success.json"  # success per round so far, chained round by round, for `dvc plots`


def evaluation_jobs(tasks: list[str], episodes_per_task: int, round: int, split: str) -> list[EpisodeJob]:
    """The first ``episodes_per_task`` states of ``split`` (heldout or dev) of every task."""
    return [EpisodeJob(task, state, split, round) for task in tasks
            for state in init_state_ids(split, episodes_per_task)]


def manifest_jobs(path: Path, round: int, tasks: list[str], split: str) -> list[EpisodeJob]:
    """A user's (task, init_state_id) list, refused unless every state is one of ``split`` of a task
    that params.sim runs."""
    table = pl.read_parquet(path) if path.suffix == ".parquet" else pl.read_csv(path)
    missing = {"task", "init_state_id"} - set(table.columns)
    if missing:
        raise StageError(f"{path}: needs columns task and init_state_id (missing {sorted(missing)})")
    try:
        table = table.with_columns(pl.col("init_state_id").cast(pl.Int64, strict=True))
    except pl.exceptions.PolarsError:
        raise StageError(f"{path}: init_state_id must hold integers") from None
    jobs = []
    for row in table.select("task", "init_state_id").unique(maintain_order=True).iter_rows(named=True):
        if row["task"] not in tasks:
            raise StageError(f"{path}: task {row['task']!r} is not one of sim.tasks {sorted(tasks)}")
        if split_of(row["init_state_id"]) != split:
            raise SplitIsolationError(f"{path}: init_state_id {row['init_state_id']} of {row['task']} is from "
                                      f"split {split_of(row['init_state_id'])!r}; this evaluation reads only {split}")
        offset = row["init_state_id"] % SPLIT_BLOCK
        if split == "heldout" and get_task(row["task"]).family == "libero" and offset >= LIBERO_FIXED_STATES:
            raise StageError(f"{path}: init_state_id {row['init_state_id']} of {row['task']} is held-out state "
                             f"{offset}, but a LIBERO task has {LIBERO_FIXED_STATES} (offsets 0..{LIBERO_FIXED_STATES - 1})")
        jobs.append(EpisodeJob(row["task"], row["init_state_id"], split, round))
    if not jobs:
        raise StageError(f"{path}: no episodes listed")
    return jobs


def evaluation_rollouts(dest: Path, round: int, actor: Artifact, params: Params, chash: str,
                        jobs: list[EpisodeJob], env: EnvSpec | None = None, stage: str = "evaluate",
                        condition: str | None = None, desc: str = "evaluate") -> Artifact:
    """The actor on ``jobs`` (resumable) under evaluate.condition (or ``condition``), in the plain
    simulator or in ``env`` (a perturbed one)."""
    evaluation = existing_output(dest, chash, [actor])
    if evaluation is not None:
        return evaluation
    actor.verify()  # workers load the checkpoint by path: check every byte first
    ev, sim = params.evaluate, params.sim
    spec = PolicySpec(actor_dir=str(actor.path), policy_version=actor.meta["policy_version"],
                      execute_steps=ev.execute_steps, condition=condition or ev.condition, seed=ev.seed,
                      guidance=ev.guidance, device=params.runtime.device, precision=params.runtime.precision)
    collect_to_artifact(dest, jobs, spec, settings_for(sim, chash, env, ev.all_frames), workers=ev.workers,
                        stage=stage, round=round, inputs=[actor], desc=desc,
                        backend=rollout_backend(params.cluster, ev.workers, params.runtime.device),
                        extra=runtime_lineage(stage_runtime(params)))
    return open_artifact(dest, kind="collection")


def write_gifs(dest: Path, evaluation: Artifact, per_task: int, round: int, chash: str, split: str) -> None:
    """The first ``per_task`` episodes of each task as GIFs named by episode and outcome."""
    if existing_output(dest, chash, [evaluation]) is not None:
        return
    manifest = read_manifest(evaluation, split).sort("episode_id")
    # not group_by().head(): at 0 it returns one row of nulls per task (polars 2.2)
    chosen = manifest.filter(pl.int_range(pl.len()).over("task") < per_task)
    with ArtifactWriter(dest, kind="media", stage="evaluate", round=round, config_hash=chash,
                        inputs=[evaluation]) as tmp:
        for row in chosen.iter_rows(named=True):
            write_episode_gif(evaluation.path / row["file"], tmp / f"{row['episode_id']}-{row['outcome']}.gif")


def episode_outcomes(manifest: pl.DataFrame) -> dict[str, dict[str, int]]:
    """Each episode's success (1) or not (0), by task and initial state: what paired statistics
    across policies and seeds match on (pave_core/stats.py)."""
    outcomes: dict[str, dict[str, int]] = {}
    for row in manifest.sort("task", "init_state_id").iter_rows(named=True):
        outcomes.setdefault(row["task"], {})[str(row["init_state_id"])] = int(row["outcome"] == "success")
    return outcomes


def write_metrics(evaluation: Artifact, out: Path, evaluate: EvaluateParams) -> dict:
    """Success statistics of an evaluation, with its artifact hash and what it was measured under,
    as JSON at ``out`` (metrics*.json), and each episode's outcome beside it (outcomes*.json)."""
    manifest = read_manifest(evaluation, evaluate.split)
    metrics = {**success_metrics(manifest), "artifact": evaluation.hash, "split": evaluate.split,
               "condition": evaluate.condition, "guidance": evaluate.guidance, "execute_steps": evaluate.execute_steps}
    write_bytes_atomic(out, (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    write_bytes_atomic(out.with_name(out.name.replace("metrics", "outcomes", 1)),
                       (json.dumps(episode_outcomes(manifest), indent=2, sort_keys=True) + "\n").encode())
    print(json.dumps(metrics["success_rate"], sort_keys=True))
    return metrics


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT, manifest: Path | None = None,
        blind: bool = False, split: str | None = None) -> Path:
    """``blind``: the blind control's actor (data/blind), which has no success history over rounds.
    ``split``: evaluate on this split instead of evaluate.split, beside the DVC outputs."""
    params, chash = stage_params(params_file, READS)
    suffix = ""
    if split is not None and split != params.evaluate.split:
        # validated again: the config's checks depend on the split (LIBERO's 50 fixed held-out states)
        params = parse_params({**params.model_dump(), "evaluate": {**params.evaluate.model_dump(), "split": split}},
                              f"{params_file} with --split {split}")
        chash, suffix = config_hash(params, READS), f"-{split}"
    ev = params.evaluate
    jobs = manifest_jobs(manifest, round, params.sim.tasks, ev.split) if manifest is not None else None
    actor = open_artifact(artifact_dir("actor", round, data_root, blind), kind="actor")
    if jobs is not None:
        chash = sha256_json([chash, [(j.task, j.init_state_id) for j in jobs]])
        name = f"{manifest.stem}-{chash[:8]}"
        evaluation = evaluation_rollouts(artifact_dir(f"eval-{name}", round, data_root, blind), round, actor,
                                         params, chash, jobs)
        out = artifact_dir(f"metrics-{name}.json", round, data_root, blind)
        write_metrics(evaluation, out, ev)
        return out
    jobs = evaluation_jobs(params.sim.tasks, ev.episodes_per_task, round, ev.split)
    dest = artifact_dir(f"eval{suffix}", round, data_root, blind)
    evaluation = evaluation_rollouts(dest, round, actor, params, chash, jobs)
    metrics = write_metrics(evaluation, artifact_dir(f"metrics{suffix}.json", round, data_root, blind), ev)
    if suffix:  # a side evaluation: no GIFs, no success history
        return dest
    write_gifs(artifact_dir("media", round, data_root, blind), evaluation, ev.gifs_per_task, round, chash, ev.split)
    if blind:
        return dest
    history = json.loads((data_root / f"r{round - 1}" / SUCCESS_FILE).read_text()) if round > 0 else []
    history.append({"round": round, "mean": metrics["mean_success_rate"], **metrics["success_rate"]})
    write_bytes_atomic(data_root / f"r{round}" / SUCCESS_FILE, (json.dumps(history, indent=2) + "\n").encode())
    return dest
