"""The deployed policy's controller: which observations it looks at."""

import numpy as np
import torch

from pave_core import policy as policy_module
from pave_core.models.actor import WEIGHTS_FILE
from pave_core.normalizer import Normalizer
from pave_core.policy import PolicyController, PolicySpec


class _ChunkPolicy:
    """Stands in for a Policy: counts its calls, returns a 20-step chunk numbered by the call."""

    def __init__(self):
        self.generator, self.calls = torch.Generator(), 0
        # the spread of each action dimension in training: the rotations (3-5) held still by the demos
        self.normalizer = Normalizer(np.array([0.4, 0.1, 0.5, 1e-3, 1e-3, 1e-3, 0.9], np.float32),
                                     np.zeros(7, np.float32), np.zeros(9, np.float32), np.ones(9, np.float32))

    def act(self, observation, instruction):
        self.calls += 1
        return np.full((20, 7), self.calls, np.float32)


def test_images_are_read_at_each_new_chunk_only():
    policy = _ChunkPolicy()
    controller = PolicyController(policy, execute_steps=3, policy_version="p", seed=0)
    controller.reset(None, episode_seed=1, instruction="lift the red cube")
    reads, actions = [], []
    for _ in range(7):
        reads.append(controller.reads_images_next())
        actions.append(controller.act(None)[0])
    assert reads == [True, False, False, True, False, False, True]
    assert actions == [1, 1, 1, 2, 2, 2, 3] and policy.calls == 3


def test_a_worker_loads_its_policy_once_for_every_task_and_again_for_a_new_checkpoint(tmp_path, monkeypatch):
    loads = []
    monkeypatch.setattr(policy_module, "load_policy", lambda *args, **kwargs: loads.append(args) or _ChunkPolicy())
    policy_module._shared_policy.cache_clear()
    (tmp_path / WEIGHTS_FILE).write_bytes(b"one")
    spec = PolicySpec(actor_dir=str(tmp_path), policy_version="p")
    lift, stack = spec.build("Lift"), spec.build("Stack")
    assert lift.policy is stack.policy and len(loads) == 1
    (tmp_path / WEIGHTS_FILE).write_bytes(b"retrained")  # the same path, another checkpoint
    assert spec.build("Lift").policy is not lift.policy and len(loads) == 2
    negative = PolicySpec(actor_dir=str(tmp_path), policy_version="p", condition="negative").build("Lift")
    assert loads[-1] == (str(tmp_path), "negative") and len(loads) == 3 and negative.policy is not lift.policy
    policy_module._shared_policy.cache_clear()


def test_action_noise_perturbs_each_executed_action_from_the_episode_seed():
    def actions(noise, episode_seed, scale="action", hold="step"):
        controller = PolicyController(_ChunkPolicy(), execute_steps=3, policy_version="p", seed=0,
                                      action_noise=noise, action_noise_scale=scale, action_noise_hold=hold)
        controller.reset(None, episode_seed=episode_seed, instruction="lift the red cube")
        return np.stack([controller.act(None) for _ in range(6)])
    plain = actions(0.0, 1)
    assert plain[:, 0].tolist() == [1, 1, 1, 2, 2, 2]
    noisy = actions(0.1, 1)
    np.testing.assert_array_equal(noisy, actions(0.1, 1))  # the same episode, the same noise
    assert not np.array_equal(noisy, actions(0.1, 2)) and noisy.dtype == np.float32
    assert 0.05 < np.std(noisy - plain) < 0.2 and len({row.tobytes() for row in noisy - plain}) == 6
    # spread: the same draws, times each dimension's training std
    spread = _ChunkPolicy().normalizer.action_std
    np.testing.assert_allclose(actions(0.1, 1, "spread") - plain, (noisy - plain) * spread, atol=1e-6)
    # chunk: the stream's first draws, one per sampled chunk, held over its three executed steps
    held = actions(0.1, 1, hold="chunk") - plain
    np.testing.assert_allclose(held, np.repeat((noisy - plain)[:2], 3, axis=0), atol=1e-6)
