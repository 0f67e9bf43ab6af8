"""Scripted waypoint experts (one per task) producing OSC pose-delta actions.

An expert is a small state machine over *phases*. Each phase names a target end-effector
position (computed from the observation, using the privileged ``obs.object_pos``) and a
gripper command; the arm action is a proportional step toward the target, clipped to the
phase's speed. A phase ends when the target is reached within its tolerance (and it has
run for at least ``min_steps``), or after ``max_steps``. Orientation deltas are 0, with
one exception: Stack's approach may turn the gripper about the vertical (action[5]) so
the open fingers do not land on the green cube when the cubes are close; roll and pitch
deltas are always 0. Gripper -1 opens, +1 closes (robosuite's Panda gripper convention;
the gripper integrates the sign of the command, reaching fully open/closed in 5 steps).

Each robosuite task's expert can follow one of three *strategies* (``pave_core.sim.tasks.STRATEGIES``), all from
the same initial states, which differ visibly in the actions and the states they lead to and decide
the return (the known-answer regime of conf/profile/choices.yaml):

* ``direct``: above the object, straight down, close, go on (fast and reliable).
* ``detour``: first a lateral pass beside and above the start, then the direct sequence (succeeds,
  about twice as long on Lift).
* ``hasty``: skips the alignment above the object: lowers to grasp height 10 cm short of it, slides
  in sideways and closes wherever it stopped, up to 3 cm short of the object's centre (fails on
  about half of the states).

Experts are deterministic: the action is a pure function of the observations seen since
``reset``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pave_core.sim.env import ACTION_DIM, Observation
from pave_core.sim.tasks import STRATEGIES, Strategy, TaskSpec

__all__ = ["Expert", "WaypointExpert", "make_robosuite_expert"]

OPEN, CLOSE = -1.0, 1.0
# OSC_POSE (robosuite BASIC config) maps an action of 1.0 to a 0.05 m position delta and a
# 0.5 rad rotation delta (positive action[5] turns the gripper counter-clockwise seen from
# above). The arm achieves only a fraction of a rotation delta per step, hence the gain.
_POS_SCALE = 0.05
_ROT_SCALE = 0.5
_YAW_GAIN = 3.0

# PickPlaceCan constants (robosuite PickPlace defaults: bin2_pos=(0.1, 0.28, 0.8),
# bin2 size (0.39, 0.49); the Can's compartment is the (+x, +y) quarter of bin2, centred
# at target_bin_placements[3] = (0.1975, 0.4025)). The drop point is pulled a little
# toward the compartment's inner corner so it stays comfortably inside the arm's reach.
_CAN_DROP_XY = np.array([0.175, 0.38])
_CAN_TRAVEL_Z = 1.05  # eef height for transport: the can clears the bin walls
_CAN_DROP_Z = 0.93

# detour: a lateral pass through these points (m, world frame, from the start) before the direct
# sequence: beside and above the start, then beside and above the object, about twice as long as
# direct on Lift (a pass, not a hover: a policy that sees one observation for many steps cannot
# tell when to go on).
_DETOUR_PASS = ((0.0, 0.15, 0.05), (0.12, 0.15, 0.05))
_DETOUR_SPEED = 0.7
# hasty: grasp height above the object's centre, and how far short of it the slide may stop (the
# misalignment that decides its outcome; 0.03 fails about half of Lift's states).
_HASTY_GRASP_DZ = 0.015
_HASTY_STOP_TOL = 0.03
_HASTY_SLIDE = 0.1  # m: the slide starts this far from the object, toward where the hand started


@dataclass(frozen=True)
class Phase:
    """One waypoint phase.

    Attributes:
        name: for debugging.
        target: ``(obs, memo) -> (3,)`` desired end-effector position; ``memo`` is a dict
            of values stored when earlier phases ended (see ``remember``).
        grip: gripper command during the phase (-1 open, +1 close).
        tol: position tolerance [m] that ends the phase.
        min_steps: the phase lasts at least this many steps.
        max_steps: the phase ends after this many steps regardless.
        speed: maximum |action| per position axis (1.0 = 0.05 m per step).
        gain: proportional gain on the position error (in units of ``_POS_SCALE``).
        remember: ``(obs, memo) -> None`` called when the phase ends.
        yaw: optional ``(obs, memo) -> angle`` [rad]: desired direction (in the world xy
            plane, modulo pi) of the line through the two fingers. When given, the phase
            also rotates the gripper about the vertical (action[5]) and ends only when
            that direction is within ``yaw_tol``. When None, the orientation delta is 0.
    """

    name: str
    target: Callable[[Observation, dict], np.ndarray]
    grip: float
    tol: float = 0.01
    min_steps: int = 0
    max_steps: int = 60
    speed: float = 1.0
    gain: float = 1.0
    remember: Callable[[Observation, dict], None] | None = None
    yaw: Callable[[Observation, dict], float] | None = None
    yaw_tol: float = 0.08


class Expert:
    """Interface of a scripted expert: ``reset(obs)`` at the start of each episode, then
    ``act(obs) -> (7,) float32`` in [-1, 1] each step."""

    task: str

    def reset(self, obs: Observation) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def act(self, obs: Observation) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class WaypointExpert(Expert):
    """Runs a fixed list of :class:`Phase` objects; holds the last target afterwards."""

    task: str
    phases: list[Phase]
    _memo: dict = field(default_factory=dict, init=False, repr=False)
    _idx: int = field(default=0, init=False)
    _t_phase: int = field(default=0, init=False)

    def reset(self, obs: Observation) -> None:
        self._memo = {"start_eef": obs.eef_pos.copy(), "start_obj": obs.object_pos.copy()}
        self._idx = 0
        self._t_phase = 0

    @property
    def phase(self) -> str:
        """Name of the current phase ("done" after the last one)."""
        return self.phases[self._idx].name if self._idx < len(self.phases) else "done"

    def act(self, obs: Observation) -> np.ndarray:
        if "start_eef" not in self._memo:
            raise RuntimeError("call reset(obs) before act(obs)")
        # Advance through finished phases (a phase may be finished on entry).
        while self._idx < len(self.phases):
            ph = self.phases[self._idx]
            err = ph.target(obs, self._memo) - obs.eef_pos
            reached = np.linalg.norm(err) < ph.tol and self._t_phase >= ph.min_steps
            if ph.yaw is not None:
                reached = reached and abs(_yaw_error(obs, ph.yaw(obs, self._memo))) < ph.yaw_tol
            if not (reached or self._t_phase >= ph.max_steps):
                break
            if ph.remember is not None:
                ph.remember(obs, self._memo)
            self._idx += 1
            self._t_phase = 0
        ph = self.phases[min(self._idx, len(self.phases) - 1)]
        err = ph.target(obs, self._memo) - obs.eef_pos
        self._t_phase += 1
        action = np.zeros(ACTION_DIM, dtype=np.float32)
        action[:3] = np.clip(ph.gain * err / _POS_SCALE, -ph.speed, ph.speed)
        if ph.yaw is not None:
            yaw_err = _yaw_error(obs, ph.yaw(obs, self._memo))
            action[5] = np.clip(_YAW_GAIN * yaw_err / _ROT_SCALE, -1.0, 1.0)
        action[6] = ph.grip
        return action


def finger_axis_angle(eef_quat_xyzw: np.ndarray) -> float:
    """Direction (world xy plane, radians, modulo pi) of the line through the fingers.

    For the Panda gripper the fingers move along the eef body's local y axis.
    """
    x, y, z, w = eef_quat_xyzw
    # Second column of the rotation matrix of quaternion (w, x, y, z).
    col_y = np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z)])
    return float(np.arctan2(col_y[1], col_y[0]))


def _wrap_half_pi(angle: float) -> float:
    """Wrap an angle between two undirected lines into [-pi/2, pi/2)."""
    return float((angle + np.pi / 2) % np.pi - np.pi / 2)


def _yaw_error(obs: Observation, desired: float) -> float:
    return _wrap_half_pi(desired - finger_axis_angle(obs.eef_quat))


# ---------------------------------------------------------------------- helpers
def _offset(base: Callable[[Observation, dict], np.ndarray], dz: float = 0.0, dxy=(0.0, 0.0)):
    d = np.array([dxy[0], dxy[1], dz])
    return lambda obs, memo: base(obs, memo) + d


def _obj(i: int = 0) -> Callable[[Observation, dict], np.ndarray]:
    return lambda obs, memo: obs.object_pos[3 * i : 3 * i + 3]


def _memo(key: str) -> Callable[[Observation, dict], np.ndarray]:
    return lambda obs, memo: memo[key]


def _store_eef(key: str) -> Callable[[Observation, dict], None]:
    def f(obs: Observation, memo: dict) -> None:
        memo[key] = obs.eef_pos.copy()

    return f


def _here(obs: Observation, memo: dict) -> np.ndarray:
    return obs.eef_pos


def _hold(key: str) -> Callable[[Observation, dict], np.ndarray]:
    return _memo(key)


def _grasp_phases(
    obj: int,
    above: float = 0.10,
    grasp_dz: float = 0.0,
    yaw: Callable[[Observation, dict], float] | None = None,
    hasty: bool = False,
) -> list[Phase]:
    """Move above object ``obj``, descend, close the gripper; memo['grasp'] = eef at grasp.

    ``hasty``: instead, lower to grasp height ``_HASTY_SLIDE`` from the object (toward where the
    hand started), slide toward it and close where the slide stopped, within ``_HASTY_STOP_TOL``."""
    if hasty:
        dz = grasp_dz + _HASTY_GRASP_DZ
        def low(obs: Observation, memo: dict) -> np.ndarray:
            start = memo["start_obj"][3 * obj:3 * obj + 3]
            away = memo["start_eef"][:2] - start[:2]
            return np.array([*(start[:2] + _HASTY_SLIDE * away / max(np.linalg.norm(away), 1e-6)), start[2] + dz])

        return [
            Phase("lower", low, OPEN, tol=0.02, max_steps=40, yaw=yaw),
            Phase("slide", _offset(_obj(obj), dz=dz), OPEN, tol=_HASTY_STOP_TOL, max_steps=60, speed=0.5,
                  remember=_store_eef("grasp"), yaw=yaw),
            Phase("close", _hold("grasp"), CLOSE, tol=1.0, min_steps=8, max_steps=8),
        ]
    return [
        Phase("above", _offset(_obj(obj), dz=above), OPEN, tol=0.012, max_steps=60, yaw=yaw),
        Phase(
            "descend",
            _offset(_obj(obj), dz=grasp_dz),
            OPEN,
            tol=0.008,
            max_steps=40,
            speed=0.6,
            gain=2.0,
            remember=_store_eef("grasp"),
            yaw=yaw,
        ),
        Phase("close", _hold("grasp"), CLOSE, tol=1.0, min_steps=8, max_steps=8),
    ]


def _detour_phases() -> list[Phase]:
    """The detour's prefix: a lateral pass beside and above the start."""
    return [Phase(f"pass{i}", _offset(_memo("start_eef"), dxy=(dx, dy), dz=dz), OPEN, tol=0.015, max_steps=60,
                  speed=_DETOUR_SPEED) for i, (dx, dy, dz) in enumerate(_DETOUR_PASS)]


