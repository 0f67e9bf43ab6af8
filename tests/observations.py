"""Shared by the simulator tests: the fields of an Observation, a seeded random-action rollout, and
their field-by-field comparison."""

from __future__ import annotations

import numpy as np

from pave_core.sim.env import Observation

FIELDS = ("agentview", "wrist", "eef_pos", "eef_quat", "gripper_qpos", "object_pos")


def rollout(env, init_id: int, n_steps: int = 10, seed: int = 0) -> list[Observation]:
    """The reset observation and those after ``n_steps`` uniform random actions drawn from ``seed``."""
    obs = [env.reset(init_id)]
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        obs.append(env.step(rng.uniform(-1, 1, 7)).observation)
    return obs


def assert_same(a: list[Observation], b: list[Observation]) -> None:
    assert len(a) == len(b)
    for t, (x, y) in enumerate(zip(a, b)):
        for f in FIELDS:
            assert np.array_equal(getattr(x, f), getattr(y, f)), f"{f} differs at step {t}"
