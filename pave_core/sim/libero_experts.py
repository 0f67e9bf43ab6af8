"""Scripted experts for LIBERO's libero_object suite (pick the named object, drop it in the basket)
and libero_spatial suite (pick up the black bowl somewhere, place it on the plate).

The ten libero_object tasks ("pick up the X and place it in the basket") share one scene layout:
the robot stands on the floor, the target object starts in a 5 cm square region in front of it
(centred at (-0.12, -0.24) or (0.05, -0.1)), the basket in another at world y = 0.26, five other
objects in fixed regions around. LIBERO's goal is ``(In X basket_1_contain_region)``: the
object's body position inside the basket's contain-region site (a box of half-size
0.061 x 0.061 x 0.069 m centred 0.072 m above the basket's origin, LIBERO's
``SiteObject.in_box``); contact with the basket is not required
(``SiteObjectState.check_contact`` is always true).

The expert is a :class:`~pave_core.sim.experts.WaypointExpert` over privileged positions: it reads
``obs.object_pos = (object xyz, basket xyz)`` (the order of :mod:`pave_core.sim.libero`'s
observation), moves above the object with the fingers turned to the object's narrow side, descends,
closes, lifts until the object's bottom clears the basket rim, carries the object (not the hand)
over the basket centre, lowers it, opens and retreats. Orientation comes from a per-object table,
not from the simulator: LIBERO places each libero_object object with a fixed orientation (its
samplers' ``rotation`` is a single angle), so the narrow side's direction is a property of the
object. Everything is a pure function of the observations since ``reset``, so episodes are
deterministic.

libero_spatial's ten tasks share one table scene (a ramekin, a cookie box, a plate, a wooden
cabinet, a flat stove and two black bowls); the bowl to move is the first object of interest, the
plate the second. LIBERO's goal is ``(On akita_black_bowl_1 plate_1)``: the plate's
``check_ontop``, i.e. the bowl in contact with the plate, its origin within 0.03 m of the plate's
in xy and not below the plate's origin. The bowl (0.108 m across) is wider than the Panda's 0.08 m
opening, so :func:`libero_spatial_expert` takes its rim, one finger inside, one outside, on a side
that depends on the task (:data:`BOWL_SIDES`), and runs the same phases (:func:`_pick_place_expert`)
with the bowl's heights; from the top drawer it first drags the bowl out from under the cabinet's
top (a ``pull`` phase).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from pave_core.sim.env import Observation
from pave_core.sim.experts import (
    CLOSE,
    OPEN,
    Phase,
    WaypointExpert,
    _here,
    _hold,
    _store_eef,
)
from pave_core.sim.tasks import SCRIPTED_LIBERO_SUITES, TaskSpec

__all__ = ["GRASPS", "Grasp", "libero_object_expert", "libero_object_name", "libero_spatial_expert", "make_libero_expert"]

# Scene constants (libero_object's floor scene, metres, world frame).
_BASKET_RIM = 0.15  # basket rim above the basket body's origin (mesh top at +0.146)
_RIM_CLEARANCE = 0.03  # the carried object's bottom passes this far above the rim
_DROP_BOTTOM = 0.04  # object bottom above the basket origin when released (its floor is at +0.01)
# Lowest eef site height at a grasp: the finger meshes reach 0.0099 m below the site (the floor is
# at z = 0), the pads span -0.005..+0.012 m about it, so a flat box (0.018 m tall) is held over
# 0.011 m of its side.
_MIN_GRASP_Z = 0.011
# The Panda hand's underside is 0.03 m above the eef site (its fingers are that short): it stays
# this far above a grasped object's top.
_HAND_ABOVE_SITE = 0.03
_TOP_CLEARANCE = 0.005
_APPROACH_ABOVE_TOP = 0.06  # eef site over the object's top before the descent
_MAX_TRAVEL_Z = 0.42  # the arm's comfortable reach above the basket
_MAX_SLIP = 0.03  # how far a held object's origin may be from the eef beyond its extent


@dataclass(frozen=True)
class Grasp:
    """How to grasp one libero_object object.

    Attributes:
        bottom: depth of the object's lowest point below its body origin, standing as LIBERO
            places it [m] (its collision geometry); sets the lift and drop heights.
        top: height of its highest point above the origin [m]; caps the grasp height.
        fingers: direction (world xy, radians, modulo pi) of the line through the fingers at
            the grasp (``experts.finger_axis_angle``): across the object's narrow side.

    The eef site goes to the object's origin (its middle) where the fingers reach that deep: the
    hand's underside is ``_HAND_ABOVE_SITE`` above the site, so an object taller than that is taken
    higher, the hand ``_TOP_CLEARANCE`` above its top; a flat one at ``_MIN_GRASP_Z``.
    """

    bottom: float
    top: float
    fingers: float

    def grasp_dz(self) -> float:
        """Height of the eef site above the object's origin at the grasp (before the floor clip)."""
        return max(0.0, self.top + _TOP_CLEARANCE - _HAND_ABOVE_SITE)


