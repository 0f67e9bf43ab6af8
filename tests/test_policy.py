"""The deployed policy's controller: which observations it looks at."""

import numpy as np
import torch

from pave_core.policy import PolicyController


class _ChunkPolicy:
    """Stands in for a Policy: counts its calls, returns a 20-step chunk numbered by the call."""

    def __init__(self):
        self.generator, self.calls = torch.Generator(), 0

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