# ---------------------------------------------------------------------- tasks
def _lift(hasty: bool) -> list[Phase]:
    return _grasp_phases(0, hasty=hasty) + [
        Phase("lift", _offset(_memo("grasp"), dz=0.15), CLOSE, tol=0.01, max_steps=60),
        Phase("hold", _offset(_memo("grasp"), dz=0.15), CLOSE, tol=0.0, max_steps=10**9),
    ]


def _stack(hasty: bool) -> list[Phase]:
    # cubeA (red, half-size 0.02) onto cubeB (green, half-size 0.025).
    def over_b(dz: float):
        # Put cubeA (not the gripper) dz above cubeB's centre: eef + (target_A - A).
        def f(obs: Observation, memo: dict) -> np.ndarray:
            a, b = obs.object_pos[:3], obs.object_pos[3:6]
            return obs.eef_pos + (b + np.array([0.0, 0.0, dz]) - a)

        return f

    def grasp_yaw(obs: Observation, memo: dict) -> float:
        # Keep the fingers off cubeB: the finger line must make an angle of at least
        # asin(0.055 / |AB|) with the line from cubeA to cubeB (finger half-width 0.011 +
        # cubeB half-diagonal 0.035 + margin). Turn as little as needed from the start
        # orientation; decided once per episode from the initial placement.
        if "yaw" not in memo:
            a, b = memo["start_obj"][:2], memo["start_obj"][3:5]
            ab = b - a
            ab_angle = float(np.arctan2(ab[1], ab[0]))
            min_angle = float(np.arcsin(min(1.0, 0.055 / max(np.linalg.norm(ab), 1e-6))))
            start = memo.setdefault("start_yaw", finger_axis_angle(obs.eef_quat))
            rel = _wrap_half_pi(start - ab_angle)  # angle of the fingers to AB, [-pi/2, pi/2)
            if abs(rel) >= min_angle:
                memo["yaw"] = start
            else:
                memo["yaw"] = ab_angle + (min_angle if rel >= 0 else -min_angle)
        return memo["yaw"]

    stacked_dz = 0.025 + 0.02 + 0.004
    return _grasp_phases(0, yaw=grasp_yaw, hasty=hasty) + [
        Phase("lift", _offset(_memo("grasp"), dz=0.10), CLOSE, tol=0.015, max_steps=40),
        Phase("over_b", over_b(stacked_dz + 0.05), CLOSE, tol=0.008, max_steps=60, speed=0.7),
        Phase(
            "lower",
            over_b(stacked_dz),
            CLOSE,
            tol=0.004,
            max_steps=40,
            speed=0.4,
            remember=_store_eef("place"),
        ),
        Phase("release", _hold("place"), OPEN, tol=1.0, min_steps=6, max_steps=6),
        Phase("retreat", _offset(_memo("place"), dz=0.08), OPEN, tol=0.01, max_steps=10**9),
    ]


