"""The behaviour classifier: hand-made trajectories, then the scripted experts' own episodes."""

import numpy as np
import pytest

from pave_core.sim.behaviour import classify_behaviour, episode_behaviour, first_grasp

CUBE = np.array([0.0, 0.0, 0.83])
START = np.array([-0.1, 0.0, 1.0])


def _trajectory(*waypoints, steps_per_leg=10, close_steps=5):
    """End-effector positions through ``waypoints`` (linear legs), a cube that stays at CUBE, and
    actions that close the gripper for the last ``close_steps`` steps."""
    points = [START]
    for a, b in zip((START,) + waypoints, waypoints):
        points += [a + (b - a) * (i + 1) / steps_per_leg for i in range(steps_per_leg)]
    points += [points[-1]] * close_steps
    eef = np.array(points)
    actions = np.zeros((len(eef) - 1, 7), np.float32)
    actions[:, 6] = -1.0
    actions[len(actions) - close_steps:, 6] = 1.0
    return eef, np.tile(CUBE, (len(eef), 1)), actions


def test_direct_goes_above_then_down():
    assert classify_behaviour(*_trajectory(CUBE + [0, 0, 0.10], CUBE)) == "direct"


def test_detour_strays_sideways_first():
    assert classify_behaviour(*_trajectory(START + [0, 0.15, 0.05], CUBE + [0, 0, 0.10], CUBE)) == "detour"


def test_hasty_comes_low_far_from_the_object():
    low = np.array([-0.1, 0.0, CUBE[2] + 0.015])
    assert classify_behaviour(*_trajectory(low, CUBE + [-0.02, 0, 0.015])) == "hasty"


def test_first_grasp_is_where_the_hand_was_when_the_gripper_first_closed():
    eef, objects, actions = _trajectory(np.array([-0.1, 0.0, CUBE[2] + 0.015]), CUBE + [-0.02, 0, 0.015])
    grasp = first_grasp(eef, objects, actions)
    assert (grasp.step, grasp.lateral, grasp.height) == (len(actions) - 5, pytest.approx(0.02), pytest.approx(0.015))
    pushed = objects.copy()
    pushed[grasp.step:, 0] -= 0.02  # pushed under the hand as it closed: lateral from where the object is then
    assert first_grasp(eef, pushed, actions).lateral == pytest.approx(0.0, abs=1e-9)
    actions[:, 6] = -1.0
    assert first_grasp(eef, objects, actions) is None


def test_a_small_bend_or_a_low_push_aside_is_not_a_detour():
    assert classify_behaviour(*_trajectory(START + [0.05, 0.05, -0.05], CUBE + [0, 0, 0.10], CUBE)) == "direct"
    assert classify_behaviour(*_trajectory(START + [0, 0.15, -0.05], CUBE + [0, 0, 0.10], CUBE)) == "direct"
    pushed = _trajectory(np.array([-0.1, 0.0, CUBE[2] + 0.015]), np.array([-0.05, 0.12, CUBE[2] + 0.015]))
    assert classify_behaviour(*pushed) == "hasty"


def test_no_grasp_or_both_marks_is_other():
    eef, objects, actions = _trajectory(CUBE + [0, 0, 0.10], CUBE)
    actions[:, 6] = -1.0
    assert classify_behaviour(eef, objects, actions) == "other"
    both = _trajectory(START + [0, 0.15, 0.05], np.array([-0.1, 0.15, CUBE[2]]), CUBE)
    assert classify_behaviour(*both) == "other"
    grasping_air = _trajectory(CUBE + [0.1, 0.1, 0.10])  # closes far above and beside the object
    assert classify_behaviour(*grasping_air) == "other"


def test_only_the_approach_before_the_first_grasp_counts():
    # a detour-like excursion after the grasp (carrying the object aside) leaves a direct episode direct
    eef, objects, actions = _trajectory(CUBE + [0, 0, 0.10], CUBE, START + [0, 0.3, 0.05], close_steps=0)
    actions[20:, 6] = 1.0
    assert classify_behaviour(eef, objects, actions) == "direct"


def test_libero_episodes_are_not_classified():
    assert episode_behaviour("libero_object.0", *_trajectory(CUBE + [0, 0, 0.1], CUBE)) is None
    assert episode_behaviour("Lift", *_trajectory(CUBE + [0, 0, 0.1], CUBE)) == "direct"
