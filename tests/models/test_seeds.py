"""model.init_seed draws every frozen part, actor.seed only the trainable ones."""

import torch

from pave_core.models import WorldActionActor
from pave_core.models.seeding import ActorSeeds

FROZEN = ("encoder.", "backbone.projector.", "backbone.qwen.")


def _is_frozen(name: str) -> bool:
    return name.startswith(FROZEN) and "lora_" not in name


def _weights(config, init_seed: int, seed: int) -> dict[str, torch.Tensor]:
    return WorldActionActor(config, seeds=ActorSeeds(init_seed, seed)).state_dict()


def test_actor_seed_redraws_only_trainable_parts_and_init_seed_only_frozen_ones(config):
    base = _weights(config, 0, 0)
    other_training = _weights(config, 0, 1)
    other_frozen = _weights(config, 1, 0)
    frozen = [n for n in base if _is_frozen(n)]
    trainable = [n for n in base if not _is_frozen(n)]
    assert any("embed_tokens" in n for n in frozen) and any("lora_A" in n for n in trainable)
    for name in frozen:
        assert torch.equal(base[name], other_training[name]), name
    for name in trainable:
        assert torch.equal(base[name], other_frozen[name]), name
    # what is drawn at random (not initialised to a constant, like norms, biases or lora_B) differs
    random = lambda names: [n for n in names if base[n].numel() > 1 and base[n].float().std() > 0]  # noqa: E731
    assert random(frozen) and random(trainable)
    assert all(not torch.equal(base[n], other_frozen[n]) for n in random(frozen))
    assert all(not torch.equal(base[n], other_training[n]) for n in random(trainable))


def test_seeds_are_independent_of_the_global_rng(config):
    torch.manual_seed(123)
    first = _weights(config, 0, 0)
    torch.manual_seed(456)
    second = _weights(config, 0, 0)
    assert all(torch.equal(first[n], second[n]) for n in first)
    before = torch.random.get_rng_state()
    WorldActionActor(config, seeds=ActorSeeds(0, 0))
    assert torch.equal(before, torch.random.get_rng_state())  # building does not consume the caller's draws
