"""The frozen visual encoders E, one module per family behind one interface (``FrozenVisualEncoder``):
V-JEPA 2 and V-JEPA 2.1, video encoders whose E_pair encodes the two-frame clip, and DINOv2, a
single-image encoder whose E_pair is formed from each frame's own grid (``pair_tokens``)."""

from __future__ import annotations

from pave_core.models.config import Dinov2EncoderConfig, EncoderConfig, VJEPA2EncoderConfig, VJEPA21EncoderConfig
from pave_core.models.encoders.base import FrameEncoder, FrozenVisualEncoder, Views, pair_tokens


def frozen_encoder(cfg: EncoderConfig, load_pretrained: bool = True) -> FrozenVisualEncoder:
    """The encoder of ``cfg``'s family: local weights when ``cfg.pretrained_path`` is set and
    ``load_pretrained``, else a random init drawn from torch's RNG as it is."""
    # a family's module imports its transformers model, so it is imported here, where an encoder is
    # built: the stages that only read features (pair_tokens, FrozenVisualEncoder) skip transformers
    if isinstance(cfg, VJEPA2EncoderConfig):
        from pave_core.models.encoders.vjepa2 import VJEPA2Encoder

        return VJEPA2Encoder(cfg, load_pretrained)
    if isinstance(cfg, VJEPA21EncoderConfig):
        from pave_core.models.encoders.vjepa2_1 import VJEPA21Encoder

        return VJEPA21Encoder(cfg, load_pretrained)
    if isinstance(cfg, Dinov2EncoderConfig):
        from pave_core.models.encoders.dinov2 import Dinov2Encoder

        return Dinov2Encoder(cfg, load_pretrained)
    raise TypeError(f"no encoder family for {type(cfg).__name__}")


__all__ = ["FrameEncoder", "FrozenVisualEncoder", "Views", "frozen_encoder", "pair_tokens"]
