"""PAVE world-action actor: frozen encoder (V-JEPA 2 or DINOv2) + LoRA Qwen2 + flow-matching DiT (paper section 3.1)."""

from pave_core.models.action_expert import (
    ActionExpert,
    euler_time_conditions,
    flow_interpolate,
    flow_matching_loss,
    sample_actions,
)
from pave_core.models.actor import (
    ActorBatch,
    WorldActionActor,
    actor_loss,
    load_actor,
    parameter_counts,
    save_actor,
)
from pave_core.models.backbone import WorldActionBackbone
from pave_core.models.config import (
    ActionExpertConfig,
    ActorConfig,
    BackboneConfig,
    Dinov2EncoderConfig,
    EncoderConfig,
    VJEPA2EncoderConfig,
    encoder_config,
)
from pave_core.models.encoders import (
    Dinov2Encoder,
    FrozenVisualEncoder,
    VJEPA2Encoder,
    check_dinov2_checkpoint,
    check_vjepa2_checkpoint,
    frozen_encoder,
    pair_tokens,
)
from pave_core.models.predictors import LocalPredictor, MultiHorizonPredictor, masked_cosine_loss
from pave_core.models.tokenizer import (
    ADVANTAGE_PHRASES,
    Condition,
    build_word_tokenizer,
    format_prompt,
    load_tokenizer,
    tokenize_prompts,
)

__all__ = [
    "ADVANTAGE_PHRASES",
    "ActionExpert",
    "ActionExpertConfig",
    "ActorBatch",
    "ActorConfig",
    "BackboneConfig",
    "Condition",
    "Dinov2Encoder",
    "Dinov2EncoderConfig",
    "EncoderConfig",
    "FrozenVisualEncoder",
    "LocalPredictor",
    "MultiHorizonPredictor",
    "VJEPA2Encoder",
    "VJEPA2EncoderConfig",
    "WorldActionActor",
    "WorldActionBackbone",
    "actor_loss",
    "build_word_tokenizer",
    "check_dinov2_checkpoint",
    "check_vjepa2_checkpoint",
    "encoder_config",
    "euler_time_conditions",
    "flow_interpolate",
    "flow_matching_loss",
    "format_prompt",
    "frozen_encoder",
    "load_actor",
    "load_tokenizer",
    "masked_cosine_loss",
    "pair_tokens",
    "parameter_counts",
    "sample_actions",
    "save_actor",
    "tokenize_prompts",
]
