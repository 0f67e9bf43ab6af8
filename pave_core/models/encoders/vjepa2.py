"""Frozen V-JEPA 2 visual encoder E and the paired transition target E_pair (paper eq. 4): a video
encoder, so E_pair encodes the two frames as one two-frame clip."""

from __future__ import annotations

import json
import re
from pathlib import Path

import torch
from torch import Tensor, nn
from transformers import VJEPA2Config, VJEPA2Model

from pave_core.models.config import VJEPA2EncoderConfig, require_matching
from pave_core.models.encoders.base import FrozenVisualEncoder, Views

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
            "Load 2.1 with model.encoder=vjepa2_1 and model.encoder_path at its released .pt file."
        )
    if raw.get("model_type") != "vjepa2":
        raise ValueError(f"{local_dir} is not a V-JEPA 2 checkpoint (model_type={raw.get('model_type')!r})")


def _build_vit(cfg: VJEPA2EncoderConfig, load_pretrained: bool) -> nn.Module:
    if cfg.pretrained_path is None or not load_pretrained:
        return VJEPA2Model(cfg.to_hf()).encoder
    check_vjepa2_checkpoint(cfg.pretrained_path)
    local = VJEPA2Config.from_pretrained(cfg.pretrained_path, local_files_only=True)
    require_matching(local, cfg.size_fields(), "V-JEPA 2")
    # The patch embedding is resolution-free and the RoPE grid is derived from crop_size, so the
    # checkpoint runs at our image size once crop_size says so.
    model = VJEPA2Model.from_pretrained(cfg.pretrained_path, local_files_only=True, crop_size=cfg.crop_size)
    return model.encoder


class VJEPA2Encoder(FrozenVisualEncoder):
    """Frozen V-JEPA 2 ViT: per-view unpooled patch tokens, global view first, then wrist."""

    def __init__(self, cfg: VJEPA2EncoderConfig, load_pretrained: bool = True) -> None:
        super().__init__(cfg)
        # Only VJEPA2Model.encoder is kept: PAVE never runs V-JEPA's masked-latent predictor, and
        # keeping it would inflate the online parameter count.
        self.vit = _build_vit(cfg, load_pretrained)
        self._freeze()

    def _clip(self, first: Tensor, second: Tensor) -> Tensor:
        """uint8 (B,H,W,3) x2 -> normalised float clip (B, 2, 3, H, W) as VJEPA2Model expects."""
        self.check_views(first, second)
        return self.normalise(torch.stack([first, second], dim=1).permute(0, 1, 4, 2, 3))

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
