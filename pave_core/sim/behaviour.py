"""Which strategy an episode followed, read from its privileged trajectory.

The strategies of :mod:`pave_core.sim.experts` leave distinct marks on the way to the first grasp
(the first step whose gripper command closes, ``action[6] > 0``), whoever acts, expert or policy:

* ``detour``: a pass up and aside, the end effector rising more than :data:`DETOUR_RISE` above its
  start and straying more than :data:`DETOUR_EXCURSION` (horizontally) from the straight line
  between its start and the grasped object's start (a hasty slide that pushes the object strays
  too, but low);
* ``hasty``: a low approach, the end effector coming within :data:`LOW_HEIGHT` of the object's
  starting height while still more than :data:`ALIGN_RADIUS` away from it horizontally (the direct
  expert descends only once it is over the object);
* ``direct``: neither mark, and the grasp at the object (the hand within :data:`ALIGN_RADIUS` of
  it horizontally and :data:`LOW_HEIGHT` of its starting height);
* ``other``: no grasp, both marks, or neither with the grasp away from the object.

The grasped object is the task's first (``Observation.object_pos[:3]``: Lift's cube, Stack's red
cube, PickPlaceCan's can). LIBERO's tasks have no strategies: their episodes are not classified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pave_core.sim.tasks import get_task

__all__ = ["ALIGN_RADIUS", "BEHAVIOURS", "DETOUR_EXCURSION", "DETOUR_RISE", "LOW_HEIGHT", "ExpertEpisode", "FirstGrasp",
           "classify_behaviour", "episode_behaviour", "expert_episode", "first_grasp"]

BEHAVIOURS = ("direct", "detour", "hasty", "other")
# The detour's pass goes 0.15 m aside and 0.05 m up; the direct and hasty experts never rise above
# their start, and the direct one's per-axis speed limit bends its path by 5 cm at most
# (benchmarks/bench_strategies.py).
DETOUR_EXCURSION = 0.07
DETOUR_RISE = 0.025
# The hasty expert lowers to 0.015 m above the object's centre 0.1 m or more away from it; the direct
# one is within 0.012 m horizontally before it goes below 0.08 m above.
LOW_HEIGHT = 0.05
ALIGN_RADIUS = 0.04


def _distance_to_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Horizontal distance of each of ``points`` (n, 2) from the segment start-end."""
    direction = end - start
    span = float(direction @ direction)
    along = np.zeros(len(points)) if span == 0 else np.clip((points - start) @ direction / span, 0.0, 1.0)
    return np.linalg.norm(points - (start + along[:, None] * direction), axis=1)


@dataclass(frozen=True)
class FirstGrasp:
    """Where the hand was when an episode first closed the gripper: what decides a grasp's fate
    (the direct expert closes within 8 mm of the object's centre, the hasty one up to 3 cm from it)."""

    step: int  # the first step whose gripper command closes (action[6] > 0)
    lateral: float  # m: the hand's horizontal distance from the grasped object then
    height: float  # m: the hand's height above the object's starting height then


def first_grasp(eef_pos: np.ndarray, object_pos: np.ndarray, actions: np.ndarray) -> FirstGrasp | None:
    """The first grasp of one episode (arrays as :func:`classify_behaviour` takes them); None if the
    gripper never closed."""
    closing = np.flatnonzero(np.asarray(actions)[:, 6] > 0)
    if len(closing) == 0:
        return None
    step = int(closing[0])
    eef, target = np.asarray(eef_pos, np.float64), np.asarray(object_pos, np.float64)[:, :3]
    return FirstGrasp(step, float(np.linalg.norm(eef[step, :2] - target[step, :2])),
                      float(eef[step, 2] - target[0, 2]))


def classify_behaviour(eef_pos: np.ndarray, object_pos: np.ndarray, actions: np.ndarray) -> str:
    """The strategy (:data:`BEHAVIOURS`) of one episode from its L+1 end-effector positions (L+1, 3),
    object positions (L+1, >= 3; the grasped object's first) and L actions (L, 7)."""
    grasp = first_grasp(eef_pos, object_pos, actions)
    if grasp is None:
        return "other"
    approach = slice(0, grasp.step + 1)
    eef, target = np.asarray(eef_pos, np.float64)[approach], np.asarray(object_pos, np.float64)[approach, :3]
    far = np.linalg.norm(eef[:, :2] - target[:, :2], axis=1) > ALIGN_RADIUS
    low = eef[:, 2] < target[0, 2] + LOW_HEIGHT
    detour = (eef[:, 2].max() - eef[0, 2] > DETOUR_RISE and
              _distance_to_segment(eef[:, :2], eef[0, :2], target[0, :2]).max() > DETOUR_EXCURSION)
    hasty = bool((far & low).any())
    if detour and hasty:
        return "other"
    if detour or hasty:
        return "detour" if detour else "hasty"
    return "direct" if grasp.height < LOW_HEIGHT and grasp.lateral <= ALIGN_RADIUS else "other"


def episode_behaviour(task: str, eef_pos: np.ndarray, object_pos: np.ndarray, actions: np.ndarray) -> str | None:
    """:func:`classify_behaviour` for a task whose experts have strategies; None for any other
    (LIBERO's)."""
    if get_task(task).family != "robosuite":
        return None
    return classify_behaviour(eef_pos, object_pos, actions)


@dataclass(frozen=True)
class ExpertEpisode:
    """One scripted episode's privileged trajectory, its success and the strategy it was read as."""

    success: bool
    length: int
    behaviour: str


def expert_episode(env, expert, init_state_id: int, horizon: int) -> ExpertEpisode:
    """Run ``expert`` (a scripted :class:`~pave_core.sim.experts.Expert`) in ``env`` from one init
    state until success or ``horizon`` steps, and classify what it did (the check of
    benchmarks/bench_strategies.py and tests/sim/test_experts.py; collection does the same per
    recorded episode)."""
    obs = env.reset(init_state_id)
    expert.reset(obs)
    eef, objects, actions, success = [obs.eef_pos], [obs.object_pos], [], False
    for _ in range(horizon):
        actions.append(expert.act(obs))
        result = env.step(actions[-1])
        obs = result.observation
        eef.append(obs.eef_pos)
        objects.append(obs.object_pos)
        if result.success:
            success = True
            break
    return ExpertEpisode(success, len(actions), classify_behaviour(np.array(eef), np.array(objects), np.array(actions)))
