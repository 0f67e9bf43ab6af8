"""Frozen DINOv2 (transformers `Dinov2Model`), a single-image encoder: each view of each frame
resized to the ViT's side and encoded on its own; its patch tokens, unpooled, are the grid."""

from __future__ import annotations

import json
from pathlib import Path

import torch.nn.functional as F
from torch import Tensor
from transformers import Dinov2Config, Dinov2Model

from pave_core.models.config import Dinov2EncoderConfig, require_matching
from pave_core.models.encoders.base import FrameEncoder


def check_dinov2_checkpoint(local_dir: str | Path) -> None:
    """Refuse a local weights directory that is not a plain DINOv2 checkpoint."""
    config_file = Path(local_dir) / "config.json"
    if not config_file.is_file():
        raise FileNotFoundError(f"no config.json in DINOv2 weights directory {local_dir}")
    model_type = json.loads(config_file.read_text()).get("model_type")
    if model_type != "dinov2":
        # dinov2_with_registers adds register tokens this encoder would read as patches
        raise ValueError(f"{local_dir} is not a DINOv2 checkpoint (model_type={model_type!r}, expected 'dinov2')")


def _build_dinov2(cfg: Dinov2EncoderConfig, load_pretrained: bool) -> Dinov2Model:
    if cfg.pretrained_path is None or not load_pretrained:
        return Dinov2Model(cfg.to_hf())
    check_dinov2_checkpoint(cfg.pretrained_path)
    require_matching(Dinov2Config.from_pretrained(cfg.pretrained_path, local_files_only=True), cfg.size_fields(),
                     "DINOv2")
    return Dinov2Model.from_pretrained(cfg.pretrained_path, local_files_only=True)


class Dinov2Encoder(FrameEncoder):
    """Frozen DINOv2 ViT: the patch tokens of its last block run (``cfg.layers``), after the final
    layer norm, per view."""

    def __init__(self, cfg: Dinov2EncoderConfig, load_pretrained: bool = True) -> None:
        super().__init__(cfg)
        self.vit = _build_dinov2(cfg, load_pretrained)
        if cfg.layers is not None:  # the blocks after it are never run, so they are not kept either
            del self.vit.encoder.layer[cfg.layers:]
        self._freeze()

    def encode_frames(self, pixels: Tensor) -> Tensor:
        side = self.cfg.image_size
        if pixels.shape[-1] != side:
            # antialiased, so that a downscale averages pixels instead of skipping them
            pixels = F.interpolate(pixels, size=(side, side), mode="bilinear", antialias=True, align_corners=False)
        # Token 0 is the class token, a pooled summary; eq. 4's grid is the patch tokens alone.
        return self.vit(pixel_values=pixels).last_hidden_state[:, 1:]
