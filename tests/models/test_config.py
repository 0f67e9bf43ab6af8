"""actor_config_from_params: the pipeline's size overrides over a preset."""

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import yaml
from pydantic import ValidationError

from pave_core.config import ActorParams, compose_params_yaml, parse_params
from pave_core.models import ActorConfig, WorldActionActor, frozen_encoder
from pave_core.models.config import actor_config_from_params
from stages.actor import actor_config
from tests.fake_weights import RANDOM_VJEPA2

TARGETS = {"local_offset": 31, "fractions": (0.25, 0.5, 0.75, 1.0)}


def test_none_keeps_the_preset_sizes():
    assert actor_config_from_params("tiny", **TARGETS) == ActorConfig.tiny()


def test_size_overrides_reach_the_built_modules():
    config = actor_config_from_params("tiny", **TARGETS, action_expert_layers=4, action_expert_width=192, lora_rank=32)
    assert (config.action_expert.num_layers, config.action_expert.hidden_size, config.action_expert.num_heads) == (4, 192, 6)
    assert (config.backbone.lora_rank, config.backbone.lora_alpha) == (32, 64.0)
    assert config.encoder == ActorConfig.tiny().encoder  # the cached features stay valid
    actor = WorldActionActor(config)
    assert len(actor.action_expert.blocks) == 4
    q_proj = actor.backbone.qwen.get_base_model().layers[0].self_attn.q_proj
    assert q_proj.lora_A["default"].weight.shape == (32, 128) and q_proj.scaling["default"] == 2.0


PATCH_8 = actor_config_from_params("tiny", **TARGETS, patch_size=8)


@pytest.mark.parametrize("config", [PATCH_8])  # overrides the conftest fixture, so `actor` and `batch` follow
def test_a_smaller_patch_gives_four_times_the_visual_tokens_end_to_end(config, actor, batch):
    assert (config.encoder.patch_size, config.encoder.num_visual_tokens) == (8, 128)
    frames = torch.zeros(1, 64, 64, 3, dtype=torch.uint8)
    assert frozen_encoder(config.encoder).encode_current(frames, frames).shape == (1, 128, 64)
    assert batch["current_tokens"].shape[1] == 128
    assert torch.isfinite(actor.forward_train(batch)["loss"])


def test_a_patch_that_does_not_divide_the_crop_is_refused():
    with pytest.raises(ValidationError, match="not a multiple of patch_size 7"):
        actor_config_from_params("tiny", **TARGETS, patch_size=7)


def test_a_width_that_does_not_split_into_32_channel_heads_is_refused():
    with pytest.raises(ValidationError, match="action_expert_width"):
        ActorParams(action_expert_width=100)


def test_the_actor_stage_passes_the_overrides_from_params(tmp_path):
    params = parse_params(yaml.safe_load(compose_params_yaml(
        Path(__file__).parents[2] / "conf",
        [*RANDOM_VJEPA2, "actor.action_expert_layers=5", "actor.lora_rank=16", "model.patch_size=8"])), "composed")
    demos = SimpleNamespace(path=tmp_path, meta={**TARGETS, "encoder": PATCH_8.encoder.model_dump()})
    config = actor_config(params, demos)
    assert config.action_expert.num_layers == 5 and config.backbone.lora_rank == 16
    assert config.encoder == PATCH_8.encoder
    assert config.action_expert.hidden_size == ActorConfig.tiny().action_expert.hidden_size
