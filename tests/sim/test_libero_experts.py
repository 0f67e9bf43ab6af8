"""The LIBERO scripted experts (pave_core.sim.libero_experts): scripted episodes succeed.

The full measurement (10 tasks x 50 episodes, both splits) is benchmarks/bench_libero_experts.py;
here one task, cameras off (rendering does not change the physics). libero_object.1 (cream
cheese) is the hardest grasp: a flat box taken with the fingers turned, next to a tall neighbour.
libero_spatial: two fixed init states each of the task whose grasp side is not the robot's
(libero_spatial.0) and the drawer task (libero_spatial.4), and the drawer on a dev placement placed
as the fixed states are, with its bowl against the robot's side wall.
"""

import numpy as np
import pytest

pytest.importorskip("libero", reason="LIBERO not installed (the 'libero' extra)")

from pave_core.episodes.splits import init_state_ids  # noqa: E402
from pave_core.sim.experts import finger_axis_angle  # noqa: E402
from pave_core.sim.families import make_expert  # noqa: E402
from pave_core.sim.libero_experts import (  # noqa: E402
    BOWL_SIDES,
    GRASPS,
    drawer_grasp_side,
    libero_object_name,
    libero_spatial_where,
)
from pave_core.sim.tasks import get_task, task_names  # noqa: E402

pytestmark = pytest.mark.sim

TASK = "libero_object.1"


@pytest.fixture(scope="module")
def env():
    from pave_core.sim.families import make_env

    with make_env(TASK, render=False) as e:
        yield e


def run_episode(env, init_id, task=TASK, placed_state=None):
    """One expert episode to success or the step limit: (success, actions, pad angle at grasp);
    ``placed_state`` over the reset's own placement, as a fixed init state is placed."""
    expert = make_expert(task)
    env.placed_state = placed_state
    obs = env.reset(init_id)
    expert.reset(obs)
    actions, pads = [], None
    for _ in range(env.horizon):
        a = expert.act(obs)
        actions.append(a)
        if expert.phase == "close" and pads is None:
            pads = (_pad_angle(env), finger_axis_angle(obs.eef_quat))
        res = env.step(a, render=False)
        obs = res.observation
        if res.success:
            return True, np.array(actions), pads
    return False, np.array(actions), pads


def _pad_angle(env) -> float:
    """Direction (world xy, modulo pi) of the line between the two finger pads, from the sim."""
    model, data = env.raw.sim.model, env.raw.sim.data
    p1, p2 = (data.geom_xpos[model.geom_name2id(f"gripper0_right_finger{i}_pad_collision")] for i in (1, 2))
    v = p2 - p1
    return float(np.arctan2(v[1], v[0]))


def _wrapped(a: float) -> float:
    """An angle between two undirected lines, in [-pi/2, pi/2)."""
    return float((a + np.pi / 2) % np.pi - np.pi / 2)


@pytest.mark.parametrize("split", ["demo", "dev"])
def test_expert_succeeds_within_step_limit(env, split):
    # offset 1 of demo and of dev: placements where the hand, with the fingers along y, lands on the
    # neighbouring tomato-sauce can and the grasp misses (the grasp table is chosen on these splits;
    # LIBERO's fixed states, the held-out split, are only ever reported by the benchmark).
    init_id = init_state_ids(split, 1, offset=1)[0]
    ok, actions, pads = run_episode(env, init_id)
    assert ok, f"{TASK} expert failed on init_state_id={init_id}"
    assert len(actions) <= get_task(TASK).horizon == 280
    assert actions.shape[1] == 7 and actions.dtype == np.float32
    assert np.all(np.abs(actions) <= 1.0)
    assert set(np.unique(actions[:, 6])) <= {-1.0, 1.0}
    assert np.all(actions[:, 3:5] == 0.0)  # no roll or pitch
    # At the grasp the fingers are where the table says, measured on the pads themselves (the
    # Observation's eef_quat is the hand's frame, whose y axis is the finger line).
    pad_angle, quat_angle = pads
    assert abs(_wrapped(pad_angle - quat_angle)) < 0.05
    assert abs(_wrapped(pad_angle - GRASPS["cream_cheese"].fingers)) < 0.1