_ALONG_X = 0.0
# Boxes are taken across their narrow side (world y) turned 30 degrees clockwise: the hand is
# 0.2 m long along the finger line, so with the fingers along y it reaches over the neighbour
# LIBERO places 0.1 m to the -y side of the target region at (0.05, -0.1) (and the one 0.16 m to
# +y of the region at (-0.12, -0.24)), whose top is above the hand's underside; turned, its ends
# clear both while the fingers still fit across the box (its 0.042 m side is 0.049 m along a line
# 30 degrees off).
_ACROSS_BOX = np.pi / 2 - np.pi / 6
#: Per-object grasps: extents about the body origin from the collision geometry; horizontal
#: extents (x by y, m) as placed in the comments. The Panda opens to 0.08 m. The hand's long side
#: is kept along world x (toward and away from the robot) where the object allows it: the
#: neighbours in LIBERO's layouts sit to the sides.
GRASPS: dict[str, Grasp] = {
    # Cans, 0.063 x 0.063.
    "alphabet_soup": Grasp(bottom=0.038, top=0.038, fingers=_ALONG_X),
    "tomato_sauce": Grasp(bottom=0.038, top=0.038, fingers=_ALONG_X),
    # Cartons, 0.052 x 0.053, 0.131 tall.
    "milk": Grasp(bottom=0.070, top=0.061, fingers=_ALONG_X),
    "orange_juice": Grasp(bottom=0.070, top=0.061, fingers=_ALONG_X),
    # Flat bottles, narrow along x (0.030-0.037 x 0.046-0.057), 0.107-0.146 tall.
    "salad_dressing": Grasp(bottom=0.073, top=0.073, fingers=_ALONG_X),
    "ketchup": Grasp(bottom=0.072, top=0.073, fingers=_ALONG_X),
    "bbq_sauce": Grasp(bottom=0.055, top=0.052, fingers=_ALONG_X),
    # Flat boxes, 0.076-0.082 x 0.040-0.046, 0.018-0.027 tall.
    "cream_cheese": Grasp(bottom=0.009, top=0.009, fingers=_ACROSS_BOX),
    "butter": Grasp(bottom=0.009, top=0.009, fingers=_ACROSS_BOX),
    "chocolate_pudding": Grasp(bottom=0.013, top=0.014, fingers=_ACROSS_BOX),
}

_TASK_RE = re.compile(r"^pick_up_the_(?P<key>[a-z_]+?)_and_place_it_in_the_basket$")


def _task_key(pattern: re.Pattern, libero_task: str, known: dict, suite: str, what: str) -> str:
    """The ``key`` group of ``pattern`` in a LIBERO task name, if ``known`` has an entry for it."""
    match = pattern.match(libero_task)
    if match is None or match["key"] not in known:
        raise ValueError(f"no {suite} expert for LIBERO task {libero_task!r}; known {what}: {', '.join(known)}")
    return match["key"]


def libero_object_name(libero_task: str) -> str:
    """The object of a libero_object task from its LIBERO name (its bddl file's stem).

    Raises:
        ValueError: for a name that is not a libero_object pick-and-place task, or an object
            without an entry in :data:`GRASPS`.
    """
    return _task_key(_TASK_RE, libero_task, GRASPS, "libero_object", "objects")


def _obj(obs: Observation) -> np.ndarray:
    """The target object's position: the first of the adapter's objects of interest (bddl order)."""
    return obs.object_pos[:3]


