"""conditions (round r >= 1): test-condition sensitivity (Table 8). The round's actor on the first
conditions.episodes_per_task states per task of the evaluation split under each advantage
condition, positive, negative and null, on the same states (each under evaluate.guidance): if the
labels carry signal and the actor reads its condition, positive > null > negative. What the actor
does under each label (success, steps to success, the share of each strategy it follows:
pave_core/evaluation.py) is how the project says whether the condition is used.

The condition evaluate already ran under is read from that evaluation (the same actor, states,
noise seed and horizon give the same episodes); the other two are rolled out into
data/r<R>/conditions/<condition>/. data/r<R>/conditions.json: success per condition and the
paired differences with their standard errors; data/r<R>/condition_outcomes.json: each episode's
success per condition, for statistics across seeds."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl

from pave_core.artifacts import open_artifact, sha256_json, write_bytes_atomic
from pave_core.collect import keep_simulators
from pave_core.config import config_hash
from pave_core.episodes.manifest import read_manifest
from pave_core.evaluation import success_metrics
from pave_core.stats import paired_difference
from stages.common import DATA_ROOT, StageError, artifact_dir, require_made_from, stage_params
from stages.evaluate import READS as EVALUATE_READS
from stages.evaluate import episode_outcomes, evaluation_jobs, evaluation_rollouts

READS = ("sim", "evaluate", "runtime", "cluster", "conditions")
CONDITIONS = ("positive", "negative", "null")
CONDITIONS_FILE = "conditions.json"
CONDITION_OUTCOMES_FILE = "condition_outcomes.json"


def _flat(outcomes: dict[str, dict[str, int]]) -> dict[tuple[str, str], int]:
    return {(task, state): success for task, states in outcomes.items() for state, success in states.items()}


def paired_contrasts(outcomes: dict[str, dict[str, dict[str, int]]]) -> dict[str, dict]:
    """positive - negative and positive - null, over all tasks' states and per task (points)."""
    contrasts = {}
    for other in ("negative", "null"):
        a, b = _flat(outcomes["positive"]), _flat(outcomes[other])
        overall = paired_difference(a, b)
        per_task = {task: round(100 * paired_difference({k: v for k, v in a.items() if k[0] == task},
                                                        {k: v for k, v in b.items() if k[0] == task}).mean, 2)
                    for task in sorted(outcomes["positive"])}
        contrasts[f"positive_minus_{other}"] = {"points": round(100 * overall.mean, 2),
                                                "se_points": round(100 * overall.se, 2), "per_task": per_task}
    return contrasts


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    ev, count = params.evaluate, params.conditions.episodes_per_task
    if count > ev.episodes_per_task:
        raise StageError(f"conditions.episodes_per_task ({count}) exceeds evaluate.episodes_per_task "
                         f"({ev.episodes_per_task}): the states must be the evaluation's first ones")
    actor = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    evaluation = open_artifact(artifact_dir("eval", round, data_root), kind="collection")
    require_made_from(evaluation, actor)
    if evaluation.config_hash != config_hash(params, EVALUATE_READS):
        raise StageError(f"{evaluation.path}: evaluated with other sim/evaluate/runtime/cluster params; rerun `dvc repro`")
    jobs = evaluation_jobs(params.sim.tasks, count, round, ev.split)
    root = artifact_dir("conditions", round, data_root)
    root.mkdir(parents=True, exist_ok=True)  # dvc tracks the folder even when nothing is rolled out
    metrics, outcomes = {}, {}
    with keep_simulators():  # the two roll-outs share one simulator per task when run in this process
        for condition in CONDITIONS:
            if condition == ev.condition:
                states = pl.DataFrame({"task": [j.task for j in jobs],
                                       "init_state_id": [j.init_state_id for j in jobs]})
                manifest = read_manifest(evaluation, ev.split).join(states, on=["task", "init_state_id"], how="semi")
                source = evaluation
            else:
                source = evaluation_rollouts(root / condition, round, actor, params, sha256_json([chash, condition]),
                                             jobs, stage="conditions", condition=condition,
                                             desc=f"condition {condition}")
                manifest = read_manifest(source, ev.split)
            if manifest.height != len(jobs):
                raise StageError(f"{source.path}: holds {manifest.height} of the {len(jobs)} episodes to compare")
            outcomes[condition] = episode_outcomes(manifest)
            metrics[condition] = {**success_metrics(manifest), "artifact": source.hash}
    summary = {"split": ev.split, "episodes_per_task": count, "execute_steps": ev.execute_steps,
               "guidance": ev.guidance,
               "conditions": metrics, **paired_contrasts(outcomes)}
    write_bytes_atomic(data_root / f"r{round}" / CONDITIONS_FILE,
                       (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode())
    write_bytes_atomic(data_root / f"r{round}" / CONDITION_OUTCOMES_FILE,
                       (json.dumps(outcomes, indent=2, sort_keys=True) + "\n").encode())
    print(json.dumps({c: m["mean_success_rate"] for c, m in metrics.items()}
                     | {k: v["points"] for k, v in summary.items() if k.startswith("positive_minus")}))
    return root
