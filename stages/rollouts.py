"""collect (round r >= 1): rollouts of round r-1's actor, positive condition, on fresh initial
states of the evolution split (collect_rollouts.attempts_per_state rollouts from each), into
data/r<r>/rollouts (episodes/*.mcap + manifest.parquet); with collect_rollouts.correct_after, a
stalled rollout is finished by the scripted expert (correction steps)."""

from __future__ import annotations

from pathlib import Path

from pave_core.artifacts import open_artifact
from pave_core.collect import EpisodeJob, collect_to_artifact
from pave_core.config import CollectRolloutsParams
from pave_core.episodes.splits import init_state_ids
from pave_core.policy import PolicySpec
from stages.collect import rollout_backend, settings_for
from stages.common import (DATA_ROOT, artifact_dir, existing_output, runtime_lineage, stage_params,
                           stage_runtime)

READS = ("sim", "collect_rollouts", "runtime", "cluster")


def rollout_jobs(tasks: list[str], round: int, rollouts: CollectRolloutsParams) -> list[EpisodeJob]:
    """Round r's episodes: attempts_per_state from each state of the r-th block of evolution
    initial states, so rounds never repeat a state."""
    states = rollouts.episodes_per_task // rollouts.attempts_per_state
    return [EpisodeJob(task, state, "evolution", round, attempt)
            for task in tasks for state in init_state_ids("evolution", states, (round - 1) * states)
            for attempt in range(rollouts.attempts_per_state)]


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("rollouts", round, data_root)
    actor = open_artifact(artifact_dir("actor", round - 1, data_root), kind="actor")
    if existing_output(dest, chash, [actor]) is not None:
        return dest
    rollouts, sim = params.collect_rollouts, params.sim
    actor.verify()  # workers load the checkpoint by path: check every byte first
    jobs = rollout_jobs(sim.tasks, round, rollouts)
    spec = PolicySpec(actor_dir=str(actor.path), policy_version=actor.meta["policy_version"],
                      execute_steps=rollouts.execute_steps, condition="positive", seed=rollouts.seed,
                      action_noise=rollouts.action_noise, action_noise_scale=rollouts.action_noise_scale,
                      action_noise_hold=rollouts.action_noise_hold, guidance=rollouts.guidance,
                      device=params.runtime.device, precision=params.runtime.precision)
    return collect_to_artifact(dest, jobs, spec, settings_for(sim, chash, rollouts=rollouts),
                               workers=rollouts.workers, stage="collect", round=round, inputs=[actor],
                               backend=rollout_backend(params.cluster, rollouts.workers, params.runtime.device),
                               extra=runtime_lineage(stage_runtime(params)))
