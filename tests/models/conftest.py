"""Shared tiny-preset fixtures. Single-threaded and offline: CI machines share few cores and
have no model hub."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"

import pytest
import torch

from pave_core.models import ActorBatch, ActorConfig, WorldActionActor, build_word_tokenizer, tokenize_prompts

torch.set_num_threads(1)

INSTRUCTIONS = ["lift the red cube", "pick up the block and place it in the bowl"]


@pytest.fixture
def config() -> ActorConfig:
    return ActorConfig.tiny()


@pytest.fixture
def actor(config: ActorConfig) -> WorldActionActor:
    torch.manual_seed(0)
    return WorldActionActor(config)


@pytest.fixture
def tokenizer(config: ActorConfig):
    return build_word_tokenizer(INSTRUCTIONS, config.backbone.vocab_size)


def _make_batch(config: ActorConfig, tokenizer, batch_size: int = 4, seed: int = 1) -> ActorBatch:
    """Random cached features and targets with some masked steps and pairs in every mask."""
    g = torch.Generator().manual_seed(seed)
    n_v, d_v, k = config.encoder.num_visual_tokens, config.encoder.hidden_size, config.num_horizons
    instructions = [INSTRUCTIONS[i % 2] for i in range(batch_size)]
    conditions = [("positive", "negative", "null")[i % 3] for i in range(batch_size)]
    ids, mask = tokenize_prompts(tokenizer, instructions, conditions)
    action_mask = torch.ones(batch_size, config.chunk_size)
    action_mask[0, 15:] = 0  # a chunk running past the episode end
    local_mask = torch.ones(batch_size)
    local_mask[1] = 0
    mh_mask = torch.ones(batch_size, k)
    mh_mask[2, 1:] = 0
    return ActorBatch(
        current_tokens=torch.randn(batch_size, n_v, d_v, generator=g),
        prompt_ids=ids,
        prompt_mask=mask,
        actions=torch.randn(batch_size, config.chunk_size, config.action_dim, generator=g).clamp(-1, 1),
        action_mask=action_mask,
        proprio=torch.randn(batch_size, config.proprio_dim, generator=g),
        local_targets=torch.randn(batch_size, n_v, d_v, generator=g),
        local_mask=local_mask,
        mh_targets=torch.randn(batch_size, k, n_v, d_v, generator=g),
        mh_mask=mh_mask,
    )


@pytest.fixture
def make_batch(config: ActorConfig, tokenizer):
    """Factory, so a test can ask for other batch sizes or seeds."""
    return lambda batch_size=4, seed=1: _make_batch(config, tokenizer, batch_size, seed)


@pytest.fixture
def batch(make_batch) -> ActorBatch:
    return make_batch()
