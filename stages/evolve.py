"""actor (round r >= 1): re-initialised from the base actor every round and trained on the
demonstrations plus the labelled pool D_<=r, sampled demo_share : 1 - demo_share (paper 3:1,
eq. 19), each labelled condition dropped to null with probability label_dropout (data/r<r>/actor).
A pooled anchor without a label (its chunk ineligible, or filtered out by a control) still trains
the predictive losses on its valid pairs; only its actions are masked."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq

from pave_core.artifacts import Artifact, open_artifact
from pave_core.features import load_features
from pave_core.labels import LABELS_FILE
from pave_core.normalizer import NORMALIZER_FILE, Normalizer
from pave_core.pool import pool_members
from pave_core.train.actor import PREDICTIVE_ONLY, TrainingPart
from stages.actor import actor_config, train_into
from stages.common import DATA_ROOT, artifact_dir, existing_output, require_made_from, run_in_ranks, stage_params

READS = ("model", "actor", "evolve", "runtime")


def round_inputs(round: int, data_root: Path) -> tuple[Artifact, Artifact, Artifact, Artifact]:
    """The artifacts round ``round``'s actor trains from: demo features, base actor, labels, pool."""
    return (open_artifact(artifact_dir("features", 0, data_root), kind="features"),
            open_artifact(artifact_dir("actor", 0, data_root), kind="actor"),
            open_artifact(artifact_dir("labels", round, data_root), kind="labels"),
            open_artifact(artifact_dir("pool", round, data_root), kind="pool"))


def training_parts(demos: Artifact, labels_artifact: Artifact, pool: Artifact, demo_share: float) -> list[TrainingPart]:
    """The demonstrations and every pooled features artifact, each anchor under its label."""
    require_made_from(labels_artifact, pool)
    labels = pq.read_table(labels_artifact.file(LABELS_FILE))
    label_of = {(e, t): c for e, t, c in zip(labels["episode_id"].to_pylist(), labels["t"].to_pylist(),
                                             labels["label"].to_pylist())}

    def demo_condition(frame: dict) -> str | None:
        return label_of.get((frame["episode_id"], frame["t"]))

    def pool_condition(frame: dict) -> str:
        return label_of.get((frame["episode_id"], frame["t"])) or PREDICTIVE_ONLY

    parts = [TrainingPart(load_features(demos), demo_condition, demo_share, group="demo")]
    return parts + [TrainingPart(load_features(m), pool_condition, 1 - demo_share, group="pool")
                    for m in pool_members(pool)]


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("actor", round, data_root)
    demos, base, labels_artifact, pool = round_inputs(round, data_root)
    if existing_output(dest, chash, [demos, base, labels_artifact, pool]) is not None or \
            run_in_ranks(params.actor.processes, "actor.processes", dest, "stages.evolve", round, params_file,
                         data_root):
        return dest
    base.verify()  # its weights are loaded by path as the starting point
    parts = training_parts(demos, labels_artifact, pool, params.evolve.demo_share)
    return train_into(dest, round, params, chash, actor_config(params, demos), parts,
                      [demos, base, labels_artifact, pool], Normalizer.load(base.file(NORMALIZER_FILE)),
                      init_from=base)
