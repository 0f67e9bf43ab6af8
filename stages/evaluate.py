"""evaluate: roll an actor out on the held-out split; episodes + manifest, and metrics.json for DVC."""

from __future__ import annotations

import json
from pathlib import Path

from pave_core.artifacts import open_artifact, write_bytes_atomic
from pave_core.collect import EpisodeJob, collect_to_artifact
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.splits import init_state_ids
from pave_core.evaluation import success_metrics
from pave_core.policy import PolicySpec
from stages.collect import settings_for
from stages.common import DATA_ROOT, artifact_dir, existing_output, stage_params

READS = ("sim", "evaluate")
METRICS_FILE = "metrics.json"
SUCCESS_FILE = "success.json"  # success per round so far, chained round by round, for `dvc plots`


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("eval", round, data_root)
    actor = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    evaluation = existing_output(dest, chash, [actor])
    if evaluation is None:
        actor.verify()  # workers load the checkpoint by path: check every byte first
        ev, sim = params.evaluate, params.sim
        jobs = [EpisodeJob(task, state, "heldout", round)
                for task in sim.tasks for state in init_state_ids("heldout", ev.episodes_per_task)]
        spec = PolicySpec(actor_dir=str(actor.path), policy_version=actor.meta["policy_version"],
                          execute_steps=ev.execute_steps, condition=ev.condition, seed=ev.seed)
        collect_to_artifact(dest, jobs, spec, settings_for(sim, chash), workers=ev.workers, stage="evaluate",
                            round=round, inputs=[actor])
        evaluation = open_artifact(dest, kind="collection")
    metrics = success_metrics(read_manifest(evaluation, "heldout"))
    metrics["artifact"] = evaluation.hash
    write_bytes_atomic(data_root / f"r{round}" / METRICS_FILE,
                       (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    history = json.loads((data_root / f"r{round - 1}" / SUCCESS_FILE).read_text()) if round > 0 else []
    history.append({"round": round, "mean": metrics["mean_success_rate"], **metrics["success_rate"]})
    write_bytes_atomic(data_root / f"r{round}" / SUCCESS_FILE, (json.dumps(history, indent=2) + "\n").encode())
    print(json.dumps(metrics["success_rate"], sort_keys=True))
    return dest
