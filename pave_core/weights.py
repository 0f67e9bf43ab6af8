"""The frozen encoder of a run, prepared once with where its weights came from: a random init drawn
from model.init_seed, a local checkpoint folder, or the weights a Python package ships (converted
offline into a checkpoint of the encoder's family, pave_core/models/encoders/shipped.py)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from pave_core.artifacts import sha256_file
from pave_core.features import build_encoder
from pave_core.models.config import EncoderConfig
from pave_core.models.encoders import FrozenVisualEncoder
from pave_core.models.encoders import shipped as shipped_weights


def weights_lineage(path: Path) -> dict[str, str]:
    """sha256 of a checkpoint file by its name, or of every file of a local weights folder by relative path."""
    if path.is_file():
        return {path.name: sha256_file(path)}
    return {f.relative_to(path).as_posix(): sha256_file(f) for f in sorted(path.rglob("*")) if f.is_file()}


def prepare_encoder(cfg: EncoderConfig, init_seed: int, shipped: str | None = None) -> tuple[FrozenVisualEncoder, dict]:
    """The frozen encoder of ``cfg`` and its source record: ``shipped`` names package weights
    (``cfg.pretrained_path`` must then be None), else ``cfg.pretrained_path`` or a random init."""
    if shipped is None:
        if cfg.pretrained_path is None:
            return build_encoder(cfg, init_seed), {"random_init": {"init_seed": init_seed}}
        folder = Path(cfg.pretrained_path)
        return build_encoder(cfg, init_seed), {"local": {"path": str(folder), "files": weights_lineage(folder)}}
    source = shipped_weights.shipped(shipped)
    if cfg.pretrained_path is not None:
        raise ValueError(f"encoder weights from both a local folder ({cfg.pretrained_path}) and package {shipped}; "
                         "give one")
    if source.family != cfg.kind:
        raise ValueError(f"{shipped} ships {source.family} weights, not {cfg.kind}: set the encoder to {source.family}")
    path, lineage = shipped_weights.locate_shipped(shipped)
    with tempfile.TemporaryDirectory(prefix="pave-shipped-") as folder:
        source.convert(path, Path(folder))
        # init_seed still seeds whatever the checkpoint lacks, so the weights are the same every time
        encoder = build_encoder(cfg.model_copy(update={"pretrained_path": folder}), init_seed)
    encoder.cfg = cfg  # the folder is gone; the weights are in the module now
    return encoder, {"shipped": lineage}
