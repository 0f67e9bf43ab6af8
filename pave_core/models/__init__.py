"""PAVE world-action actor: frozen encoder (V-JEPA 2, V-JEPA 2.1 or DINOv2) + LoRA Qwen2 + flow-matching DiT (paper section 3.1).

The names below are imported from their submodule on first use, not with the package: importing
one submodule (``pave_core.models.config``, which the pool and relabel stages read through
pave_core.features) would otherwise import every other one, transformers' Qwen2 and peft included.
"""

import importlib

_SUBMODULE_OF = {name: submodule for submodule, names in {
    "action_expert": ("ActionExpert", "euler_time_conditions", "flow_interpolate", "flow_matching_loss",
                      "sample_actions"),
    "actor": ("ActorBatch", "WorldActionActor", "actor_loss", "load_actor", "parameter_counts", "save_actor"),
    "backbone": ("WorldActionBackbone",),
    "config": ("ActionExpertConfig", "ActorConfig", "BackboneConfig", "Dinov2EncoderConfig", "EncoderConfig",
               "VJEPA2EncoderConfig", "VJEPA21EncoderConfig", "encoder_config"),
    "encoders": ("FrozenVisualEncoder", "frozen_encoder", "pair_tokens"),
    "encoders.dinov2": ("Dinov2Encoder", "check_dinov2_checkpoint"),
    "encoders.vjepa2": ("VJEPA2Encoder", "check_vjepa2_checkpoint"),
    "encoders.vjepa2_1": ("VJEPA21Encoder", "load_released_checkpoint"),
    "predictors": ("LocalPredictor", "MultiHorizonPredictor", "masked_cosine_loss"),
    "tokenizer": ("ADVANTAGE_PHRASES", "Condition", "build_word_tokenizer", "format_prompt", "load_tokenizer",
                  "tokenize_prompts"),
}.items() for name in names}

__all__ = sorted(_SUBMODULE_OF)


def __getattr__(name: str):
    if name not in _SUBMODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_SUBMODULE_OF[name]}"), name)
