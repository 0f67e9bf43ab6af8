"""relabel: advantage text labels of the pool's chunks and of the expert demonstrations
(data/r<R>/labels/labels.parquet, lineage also in the Parquet key-value metadata)."""

from __future__ import annotations

from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq

from pave_core.artifacts import ArtifactWriter, lineage_metadata, open_artifact
from pave_core.episodes.manifest import write_parquet
from pave_core.features import FRAMES_FILE
from pave_core.labels import ADVANTAGES_FILE, LABELS_FILE, label_table
from pave_core.pool import pool_frames, pool_members
from stages.common import DATA_ROOT, artifact_dir, existing_output, require_made_from, stage_params

READS = ("relabel",)


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("labels", round, data_root)
    pool = open_artifact(artifact_dir("pool", round, data_root), kind="pool")
    advantages = open_artifact(artifact_dir("advantages", round, data_root), kind="advantages")
    demos = open_artifact(artifact_dir("features", 0, data_root), kind="features")
    if existing_output(dest, chash, [pool, advantages, demos]) is not None:
        return dest
    require_made_from(advantages, pool)
    frames = pool_frames(pool_members(pool))
    table = pq.read_table(advantages.file(ADVANTAGES_FILE))
    demo_frames = pq.read_table(demos.file(FRAMES_FILE))
    experts = demo_frames.filter(pc.and_(pc.equal(demo_frames["action_source"], "expert"),
                                         pc.equal(demo_frames["outcome"], "success")))
    labels, warnings = label_table(table, frames["action_source"].to_pylist(), params.relabel.top_fraction, experts,
                                   unlabelled=params.relabel.unlabelled)
    for warning in warnings:
        print(f"warning: {warning}")
    with ArtifactWriter(dest, kind="labels", stage="relabel", round=round, config_hash=chash,
                        inputs=[pool, advantages, demos], extra={"warnings": warnings}) as tmp:
        write_parquet(labels, tmp / LABELS_FILE, {
            **lineage_metadata(pool=pool, advantages=advantages, demos=demos),
            "pave.critic_hash": advantages.meta["inputs"][1]["hash"],
            "pave.config_hash": chash, "pave.warnings": "; ".join(warnings)})
    return dest
