"""collect: scripted demonstrations (round 0) into data/demo (episodes/*.mcap + manifest.parquet)."""

from __future__ import annotations

from pathlib import Path

from pave_core.collect import CollectSettings, EpisodeJob, ExpertSpec, SimEnvSpec, collect_to_artifact
from pave_core.episodes.splits import init_state_ids
from stages.common import DATA_ROOT, StageError, existing_output, stage_params

READS = ("sim", "collect_demo")


def demo_jobs(tasks: list[str], episodes_per_task: int) -> list[EpisodeJob]:
    return [EpisodeJob(task, state, "demo", 0)
            for task in tasks for state in init_state_ids("demo", episodes_per_task)]


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    if round != 0:
        raise StageError(f"collect --round {round}: evolution rollouts need an actor, which this "
                         "version does not train yet; only --round 0 (demonstrations) runs")
    params, chash = stage_params(params_file, READS)
    dest = data_root / "demo"
    if existing_output(dest, chash) is not None:
        return dest
    sim = params.sim
    settings = CollectSettings(env=SimEnvSpec(sim.image_size), config_hash=chash,
                               horizons={task: sim.task_horizon(task) for task in sim.tasks})
    jobs = demo_jobs(sim.tasks, params.collect_demo.episodes_per_task)
    return collect_to_artifact(dest, jobs, ExpertSpec(), settings,
                               workers=params.collect_demo.workers, stage="collect", round=0)
