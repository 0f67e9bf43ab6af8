"""robustness: the round's actor on the held-out episodes under each perturbation dimension
(pave_core/sim/perturbations.py), one collection per dimension in data/r<R>/robustness/<dim>,
success per dimension and their average in data/r<R>/robustness.json (the paper's Table 3 shape)."""

from __future__ import annotations

import json
from pathlib import Path

from pave_core.artifacts import open_artifact, write_bytes_atomic
from pave_core.episodes.manifest import read_manifest
from pave_core.evaluation import success_metrics
from pave_core.sim.perturbations import PerturbedEnvSpec
from stages.common import DATA_ROOT, artifact_dir, stage_params
from stages.evaluate import evaluation_jobs, evaluation_rollouts

READS = ("sim", "evaluate", "runtime", "cluster", "robustness")
ROBUSTNESS_FILE = "robustness.json"


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    suite = params.robustness
    root = artifact_dir("robustness", round, data_root)
    root.mkdir(parents=True, exist_ok=True)  # dvc tracks the folder even when the suite is empty
    actor = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    dimensions = {}
    split = params.evaluate.split
    jobs = evaluation_jobs(params.sim.tasks, suite.episodes_per_task, round, split)
    for number, dimension in enumerate(suite.dimensions, 1):
        env = PerturbedEnvSpec(dimension, suite.strength, suite.seed, params.sim.image_size)
        collection = evaluation_rollouts(root / dimension, round, actor, params, chash, jobs, env, stage="robustness",
                                         desc=f"{dimension} ({number}/{len(suite.dimensions)})")
        dimensions[dimension] = {**success_metrics(read_manifest(collection, split)), "artifact": collection.hash}
    means = [d["mean_success_rate"] for d in dimensions.values()]
    metrics = {"dimensions": dimensions, "episodes_per_task": suite.episodes_per_task, "strength": suite.strength,
               "split": split,
               "average": float(f"{sum(means) / len(means):.4f}") if means else None}
    write_bytes_atomic(data_root / f"r{round}" / ROBUSTNESS_FILE,
                       (json.dumps(metrics, indent=2, sort_keys=True) + "\n").encode())
    print(json.dumps({k: v["mean_success_rate"] for k, v in dimensions.items()} | {"average": metrics["average"]}))
    return root
