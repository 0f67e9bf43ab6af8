"""A tiny deterministic stand-in simulator, so collection mechanics are tested in seconds."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pave_core.sim.env import Observation, StepResult
from pave_core.sim.tasks import get_task




class FakeEnv:
    """Succeeds after ``3 + init_state_id % 4`` steps, unless ``init_state_id`` is in ``never``;
    returns a NaN observation at step ``nan_at`` for ids in ``nan_ids``. At step 2 the worker process
    kills itself, as a crashed simulator worker dies: every time for ids in ``die_ids``, on the first
    try only for ids in ``die_once_ids`` (a file in ``marker_dir`` records the try)."""

    def __init__(self, spec: "FakeEnvSpec", task: str) -> None:
        self.spec, self.instruction = spec, get_task(task).instruction

    def _observation(self, render: bool = True) -> Observation:
        rng = np.random.default_rng([self.state, self.t])
        size = self.spec.image_size
        pos = rng.normal(size=3)
        if self.state in self.spec.nan_ids and self.t == self.spec.nan_at:
            pos[0] = np.nan
        agentview, wrist = (rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for _ in range(2))
        return Observation(
            agentview=agentview if render else None, wrist=wrist if render else None,
            eef_pos=pos, eef_quat=np.array([0.0, 0.0, 0.0, 1.0]), gripper_qpos=rng.normal(size=2),
            object_pos=rng.normal(size=3))

    def reset(self, init_state_id: int) -> Observation:
        self.state, self.t = init_state_id, 0
        return self._observation()

    def step(self, action: np.ndarray, render: bool = True) -> StepResult:
        time.sleep(self.spec.step_seconds)
        self.t += 1
        if self.t == 2 and self.state in self.spec.die_ids | self.spec.die_once_ids:
            marker = Path(self.spec.marker_dir or ".") / f"died-{self.state}"
            if self.state in self.spec.die_ids or not marker.exists():
                marker.touch()
                os.kill(os.getpid(), signal.SIGKILL)
        success = self.state not in self.spec.never and self.t >= 3 + self.state % 4
        return StepResult(self._observation(render), float(success), success)

    def progress(self) -> float:
        """Task progress: flat for the ``never`` states (a stalled rollout), rising otherwise."""
        return 0.0 if self.state in self.spec.never else min(1.0, self.t / 3)

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class FakeEnvSpec:
    image_size: int = 8
    step_seconds: float = 0.0
    never: frozenset = frozenset()
    nan_ids: frozenset = frozenset()
    nan_at: int = 2
    die_ids: frozenset = frozenset()
    die_once_ids: frozenset = frozenset()
    marker_dir: str | None = None

    def build(self, task: str) -> FakeEnv:
        return FakeEnv(self, task)


class FakeController:
    def __init__(self, action_source: str = "expert", policy_version: str = "fake-expert",
                 seeded: bool = False) -> None:
        self.action_source, self.policy_version, self.seeded = action_source, policy_version, seeded

    def reset(self, observation, episode_seed: int, instruction: str) -> None:
        self.t = 0
        # seeded: a stochastic policy's noise, drawn from the episode seed it is reset with
        self.noise = np.random.default_rng(episode_seed).normal(0, 0.1, 7).astype(np.float32) if self.seeded else 0

    def act(self, observation) -> np.ndarray:
        if self.reads_images_next():
            assert observation.agentview is not None and observation.wrist is not None
        self.t += 1
        return np.tanh(np.arange(7, dtype=np.float32) * 0.1 * self.t + self.noise)

    def reads_images_next(self) -> bool:
        return self.t % 3 == 0  # like a policy replanning every 3 steps


@dataclass(frozen=True)
class FakeControllerSpec:
    policy_version: str = "fake-expert"
    action_source: str = "expert"
    seeded: bool = False

    def build(self, task: str) -> FakeController:
        return FakeController(self.action_source, self.policy_version, self.seeded)
