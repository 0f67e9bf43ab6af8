"""collect (round 0): scripted demonstrations into data/demo (episodes/*.mcap + manifest.parquet):
each demonstrated state once per collect_demo.strategies entry (attempt k follows the k-th)."""

from __future__ import annotations

from pathlib import Path

from pave_core.collect import CollectSettings, EnvSpec, EpisodeJob, ExpertSpec, SimEnvSpec, collect_to_artifact
from pave_core.config import ClusterParams, CollectRolloutsParams, SimParams
from pave_core.episodes.splits import init_state_ids
from pave_core.ray_backend import RayBackend
from pave_core.runtime import device_type
from stages.common import DATA_ROOT, artifact_dir, existing_output, stage_params

READS = ("sim", "collect_demo", "cluster")


def settings_for(sim: SimParams, config_hash: str, env: EnvSpec | None = None, all_frames: bool = True,
                 rollouts: CollectRolloutsParams | None = None) -> CollectSettings:
    """Collection settings of params.sim: the plain simulator unless ``env`` is given; evolution
    rollouts (``rollouts``) bring their simulated-correction settings."""
    corrections = {} if rollouts is None else {"correct_after": rollouts.correct_after,
                                                "correct_min_progress": rollouts.correct_min_progress}
    return CollectSettings(env=env or SimEnvSpec(sim.image_size), config_hash=config_hash,
                           horizons={task: sim.task_horizon(task) for task in sim.tasks}, all_frames=all_frames,
                           **corrections)


def rollout_backend(cluster: ClusterParams, workers: int, device: str) -> RayBackend | None:
    """None for local worker processes; for Ray, a local instance of ``workers`` CPUs unless
    cluster.address names one, and with a policy on CUDA a share of a GPU per task."""
    if cluster.backend == "local":
        return None
    return RayBackend(address=cluster.address, max_retries=cluster.max_retries, num_cpus=workers,
                      gpus_per_task=1.0 / workers if device_type(device) == "cuda" else 0.0)


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    """Round 0 only (the CLI sends later rounds to another module)."""
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("rollouts", round, data_root)
    if existing_output(dest, chash) is not None:
        return dest
    sim = params.sim
    demo = params.collect_demo
    jobs = [EpisodeJob(task, state, "demo", 0, attempt, strategy)
            for task in sim.tasks for state in init_state_ids("demo", demo.episodes_per_task)
            for attempt, strategy in enumerate(demo.strategies)]
    workers = params.collect_demo.workers
    return collect_to_artifact(dest, jobs, ExpertSpec(), settings_for(sim, chash), workers=workers, stage="collect",
                               round=0, backend=rollout_backend(params.cluster, workers, "cpu"))
