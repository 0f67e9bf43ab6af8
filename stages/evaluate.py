"""evaluate: roll an actor out on the held-out split; episodes + manifest, and metrics.json for DVC."""

from __future__ import annotations

import json
from pathlib import Path

from pave_core.artifacts import open_artifact, write_bytes_atomic
from pave_core.collect import CollectSettings, EpisodeJob, SimEnvSpec, collect_to_artifact
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.splits import init_state_ids
from pave_core.evaluation import success_metrics
from pave_core.policy import PolicySpec
from stages.common import DATA_ROOT, existing_output, stage_params

READS = ("sim", "evaluate")
METRICS_FILE = "metrics.json"


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = data_root / f"r{round}" / "eval"
    actor = open_artifact(data_root / f"r{round}" / "actor", kind="actor")
    evaluation = existing_output(dest, chash)
    if evaluation is None:
        actor.verify()  # workers load the checkpoint by path: check every byte first
        ev, sim = params.evaluate, params.sim
        jobs = [EpisodeJob(task, state, "heldout", round)
                for task in sim.tasks for state in init_state_ids("heldout", ev.episodes_per_task)]
        spec = PolicySpec(actor_dir=str(actor.path), policy_version=actor.meta["policy_version"],
                          execute_steps=ev.execute_steps, condition=ev.condition, seed=ev.seed)
        settings = CollectSettings(env=SimEnvSpec(sim.image_size), config_hash=chash,
                                   horizons={task: sim.task_horizon(task) for task in sim.tasks})
        collect_to_artifact(dest, jobs, spec, settings, workers=ev.workers, stage="evaluate",
                            round=round, inputs=[actor])
        evaluation = open_artifact(dest, kind="collection")
    metrics = success_metrics(read_manifest(evaluation, "heldout"))
    metrics["artifact"] = evaluation.hash
    write_bytes_atomic(data_root / f"r{round}" / METRICS_FILE,
                       (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    print(json.dumps(metrics["success_rate"], sort_keys=True))
    return dest
