"""evaluate: roll an actor out on the held-out split; episodes + manifest, a few GIFs, and
metrics.json for DVC (data/r<R>/eval, data/r<R>/media, data/r<R>/metrics.json)."""

from __future__ import annotations

import json
from pathlib import Path

from pave_core.artifacts import Artifact, ArtifactWriter, open_artifact, write_bytes_atomic
from pave_core.collect import EnvSpec, EpisodeJob, collect_to_artifact
from pave_core.config import Params
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.splits import init_state_ids
from pave_core.evaluation import success_metrics
from pave_core.media import write_episode_gif
from pave_core.policy import PolicySpec
from stages.collect import settings_for
from stages.common import DATA_ROOT, artifact_dir, existing_output, stage_params

READS = ("sim", "evaluate")
METRICS_FILE = "metrics.json"
SUCCESS_FILE = "success.json"  # success per round so far, chained round by round, for `dvc plots`


def held_out_rollouts(dest: Path, round: int, actor: Artifact, params: Params, chash: str,
                      episodes_per_task: int, env: EnvSpec | None = None, stage: str = "evaluate") -> Artifact:
    """The actor on the first ``episodes_per_task`` held-out states of every task (resumable),
    in the plain simulator or in ``env`` (a perturbed one)."""
    evaluation = existing_output(dest, chash, [actor])
    if evaluation is not None:
        return evaluation
    actor.verify()  # workers load the checkpoint by path: check every byte first
    ev, sim = params.evaluate, params.sim
    jobs = [EpisodeJob(task, state, "heldout", round)
            for task in sim.tasks for state in init_state_ids("heldout", episodes_per_task)]
    spec = PolicySpec(actor_dir=str(actor.path), policy_version=actor.meta["policy_version"],
                      execute_steps=ev.execute_steps, condition=ev.condition, seed=ev.seed)
    collect_to_artifact(dest, jobs, spec, settings_for(sim, chash, env), workers=ev.workers, stage=stage,
                        round=round, inputs=[actor])
    return open_artifact(dest, kind="collection")


def write_gifs(dest: Path, evaluation: Artifact, per_task: int, round: int, chash: str) -> None:
    """The first ``per_task`` episodes of each task as GIFs named by episode and outcome."""
    if existing_output(dest, chash, [evaluation]) is not None:
        return
    manifest = read_manifest(evaluation, "heldout").sort("episode_id")
    chosen = manifest.group_by("task", maintain_order=True).head(per_task)
    with ArtifactWriter(dest, kind="media", stage="evaluate", round=round, config_hash=chash,
                        inputs=[evaluation]) as tmp:
        for row in chosen.iter_rows(named=True):
            write_episode_gif(evaluation.path / row["file"], tmp / f"{row['episode_id']}-{row['outcome']}.gif")


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("eval", round, data_root)
    actor = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    evaluation = held_out_rollouts(dest, round, actor, params, chash, params.evaluate.episodes_per_task)
    write_gifs(artifact_dir("media", round, data_root), evaluation, params.evaluate.gifs_per_task, round, chash)
    metrics = success_metrics(read_manifest(evaluation, "heldout"))
    metrics["artifact"] = evaluation.hash
    write_bytes_atomic(data_root / f"r{round}" / METRICS_FILE,
                       (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    history = json.loads((data_root / f"r{round - 1}" / SUCCESS_FILE).read_text()) if round > 0 else []
    history.append({"round": round, "mean": metrics["mean_success_rate"], **metrics["success_rate"]})
    write_bytes_atomic(data_root / f"r{round}" / SUCCESS_FILE, (json.dumps(history, indent=2) + "\n").encode())
    print(json.dumps(metrics["success_rate"], sort_keys=True))
    return dest