def _pick_place_can(hasty: bool) -> list[Phase]:
    def travel(obs: Observation, memo: dict) -> np.ndarray:
        return np.array([*memo["grasp"][:2], _CAN_TRAVEL_Z])

    drop_high = np.array([*_CAN_DROP_XY, _CAN_TRAVEL_Z])
    drop_low = np.array([*_CAN_DROP_XY, _CAN_DROP_Z])
    return _grasp_phases(0, above=0.08, grasp_dz=0.0, hasty=hasty) + [
        Phase("lift", travel, CLOSE, tol=0.02, max_steps=60, speed=0.6),
        Phase("transport", lambda o, m: drop_high, CLOSE, tol=0.02, max_steps=150, speed=0.7),
        Phase("lower", lambda o, m: drop_low, CLOSE, tol=0.015, max_steps=40, speed=0.4),
        Phase("release", _here, OPEN, tol=1.0, min_steps=8, max_steps=8),
        Phase(
            "retreat",
            lambda o, m: drop_high,
            OPEN,
            tol=0.0,
            max_steps=10**9,
            speed=0.6,
        ),
    ]


_BUILDERS: dict[str, Callable[[bool], list[Phase]]] = {
    "Lift": _lift,
    "Stack": _stack,
    "PickPlaceCan": _pick_place_can,
}


def make_robosuite_expert(spec: TaskSpec, strategy: Strategy = "direct") -> WaypointExpert:
    """The scripted expert of robosuite task ``spec`` following ``strategy`` (build any task's with
    :func:`pave_core.sim.families.make_expert`).

    Raises:
        NotImplementedError: for a task without an expert.
        ValueError: for an unknown strategy.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown expert strategy {strategy!r}; known: {list(STRATEGIES)}")
    try:
        builder = _BUILDERS[spec.name]
    except KeyError:
        raise NotImplementedError(f"no scripted expert for task {spec.name!r}") from None
    phases = builder(strategy == "hasty")
    return WaypointExpert(spec.name, _detour_phases() + phases if strategy == "detour" else phases)
