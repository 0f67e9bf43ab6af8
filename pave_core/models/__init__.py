"""PAVE world-action actor: frozen V-JEPA 2 + LoRA Qwen2 + flow-matching DiT (paper section 3.1)."""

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
from pave_core.models.config import ActionExpertConfig, ActorConfig, BackboneConfig, EncoderConfig
from pave_core.models.encoder import FrozenVisualEncoder, check_vjepa2_checkpoint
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
    "EncoderConfig",
    "FrozenVisualEncoder",
    "LocalPredictor",
    "MultiHorizonPredictor",
    "WorldActionActor",
    "WorldActionBackbone",
    "actor_loss",
    "build_word_tokenizer",
    "check_vjepa2_checkpoint",
    "euler_time_conditions",
    "flow_interpolate",
    "flow_matching_loss",
    "format_prompt",
    "load_actor",
    "load_tokenizer",
    "masked_cosine_loss",
    "parameter_counts",
    "sample_actions",
    "save_actor",
    "tokenize_prompts",
]
