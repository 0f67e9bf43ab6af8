"""pool: the cumulative pool D_<=r = D_<=r-1 + the features of round r's rollouts (data/r<R>/pool).
Round 0 is the empty pool the chain starts from."""

from __future__ import annotations

from pathlib import Path

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.pool import pool_members, write_pool
from stages.common import DATA_ROOT, artifact_dir, existing_output, stage_params

READS = ()


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    _, chash = stage_params(params_file, READS)  # reads no section, but params.yaml must be valid
    dest = artifact_dir("pool", round, data_root)
    inputs, previous, new = [], [], None
    if round > 0:
        prior = open_artifact(artifact_dir("pool", round - 1, data_root), kind="pool")
        previous = pool_members(prior)
        new = open_artifact(artifact_dir("features", round, data_root), kind="features")
        inputs = [prior, new]
    if existing_output(dest, chash, inputs) is not None:
        return dest
    with ArtifactWriter(dest, kind="pool", stage="pool", round=round, config_hash=chash, inputs=inputs) as tmp:
        write_pool(tmp, previous, new)
    return dest