def test_expert_deterministic(env):
    init_id = init_state_ids("demo", 1, offset=2)[0]
    _, a, _ = run_episode(env, init_id)
    _, b, _ = run_episode(env, init_id)
    np.testing.assert_array_equal(a, b)


def test_every_libero_object_task_has_a_grasp():
    names = [t for t in task_names() if get_task(t).suite == "libero_object"]
    assert len(names) == 10
    assert sorted(libero_object_name(get_task(t).env_name) for t in names) == sorted(GRASPS)


def test_other_suites_and_bad_names_refused():
    with pytest.raises(NotImplementedError, match="libero_goal.0.*libero_spatial and libero_object only"):
        make_expert("libero_goal.0")
    with pytest.raises(NotImplementedError, match="libero_spatial_swap.0"):
        make_expert("libero_spatial_swap.0")  # a LIBERO-PRO variant: another layout, no expert
    with pytest.raises(ValueError, match="pick_up_the_bowl"):
        libero_object_name("pick_up_the_bowl")
    with pytest.raises(ValueError, match="pick_up_the_black_bowl_on_the_floor"):
        libero_spatial_where("pick_up_the_black_bowl_on_the_floor_and_place_it_on_the_plate")


def test_every_libero_spatial_task_has_a_grasp_side():
    names = [t for t in task_names() if get_task(t).suite == "libero_spatial"]
    assert len(names) == 10
    assert sorted(libero_spatial_where(get_task(t).env_name) for t in names) == sorted(BOWL_SIDES)
    assert make_expert("libero_spatial.4").task == "libero_spatial.4"


@pytest.mark.parametrize("task", ["libero_spatial.0", "libero_spatial.4"])
def test_spatial_expert_succeeds_on_fixed_states(task):
    # LIBERO's fixed init states 0 and 1 (the expert was tuned on dev placements); the full
    # measurement is bench_libero_experts.py --suite libero_spatial.
    from pave_core.sim.families import make_env

    with make_env(task, render=False) as env:
        ids = init_state_ids("heldout", 2)
        runs = [run_episode(env, i, task) for i in ids]
        for init_id, (ok, actions, _) in zip(ids, runs):
            assert ok, f"{task} expert failed on fixed init state {init_id}"
            assert len(actions) <= get_task(task).horizon == 220
            assert np.all(np.abs(actions) <= 1.0) and np.all(actions[:, 3:5] == 0.0)
        # deterministic: the same state, the same actions
        np.testing.assert_array_equal(run_episode(env, ids[0], task)[1], runs[0][1])


def test_the_drawer_bowl_is_taken_on_the_side_away_from_the_nearer_wall():
    drawer = np.array([0.075, -0.15, 1.09])
    assert drawer_grasp_side(drawer + [-0.016, 0.0, 0.0], drawer) == 0.0  # near the robot's wall: far side
    assert drawer_grasp_side(drawer + [0.003, 0.0, 0.0], drawer) == np.pi  # the robot's side
    assert drawer_grasp_side(drawer, drawer) == np.pi


def test_the_drawer_expert_takes_a_bowl_lying_against_the_robot_s_wall():
    # dev placement 0's state over placement 1's fixtures, as LIBERO places a fixed state: the bowl
    # lies 16 mm toward the robot from the drawer's centre, where the robot's-side grasp pinned the
    # outer finger on the wall and the bowl slipped out (benchmarks/bench_libero_experts.py dev-placed)
    from pave_core.sim.families import make_env

    objects, fixtures = init_state_ids("dev", 2)
    with make_env("libero_spatial.4", render=False) as env:
        env.reset(objects)
        state = env.initial_state
        obs = env.reset(fixtures)
        env.placed_state = state
        placed = env.reset(fixtures)
        drawer = placed.object_pos[6:9]
        assert placed.object_pos[0] - drawer[0] < -0.01
        # the cabinet is the second placement's (its drawer open as far as the first's state has it)
        np.testing.assert_allclose(drawer, obs.object_pos[6:9], atol=0.002)
        ok, actions, _ = run_episode(env, fixtures, "libero_spatial.4", placed_state=state)
        assert ok, "the drawer expert failed with the bowl against the robot's side wall"
