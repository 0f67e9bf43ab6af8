"""encode: frozen features and paired targets of a collection's episodes (data/r<R>/features)."""

from __future__ import annotations

from pathlib import Path

import torch

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.episodes.manifest import read_manifest
from pave_core.features import build_encoder, encode_collection
from pave_core.models.config import actor_config_from_params
from stages.common import DATA_ROOT, StageError, existing_output, stage_params

READS = ("model", "targets", "encode")


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    if round != 0:
        raise StageError(f"encode --round {round}: only round 0 (demonstrations) exists in this version")
    params, chash = stage_params(params_file, READS)
    dest = data_root / f"r{round}" / "features"
    if existing_output(dest, chash) is not None:
        return dest
    torch.set_num_threads(1)  # same bytes on every machine: no thread-count-dependent reductions
    collection = open_artifact(data_root / "demo", kind="collection")
    rows = list(read_manifest(collection, "demo").iter_rows(named=True))
    config = actor_config_from_params(params.model.preset, encoder_path=params.model.encoder_path,
                                      local_offset=params.targets.local_offset,
                                      fractions=tuple(params.targets.fractions))
    encoder = build_encoder(config.encoder, params.model.init_seed)
    with ArtifactWriter(dest, kind="features", stage="encode", round=round, config_hash=chash,
                        inputs=[collection], policy_version=collection.meta["policy_version"],
                        extra={"encoder": config.encoder.model_dump(),
                               "local_offset": params.targets.local_offset,
                               "fractions": params.targets.fractions}) as tmp:
        counts = encode_collection(collection, rows, encoder, tmp, local_offset=params.targets.local_offset,
                                   fractions=params.targets.fractions, batch_size=params.encode.batch_size)
    print(f"encoded {counts['episodes']} episodes: {counts['anchors']} anchors, {counts['targets']} targets")
    return dest
