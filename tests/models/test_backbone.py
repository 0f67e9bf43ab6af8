"""Qwen2 + LoRA backbone: sequence layout, padding, text conditioning."""

import pytest
import torch
from transformers import Qwen2Model

from pave_core.models import BackboneConfig, WorldActionBackbone, tokenize_prompts


def test_hidden_state_shapes(actor, batch, config):
    visual, placeholders = actor.backbone(batch["current_tokens"], batch["prompt_ids"], batch["prompt_mask"])
    assert visual.shape == (4, config.encoder.num_visual_tokens, config.backbone.hidden_size)
    assert placeholders.shape == (4, config.num_placeholders, config.backbone.hidden_size)


def test_text_padding_does_not_change_hidden_states(actor, tokenizer, batch):
    tokens = batch["current_tokens"][:2]
    instructions = ["lift the red cube", "pick up the block and place it in the bowl"]
    ids, mask = tokenize_prompts(tokenizer, instructions, ["null", "positive"])
    assert mask[0].sum() < mask.shape[1]  # the first prompt is padded
    visual, placeholders = actor.backbone(tokens, ids, mask)
    alone_ids, alone_mask = tokenize_prompts(tokenizer, ["lift the red cube"], ["null"])
    visual_alone, placeholders_alone = actor.backbone(tokens[:1], alone_ids, alone_mask)
    torch.testing.assert_close(placeholders[:1], placeholders_alone, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(visual[:1], visual_alone, atol=1e-5, rtol=1e-5)


def test_advantage_text_conditions_placeholders(actor, tokenizer, batch):
    tokens = batch["current_tokens"][:1]
    states = []
    for condition in ("positive", "negative", "null"):
        ids, mask = tokenize_prompts(tokenizer, ["lift the red cube"], [condition])
        states.append(actor.backbone(tokens, ids, mask)[1])
    assert not torch.allclose(states[0], states[1]) and not torch.allclose(states[0], states[2])


def test_critic_state_includes_the_instruction(actor, tokenizer, batch, config):
    """s_t = (o_t, l, q_t): the visual positions see only the instruction's first word under the
    causal mask, so the critic's state ends with the last prompt token's state, which reads it all."""
    tokens = batch["current_tokens"][:1].repeat(2, 1, 1)
    ids, mask = tokenize_prompts(tokenizer, ["lift the red cube", "lift the red bowl"], ["null", "null"])
    states = actor.backbone.state_tokens(tokens, ids, mask)
    assert states.shape == (2, config.encoder.num_visual_tokens + 1, config.backbone.hidden_size)
    visual, _ = actor.backbone(tokens, ids, mask)
    torch.testing.assert_close(states[:, :-1], visual)
    torch.testing.assert_close(states[0, :-1], states[1, :-1])  # same first word, same image
    assert not torch.allclose(states[0, -1], states[1, -1])  # the instruction differs after it
    # a padded prompt gives its unpadded state: the last real token is read, not the padding
    short_ids, short_mask = tokenize_prompts(tokenizer, ["lift the cube", "pick up the block and place it in the bowl"],
                                             ["null", "null"])
    alone_ids, alone_mask = tokenize_prompts(tokenizer, ["lift the cube"], ["null"])
    torch.testing.assert_close(actor.backbone.state_tokens(tokens, short_ids, short_mask)[:1],
                               actor.backbone.state_tokens(tokens[:1], alone_ids, alone_mask), atol=1e-5, rtol=1e-5)


def test_loads_local_qwen2_weights(tmp_path):
    cfg = BackboneConfig()
    torch.manual_seed(5)
    reference = Qwen2Model(cfg.to_hf())
    reference.save_pretrained(tmp_path)
    backbone = WorldActionBackbone(cfg.model_copy(update={"pretrained_path": str(tmp_path)}), 64, 4)
    loaded = backbone.qwen.get_base_model()
    torch.testing.assert_close(loaded.embed_tokens.weight, reference.embed_tokens.weight)
    torch.testing.assert_close(loaded.layers[1].mlp.up_proj.base_layer.weight, reference.layers[1].mlp.up_proj.weight)
    with pytest.raises(ValueError, match="num_hidden_layers"):
        WorldActionBackbone(BackboneConfig(pretrained_path=str(tmp_path), num_hidden_layers=3), 64, 4)
