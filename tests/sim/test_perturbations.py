"""Each perturbation changes what the policy sees (or where the episode starts) along its own
dimension, and nothing else; draws are a pure function of (seed, dimension, task, state)."""

import numpy as np
import pytest

from pave_core.sim.families import make_env
from pave_core.sim.perturbations import DIMENSIONS, PerturbedEnvSpec
from tests.observations import FIELDS

pytestmark = pytest.mark.sim

STATE = 3000007
PROPRIO = {"eef_pos", "eef_quat", "gripper_qpos"}
# what each dimension may change in the first observation (instruction included)
CHANGES = {
    "camera": {"agentview"},
    "robot_init": {"agentview", "wrist", "eef_pos", "eef_quat"},
    "language": {"instruction"},
    "lighting": {"agentview", "wrist"},
    "background": {"agentview", "wrist"},
    "sensor_noise": {"agentview", "wrist"} | PROPRIO,
    "object_layout": {"agentview", "wrist", "object_pos"},
}
# dimensions that leave the simulated world itself untouched (its qpos after reset and a step)
SAME_WORLD = {"camera", "language", "lighting", "background", "sensor_noise"}
ACTION = np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.0, -1.0])


@pytest.fixture(scope="module")
def plain():
    env = make_env("Lift")
    first = env.reset(STATE)
    qpos = env.raw.sim.data.qpos.copy()
    after = env.step(ACTION).observation
    yield first, qpos, after, env.raw.sim.data.qpos.copy(), env.instruction
    env.close()


def _changed(a, b) -> set[str]:
    return {f for f in FIELDS if not np.array_equal(getattr(a, f), getattr(b, f))}


def test_every_dimension_is_covered():
    assert set(CHANGES) == set(DIMENSIONS)


@pytest.mark.parametrize("dimension", sorted(DIMENSIONS))
def test_perturbation_changes_its_dimension_and_nothing_else(plain, dimension):
    first, qpos, after, qpos_after, instruction = plain
    env = PerturbedEnvSpec(dimension, strength=1.0, seed=0).build("Lift")
    try:
        observation = env.reset(STATE)
        changed = _changed(observation, first) | ({"instruction"} if env.instruction != instruction else set())
        assert changed == CHANGES[dimension]
        world_qpos = env.raw.sim.data.qpos.copy()
        stepped = env.step(ACTION).observation
        if dimension in SAME_WORLD:
            np.testing.assert_array_equal(world_qpos, qpos)
            np.testing.assert_array_equal(env.raw.sim.data.qpos, qpos_after)
            np.testing.assert_array_equal(stepped.object_pos, after.object_pos)
        else:
            assert not np.array_equal(world_qpos, qpos)
        again = env.reset(STATE)  # the same episode draws the same perturbation (noise included)
        assert not _changed(again, observation)
    finally:
        env.close()


@pytest.mark.parametrize("dimension", sorted(DIMENSIONS))
def test_zero_strength_is_the_unperturbed_episode(plain, dimension):
    first, _, _, _, instruction = plain
    env = PerturbedEnvSpec(dimension, strength=0.0, seed=0).build("Lift")
    try:
        assert not _changed(env.reset(STATE), first) and env.instruction == instruction
    finally:
        env.close()


def test_sensor_noise_does_not_depend_on_which_images_were_rendered():
    env = PerturbedEnvSpec("sensor_noise", strength=1.0, seed=0).build("Lift")
    try:
        env.reset(STATE)
        skipped = env.step(ACTION, render=False).observation
        after_skipped = env.step(ACTION).observation
        env.reset(STATE)
        env.step(ACTION)
        after_rendered = env.step(ACTION).observation
        assert skipped.agentview is None and skipped.wrist is None
        assert not _changed(after_skipped, after_rendered)
    finally:
        env.close()


def test_unknown_dimension_is_refused():
    with pytest.raises(ValueError, match="unknown perturbation dimension 'fog'"):
        PerturbedEnvSpec("fog")
