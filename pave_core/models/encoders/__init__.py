"""The frozen visual encoders E, one module per family behind one interface (``FrozenVisualEncoder``):
V-JEPA 2, a video encoder whose E_pair encodes the two-frame clip, and DINOv2, a single-image
encoder whose E_pair is formed from each frame's own grid (``pair_tokens``)."""

from __future__ import annotations

from pave_core.models.config import Dinov2EncoderConfig, EncoderConfig, VJEPA2EncoderConfig
from pave_core.models.encoders.base import FrameEncoder, FrozenVisualEncoder, Views, pair_tokens
from pave_core.models.encoders.dinov2 import Dinov2Encoder, check_dinov2_checkpoint
from pave_core.models.encoders.vjepa2 import VJEPA2Encoder, check_vjepa2_checkpoint

_FAMILIES = {VJEPA2EncoderConfig: VJEPA2Encoder, Dinov2EncoderConfig: Dinov2Encoder}


def frozen_encoder(cfg: EncoderConfig, load_pretrained: bool = True) -> FrozenVisualEncoder:
    """The encoder of ``cfg``'s family: local weights when ``cfg.pretrained_path`` is set and
    ``load_pretrained``, else a random init drawn from torch's RNG as it is."""
    return _FAMILIES[type(cfg)](cfg, load_pretrained)


__all__ = [
    "Dinov2Encoder",
    "FrameEncoder",
    "FrozenVisualEncoder",
    "VJEPA2Encoder",
    "Views",
    "check_dinov2_checkpoint",
    "check_vjepa2_checkpoint",
    "frozen_encoder",
    "pair_tokens",
]