def _basket(obs: Observation) -> np.ndarray:
    """The basket's position: the second object of interest in every libero_object bddl."""
    return obs.object_pos[3:6]


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` scaled down to norm ``limit`` if longer."""
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


def _pick_place_expert(
    task: str,
    *,
    fingers: Callable[[Observation, dict], float],
    grasp: Callable[[Observation, dict], np.ndarray],
    approach_z: Callable[[Observation], float],
    travel_z: Callable[[Observation, dict], float],
    goal: Callable[[Observation], np.ndarray],
    drop_z: Callable[[Observation], float],
    reach: float,
    close_steps: int = 8,
    pull: np.ndarray | None = None,
    lift_speed: float = 1.0,
) -> WaypointExpert:
    """The pick-and-place phases both LIBERO experts share, over the first object of interest.

    Args:
        fingers: ``(obs, memo) -> angle``: direction (world xy, radians, modulo pi) of the finger
            line during the approach.
        grasp: ``(obs, memo) -> xyz``: the eef site's position at the grasp.
        approach_z: the eef site's height over the grasp point before the descent (never lower
            than the hand already is: it does not sweep down through the neighbours).
        travel_z: ``(obs, memo) -> z`` the eef height the lift rises to (``memo["grasp"]`` and
            ``memo["obj_at_grasp"]`` are set); the carry keeps the object at the height this gives it.
        goal: the place target's position (its xy is where the object goes).
        drop_z: the object origin's height when released.
        reach: bound on the hand-object offset the carry corrects for (the object's size plus a
            slip), so an object that was not picked up sends the hand over the goal, not chasing
            the object's offset out of reach.
        close_steps: steps the gripper closes, not moving, before the lift (the fingers close
            about 6 mm a step each side together: 8 steps close on a 0.03 m object, a thin rim
            from the full 0.08 m opening takes 14).
        pull: an optional move (world xyz, m) of the closed hand before the lift (a bowl dragged
            out from under the cabinet's top before it rises); the lift and the carry heights are
            then measured from where the pull ended.
        lift_speed: the lift's speed limit (1.0: 0.05 m a step).
    """
    def above(obs: Observation, memo: dict) -> np.ndarray:
        return np.array([*grasp(obs, memo)[:2], max(obs.eef_pos[2], approach_z(obs))])

    def lift(obs: Observation, memo: dict) -> np.ndarray:
        return np.array([*memo["grasp"][:2], travel_z(obs, memo)])

    def carry(obj_z):
        # Put the object (not the hand) at obj_z over the goal: target + (eef - object), so a grasp
        # that slipped or tilted still lands the object's origin there.
        def f(obs: Observation, memo: dict) -> np.ndarray:
            target = np.array([*goal(obs)[:2], obj_z(obs, memo)])
            return target + _clip_norm(obs.eef_pos - _obj(obs), reach)

        return f

    def high_obj_z(obs: Observation, memo: dict) -> float:
        return travel_z(obs, memo) - memo["grasp"][2] + memo["obj_at_grasp"][2]

    def remember_grasp(obs: Observation, memo: dict) -> None:
        memo["grasp"] = obs.eef_pos.copy()
        memo["obj_at_grasp"] = _obj(obs).copy()

    return WaypointExpert(
        task,
        [
            Phase("above", above, OPEN, tol=0.015, max_steps=60, yaw=fingers),
            Phase(
                "descend", grasp, OPEN, tol=0.004, max_steps=40, speed=0.6, gain=2.0,
                remember=remember_grasp, yaw=fingers,
            ),
            Phase("close", _hold("grasp"), CLOSE, tol=1.0, min_steps=close_steps, max_steps=close_steps),
            *(
                [Phase("pull", lambda o, m: m["grasp"] + pull, CLOSE, tol=0.008, max_steps=20,
                       speed=0.4, remember=remember_grasp)]
                if pull is not None else []
            ),
            Phase("lift", lift, CLOSE, tol=0.02, max_steps=60, speed=lift_speed),
            Phase("carry", carry(high_obj_z), CLOSE, tol=0.02, max_steps=80),
            Phase(
                "lower", carry(lambda o, m: drop_z(o)), CLOSE, tol=0.015, max_steps=40, speed=0.5,
                remember=_store_eef("release"),
            ),
            Phase("release", _here, OPEN, tol=1.0, min_steps=6, max_steps=6),
            Phase("retreat", lambda o, m: m["release"] + np.array([0, 0, 0.1]), OPEN, tol=0.0,
                  max_steps=10**9),
        ],
    )


def libero_object_expert(task: str, obj: str) -> WaypointExpert:
    """The waypoint expert for registered task ``task``, whose object is ``obj`` (a GRASPS key)."""
    g = GRASPS[obj]

    def grasp(obs: Observation, memo: dict) -> np.ndarray:
        return np.array([*_obj(obs)[:2], max(_obj(obs)[2] + g.grasp_dz(), _MIN_GRASP_Z)])

    def travel_z(obs: Observation, memo: dict) -> float:
        # The eef height at which the object's bottom (as grasped) clears the basket rim.
        bottom = memo["obj_at_grasp"][2] - g.bottom
        rim = _basket(obs)[2] + _BASKET_RIM + _RIM_CLEARANCE
        return min(memo["grasp"][2] + rim - bottom, _MAX_TRAVEL_Z)

    return _pick_place_expert(
        task,
        fingers=lambda obs, memo: g.fingers,
        grasp=grasp,
        # Over the object, the fingertips 5 cm above its top (the eef site 6 cm).
        approach_z=lambda obs: _obj(obs)[2] + g.top + _APPROACH_ABOVE_TOP,
        travel_z=travel_z,
        goal=_basket,
        drop_z=lambda obs: _basket(obs)[2] + _DROP_BOTTOM + g.bottom,
        reach=max(g.bottom, g.top) + _MAX_SLIP,
    )


# libero_spatial: akita black bowl (LIBERO's google-scanned ``akita_black_bowl``), measured from its
# collision geometry (box geoms, corners about the body origin): the origin is at the bottom
# (lowest point +0.0016 m), the rim's top at +0.052 m, outer radius 0.054 m at the rim; the wall is
# a ring of thin boxes (0.0026 m thick) leaning outward, centred at radius 0.047 m, 0.034 m up.
_BOWL_TOP = 0.052
_BOWL_RIM_R = 0.05  # the eef site goes over the rim wall, this far from the bowl's axis
_BOWL_GRASP_DZ = 0.035  # eef site above the bowl's origin at the grasp: pads on the upper wall
_BOWL_CARRY_CLEAR = 0.10  # the carried bowl's bottom this far above the plate's origin (neighbours
# are at most 0.052 m tall above the table)
_BOWL_MIN_LIFT = 0.08  # and at least this far above where it was grasped (over a drawer's 0.056 m walls)
_BOWL_CLOSE_STEPS = 16  # the open fingers (0.086 m apart) close on the 0.003 m wall
_BOWL_DROP_DZ = 0.03  # bowl origin above the plate's origin when released (plate top +0.016 m)
# The bowl hangs from its rim 0.05 m off its axis: a slower lift (0.025 m a step) keeps it in the
# fingers (on dev placements a full-speed lift left a gripped bowl behind).
_BOWL_LIFT_SPEED = 0.5
_DRAWER = "in_the_top_drawer_of_the_wooden_cabinet"
# In the top drawer (its floor 0.16 m above the table, walls 0.056 m high) the bowl's far side
# (world -y) is under the cabinet's top, 0.01 m above the bowl's rim: it is dragged 0.03 m out along
# the drawer's slide (world (0.42, 0.91): the cabinet stands turned 154 degrees; the outer finger
# then runs along the drawer's side wall, not into it), a little up, before it rises.
_DRAWER_PULL = np.array([0.42 * 0.03, 0.91 * 0.03, 0.005])
_ROBOT_SIDE = np.pi  # world -x: toward the robot (its base is at x = -0.66)
_FAR_SIDE = 0.0  # world +x
_MINUS_Y = -np.pi / 2
#: Per-task grasp side (libero_spatial task name -> world xy direction, radians, from the bowl's axis
#: to the grasped point of its rim): the finger line is along it (one finger inside the bowl, one
#: outside), so the hand, 0.2 m long along the finger line, lies over the bowl and beyond the rim on
#: that side. LIBERO's layout is fixed per task up to 2 cm, so the free side is a property of the
#: task: the robot's side unless a neighbour sits there.
BOWL_SIDES: dict[str, float] = {
    # the ramekin is 0.13 m on the robot's side: its rim is where the outer finger would go
    "between_the_plate_and_the_ramekin": _MINUS_Y,
    "next_to_the_ramekin": _ROBOT_SIDE,
    "from_table_center": _ROBOT_SIDE,
    "on_the_cookie_box": _ROBOT_SIDE,
    "in_the_top_drawer_of_the_wooden_cabinet": _ROBOT_SIDE,  # or the far side: drawer_grasp_side
    "on_the_ramekin": _ROBOT_SIDE,
    "next_to_the_cookie_box": _ROBOT_SIDE,
    "on_the_stove": _ROBOT_SIDE,
    "next_to_the_plate": _ROBOT_SIDE,
    "on_the_wooden_cabinet": _ROBOT_SIDE,
}
_SPATIAL_RE = re.compile(r"^pick_up_the_black_bowl_(?P<key>[a-z_]+?)_and_place_it_on_the_plate$")


def libero_spatial_where(libero_task: str) -> str:
    """Where the bowl of a libero_spatial task starts (a :data:`BOWL_SIDES` key), from its LIBERO name.

    Raises:
        ValueError: for a name that is not one of libero_spatial's ten tasks.
    """
    return _task_key(_SPATIAL_RE, libero_task, BOWL_SIDES, "libero_spatial", "bowl places")


def _plate(obs: Observation) -> np.ndarray:
    """The plate's position: the second object of interest in every libero_spatial bddl."""
    return obs.object_pos[3:6]


def drawer_grasp_side(bowl: np.ndarray, drawer: np.ndarray) -> float:
    """The rim side to take a bowl in the top drawer from: away from the side wall it lies nearer.

    The drawer leaves room for the outer finger only on the side the bowl lies away from: with the
    bowl on the robot's side of the drawer's centre (world -x; 11 of the first 30 dev-placed states,
    the cabinet and the state placed apart as in LIBERO's evaluation) the outer finger lands on that
    wall and the bowl slips out at the pull. ``bowl``, ``drawer``: world positions of the bowl's origin
    and the drawer's region site. Chosen on dev placements placed as the fixed states are (the
    robot's side fails for the bowl 8 mm or more toward it, the far side for 3 mm or more away:
    docs/libero_experts.md)."""
    return _FAR_SIDE if bowl[0] < drawer[0] else _ROBOT_SIDE


def libero_spatial_expert(task: str, where: str) -> WaypointExpert:
    """The waypoint expert for registered libero_spatial task ``task``, whose bowl starts ``where``
    (a :data:`BOWL_SIDES` key); in the top drawer the side is chosen per episode
    (:func:`drawer_grasp_side`, from the drawer's region, the third position of the observation)."""

    def side(obs: Observation, memo: dict) -> float:
        if "side" not in memo:  # decided from where the bowl lay when the episode began
            memo["side"] = drawer_grasp_side(_obj(obs), obs.object_pos[6:9]) if where == _DRAWER else BOWL_SIDES[where]
        return memo["side"]

    def grasp(obs: Observation, memo: dict) -> np.ndarray:
        angle = side(obs, memo)
        return _obj(obs) + np.array([_BOWL_RIM_R * np.cos(angle), _BOWL_RIM_R * np.sin(angle), _BOWL_GRASP_DZ])

    def travel_z(obs: Observation, memo: dict) -> float:
        bottom = max(_plate(obs)[2] + _BOWL_CARRY_CLEAR, memo["obj_at_grasp"][2] + _BOWL_MIN_LIFT)
        return memo["grasp"][2] + bottom - memo["obj_at_grasp"][2]

    return _pick_place_expert(
        task,
        fingers=side,
        grasp=grasp,
        approach_z=lambda obs: _obj(obs)[2] + _BOWL_TOP + _APPROACH_ABOVE_TOP,
        travel_z=travel_z,
        goal=_plate,
        drop_z=lambda obs: _plate(obs)[2] + _BOWL_DROP_DZ,
        reach=float(np.hypot(_BOWL_RIM_R, _BOWL_GRASP_DZ)) + _MAX_SLIP,
        close_steps=_BOWL_CLOSE_STEPS,
        pull=_DRAWER_PULL if where == _DRAWER else None,
        lift_speed=_BOWL_LIFT_SPEED,
    )


def make_libero_expert(spec: TaskSpec) -> WaypointExpert:
    """The scripted expert for LIBERO task ``spec`` (``families.make_expert`` sends LIBERO tasks here).

    Raises:
        NotImplementedError: a task outside libero_object (no expert yet).
    """
    if spec.suite not in SCRIPTED_LIBERO_SUITES:
        raise NotImplementedError(
            f"no scripted expert for task {spec.name!r}: LIBERO experts cover "
            f"{' and '.join(SCRIPTED_LIBERO_SUITES)} only"
        )
    if spec.suite == "libero_spatial":
        return libero_spatial_expert(spec.name, libero_spatial_where(spec.env_name))
    return libero_object_expert(spec.name, libero_object_name(spec.env_name))
