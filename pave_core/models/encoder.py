"""Frozen V-JEPA 2 visual encoder E and the paired transition target E_pair (paper eq. 4)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import torch
from torch import Tensor, nn
from transformers import VJEPA2Config, VJEPA2Model

from pave_core.models.config import EncoderConfig, require_matching

# (global / agentview image, wrist image), each uint8 (B, H, W, 3).
Views = tuple[Tensor, Tensor]

# V-JEPA 2's own video processor normalises with the ImageNet statistics after scaling to [0, 1].
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)

# Config keys that only V-JEPA 2.1 checkpoints carry (transformers PR #45497, not in this release),
# and the names 2.1 checkpoints go by. Installed transformers would load such a checkpoint with the
# 2.0 RoPE and no modality embeddings: wrong features, no error.
_VJEPA2_1_KEYS = frozenset(
    {
        "use_rope_interleave",
        "use_modality_embeddings",
        "interpolate_rope",
        "return_all_tokens",
        "img_temporal_dim_size",
        "teacher_embed_dim",
        "n_output_distillation",
        "num_distillation_outputs",
        "hierarchical_layers",
    }
)
_VJEPA2_1_NAME = re.compile(r"v-?jepa[\s_.\-]*2[._]1")


def check_vjepa2_checkpoint(local_dir: str | Path) -> None:
    """Refuse local weights that are not plain V-JEPA 2 (notably V-JEPA 2.1)."""
    config_file = Path(local_dir) / "config.json"
    if not config_file.is_file():
        raise FileNotFoundError(f"no config.json in V-JEPA 2 weights directory {local_dir}")
    text = config_file.read_text()
    raw = json.loads(text)
    found = sorted(_VJEPA2_1_KEYS & raw.keys())
    if found or _VJEPA2_1_NAME.search(text.lower()):
        raise ValueError(
            f"{local_dir} holds a V-JEPA 2.1 checkpoint ({', '.join(found) or 'named 2.1'}); installed "
            "transformers implements V-JEPA 2 only and would compute wrong features without an error. "
            "Use a V-JEPA 2 checkpoint."
        )
    if raw.get("model_type") != "vjepa2":
        raise ValueError(f"{local_dir} is not a V-JEPA 2 checkpoint (model_type={raw.get('model_type')!r})")


def _build_vit(cfg: EncoderConfig, load_pretrained: bool) -> nn.Module:
    if cfg.pretrained_path is None or not load_pretrained:
        return VJEPA2Model(cfg.to_hf()).encoder
    check_vjepa2_checkpoint(cfg.pretrained_path)
    local = VJEPA2Config.from_pretrained(cfg.pretrained_path, local_files_only=True)
    require_matching(local, cfg.size_fields(), "V-JEPA 2")
    # The patch embedding is resolution-free and the RoPE grid is derived from crop_size, so the
    # checkpoint runs at our image size once crop_size says so.
    model = VJEPA2Model.from_pretrained(cfg.pretrained_path, local_files_only=True, crop_size=cfg.crop_size)
    return model.encoder


class FrozenVisualEncoder(nn.Module):
    """Frozen V-JEPA 2 ViT: per-view unpooled patch tokens, global view first, then wrist."""

    def __init__(self, cfg: EncoderConfig, load_pretrained: bool = True) -> None:
        super().__init__()
        self.cfg = cfg
        # Only VJEPA2Model.encoder is kept: PAVE never runs V-JEPA's masked-latent predictor, and
        # keeping it would inflate the online parameter count.
        self.vit = _build_vit(cfg, load_pretrained)
        self.vit.requires_grad_(False)
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 1, 3, 1, 1), persistent=False)
        self.eval()

    def train(self, mode: bool = True) -> FrozenVisualEncoder:
        # Frozen means frozen: an outer actor.train() must not switch on drop-path / dropout here.
        return super().train(False)

    def _clip(self, first: Tensor, second: Tensor) -> Tensor:
        """uint8 (B,H,W,3) x2 -> normalised float clip (B, 2, 3, H, W) as VJEPA2Model expects."""
        for image in (first, second):
            if image.dtype != torch.uint8 or image.ndim != 4 or image.shape[-1] != 3:
                raise ValueError(f"expected uint8 images of shape (B, H, W, 3), got {image.dtype} {tuple(image.shape)}")
            if image.shape[1] != self.cfg.crop_size or image.shape[2] != self.cfg.crop_size:
                raise ValueError(
                    f"image size {tuple(image.shape[1:3])} differs from the encoder's crop_size "
                    f"{self.cfg.crop_size}; V-JEPA 2's RoPE grid would be wrong. Resize the images or "
                    "set EncoderConfig.crop_size."
                )
        clip = torch.stack([first, second], dim=1).permute(0, 1, 4, 2, 3)
        return (clip.to(self.mean.dtype) / 255.0 - self.mean) / self.std

    @torch.no_grad()
    def _encode_views(self, first: Views, second: Views) -> Tensor:
        """Encode one two-frame clip per view and concatenate the grids: (B, N_v, d_v)."""
        batch = first[0].shape[0]
        clips = torch.cat([self._clip(first[v], second[v]) for v in range(2)], dim=0)
        tokens = self.vit(pixel_values_videos=clips).last_hidden_state
        return torch.cat(tokens.split(batch, dim=0), dim=1)

    def encode_current(self, agentview: Tensor, wrist: Tensor) -> Tensor:
        """E(o_t): the current frame repeated into a two-frame clip (one tubelet), per view."""
        views = (agentview, wrist)
        return self._encode_views(views, views)

    def encode_pair(self, current: Views, future: Views) -> Tensor:
        """E_pair(o_t, o_h), paper eq. 4: Concat_v E_tgt(Stack_time(I_t^v, I_h^v)), no pooling."""
        return self._encode_views(current, future)
