"""Deterministic robosuite (Panda) environments with two fast 64x64 cameras.

``pave_core.sim.families.make_env(task)`` builds a :class:`SimEnv` around a robosuite environment:

* controller: robosuite's ``BASIC`` composite config for Panda, whose arm part is
  ``OSC_POSE`` with delta input; actions are 7-D in [-1, 1]:
  ``(dx, dy, dz, dax, day, daz, gripper)``, the deltas scaled by robosuite to at most
  0.05 m / 0.5 rad per step, gripper -1 = open, +1 = close. Control at 20 Hz.
* cameras: ``agentview`` (global) and ``robot0_eye_in_hand`` (wrist), rendered by
  :class:`pave_core.sim.render.CameraRenderer` (no reflections/shadows/multisampling,
  frustum culling), returned upright.
* observations are read from the simulator state *after* the step. (robosuite's own
  observables are sampled on the first physics sub-step of each control step, i.e. they
  lag one control step behind; they are disabled here.)
* ``reset(init_state_id)`` re-seeds robosuite's environment RNG (which drives object
  placement and the robot's initial joint noise) from a stable hash of
  ``(task, init_state_id)``, so the initial state is a pure function of that pair. The
  model itself is built with a fixed per-task seed (robosuite draws e.g. Lift's cube size
  at build time), so all builds of a task are identical.

LIBERO's tasks (``libero_object.0`` ...) share this interface through
:class:`pave_core.sim.libero.LiberoEnv`, a :class:`SimEnv` with its own build, objects and reset
(the family hooks ``_build``, ``_object_reader``, ``object_body_ids``, ``_reset_state``); this module
knows no family but its own (pave_core/sim/families.py builds either).

robosuite and mujoco are imported lazily (on the first ``make_env``), with
``MUJOCO_GL=egl`` as the default and robosuite's console logger limited to errors (set
``PAVE_SIM_VERBOSE=1`` to keep its warnings).
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from pave_core.sim.tasks import TaskSpec, get_task

if TYPE_CHECKING:
    from pave_core.sim.render import CameraRenderer

__all__ = [
    "ACTION_DIM",
    "CAMERA_NAMES",
    "CONTROL_FREQ",
    "Observation",
    "SimEnv",
    "StepResult",
    "build_seed",
    "init_state_seed",
]

ACTION_DIM = 7
CONTROL_FREQ = 20
#: robosuite camera names, in the order (global, wrist).
CAMERA_NAMES = ("agentview", "robot0_eye_in_hand")
_ROBOSUITE_LOGGER = "robosuite_logs"


@dataclass(frozen=True, eq=False)
class Observation:
    """One observation.

    Attributes:
        agentview: global camera image, (H, W, 3) uint8, upright (row 0 = top); None after a
            step taken with ``render=False``.
        wrist: wrist camera (``robot0_eye_in_hand``) image, (H, W, 3) uint8, upright; None
            likewise.
        eef_pos: end-effector site position in the world frame, (3,) float64 [m].
        eef_quat: end-effector orientation, (4,) float64, **xyzw** (scalar last), as
            robosuite's ``robot0_eef_quat`` (orientation of the gripper's eef body).
        gripper_qpos: the two finger joint positions, (2,) float64.
        object_pos: privileged position(s) of the task's main object(s), flattened
            float64: Lift cube (3,), Stack cubeA (red) then cubeB (green) (6,),
            PickPlaceCan can (3,).
    """

    agentview: np.ndarray | None
    wrist: np.ndarray | None
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper_qpos: np.ndarray
    object_pos: np.ndarray

    @property
    def proprio(self) -> np.ndarray:
        """concat(eef_pos, eef_quat, gripper_qpos) as (9,) float32."""
        return np.concatenate([self.eef_pos, self.eef_quat, self.gripper_qpos]).astype(np.float32)


@dataclass(frozen=True)
class StepResult:
    """Result of :meth:`SimEnv.step`.

    Attributes:
        observation: observation after the step.
        reward: robosuite's sparse reward (1.0 when the task is solved, else 0.0).
        success: ``env._check_success()`` after the step.
    """

    observation: Observation
    reward: float
    success: bool


def _stable_seed(key: str) -> int:
    digest = hashlib.sha256(key.encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def init_state_seed(task: str, init_state_id: int) -> int:
    """Stable 63-bit seed for ``(task, init_state_id)`` (sha256; not Python's ``hash``)."""
    return _stable_seed(f"pave-sim/{task}/{int(init_state_id)}")


def build_seed(task: str) -> int:
    """Seed of robosuite's RNG while the model is built (e.g. Lift's cube size is drawn
    then, once per environment object): fixed per task, so every build is identical."""
    return _stable_seed(f"pave-sim/{task}/build")


class _BelowError(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.ERROR


def _import_robosuite():
    """Import robosuite with EGL as the default GL backend and its logger quietened."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if not os.environ.get("PAVE_SIM_VERBOSE"):
        logger = logging.getLogger(_ROBOSUITE_LOGGER)
        # A logger filter, because robosuite resets its logger's level when it is imported.
        if not any(isinstance(f, _BelowError) for f in logger.filters):
            logger.addFilter(_BelowError())
    import robosuite

    return robosuite


def _robosuite_body_ids(task: str, env: Any) -> list[int]:
    if task == "Lift":
        return [env.cube_body_id]
    if task == "Stack":
        return [env.cubeA_body_id, env.cubeB_body_id]
    if task == "PickPlaceCan":
        return [env.obj_body_id["Can"]]
    raise AssertionError(task)  # pragma: no cover - guarded by the registry


class SimEnv:
    """A deterministic robosuite task with two cameras. Build it with
    :func:`pave_core.sim.families.make_env`.

    Use as a context manager or call :meth:`close`. Not thread-safe; one GL context per
    env, made current on every render, so several envs may live in one process.
    """

    def __init__(self, spec: TaskSpec, image_size: int = 64, *, render: bool = True) -> None:
        if int(image_size) < 8:
            raise ValueError(f"image_size must be >= 8, got {image_size}")
        _import_robosuite()
        from robosuite.utils.transform_utils import convert_quat

        from pave_core.sim.render import CameraRenderer

        self.spec = spec
        self.image_size = int(image_size)
        self._closed = True  # until built: close() of a half-built env does nothing
        self._env = self._build(spec)
        env = self._env
        try:
            if env.action_dim != ACTION_DIM:  # pragma: no cover - robosuite config drift
                raise RuntimeError(f"expected a {ACTION_DIM}-D action space, got {env.action_dim}")
            # Our observations are read directly from the sim after each step.
            for name in list(env._observables):
                env.modify_observable(name, "enabled", False)

            robot = env.robots[0]
            data = env.sim.data
            eef_site = robot.eef_site_id["right"]
            eef_body = robot.robot_model.eef_name["right"]
            finger_qpos = list(robot._ref_gripper_joint_pos_indexes["right"])
            self._eef_pos = lambda: np.array(data.site_xpos[eef_site], dtype=np.float64)
            self._eef_quat = lambda: np.asarray(
                convert_quat(np.array(data.get_body_xquat(eef_body)), to="xyzw"), dtype=np.float64
            )
            self._gripper_qpos = lambda: np.array(data.qpos[finger_qpos], dtype=np.float64)
            self._object_pos = self._object_reader()

            self._renderer: CameraRenderer | None = None
            self._blank = np.zeros((self.image_size, self.image_size, 3), dtype=np.uint8)
            if render:
                self._renderer = CameraRenderer(
                    env.sim.model._model, data._data, self.image_size, self.image_size
                )
                self._cam_ids = tuple(self._renderer.camera_id(c) for c in CAMERA_NAMES)
        except BaseException:
            env.close()
            raise
        self._steps = 0
        self._needs_reset = True
        self._closed = False

    # ------------------------------------------------------------------ family hooks
    # A task family (robosuite here, LIBERO in pave_core.sim.libero) builds its robosuite
    # environment, reads its objects and resets to an initial state; the rest is shared.
    def _build(self, spec: TaskSpec) -> Any:
        """The robosuite environment of ``spec`` (robosuite family: ``robosuite.make``)."""
        import robosuite
        from robosuite.controllers import load_composite_controller_config

        controller = load_composite_controller_config(controller="BASIC", robot="Panda")
        return robosuite.make(
            spec.env_name,
            robots="Panda",
            controller_configs=controller,
            has_renderer=False,
            has_offscreen_renderer=False,  # we render ourselves (CameraRenderer)
            use_camera_obs=False,
            use_object_obs=True,
            reward_shaping=False,
            control_freq=CONTROL_FREQ,
            horizon=spec.horizon,
            ignore_done=True,  # the caller owns the horizon
            hard_reset=False,  # keep model, sim and GL context across resets
            seed=build_seed(spec.name),
        )

    def _object_reader(self) -> Callable[[], np.ndarray]:
        """Reader of ``Observation.object_pos``."""
        data, ids = self._env.sim.data, self.object_body_ids()
        return lambda: np.array(data.body_xpos[ids], dtype=np.float64).reshape(-1)

    def object_body_ids(self) -> list[int]:
        """MuJoCo body ids of the task's main object(s), in the order of ``Observation.object_pos``
        (what the robustness suite's object-layout shift moves)."""
        return _robosuite_body_ids(self.spec.name, self._env)

    def _seed(self, init_state_id: int) -> int:
        return init_state_seed(self.spec.name, int(init_state_id))

    def _reset_state(self, init_state_id: int) -> None:
        """Put the simulator in initial state ``init_state_id``."""
        # Placement samplers and robot.reset hold a reference to env.rng: reseed it in place.
        self._env.rng.bit_generator.state = np.random.default_rng(self._seed(init_state_id)).bit_generator.state
        self._env.reset()

    # ------------------------------------------------------------------ properties
    @property
    def task(self) -> str:
        return self.spec.name

    @property
    def horizon(self) -> int:
        """Maximum episode length (M_task) in control steps."""
        return self.spec.horizon

    @property
    def instruction(self) -> str:
        return self.spec.instruction

    @property
    def steps(self) -> int:
        """Control steps taken since the last reset."""
        return self._steps

    @property
    def raw(self) -> Any:
        """The underlying robosuite environment (for inspection; do not step it directly)."""
        return self._env

    # ------------------------------------------------------------------ API
    def reset(self, init_state_id: int) -> Observation:
        """Reset to the initial state numbered ``init_state_id`` (deterministic)."""
        self._check_open()
        if isinstance(init_state_id, bool) or not isinstance(init_state_id, (int, np.integer)):
            raise TypeError(f"init_state_id must be an int, got {type(init_state_id).__name__}")
        if init_state_id < 0:
            raise ValueError(f"init_state_id must be >= 0, got {init_state_id}")
        self._needs_reset = True
        self._reset_state(int(init_state_id))
        self._steps = 0
        self._needs_reset = False
        return self._observe()

    def step(self, action: np.ndarray, render: bool = True) -> StepResult:
        """Apply one 7-D action (clipped to [-1, 1]) for one control step (1/20 s).

        ``render=False`` leaves the next observation's images out (None). The cameras are most of
        a step's cost on a CPU, and rendering never changes the physics, so a caller that will not
        look at this observation's images skips them.
        """
        self._check_open()
        if self._needs_reset:
            raise RuntimeError("call reset(init_state_id) before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a}")
        _, reward, _, _ = self._env.step(np.clip(a, -1.0, 1.0))
        self._steps += 1
        success = bool(self._env._check_success())
        return StepResult(observation=self._observe(render), reward=float(reward), success=success)

    def observe(self) -> Observation:
        """The current observation, re-read (after the state was changed from outside, e.g. by a
        robustness perturbation)."""
        self._check_open()
        return self._observe()

    def success(self) -> bool:
        """Whether the task is solved in the current state."""
        return bool(self._env._check_success())

    def progress(self) -> float:
        """Task progress of the current state: robosuite's shaped reward (reaching, grasping,
        lifting, aligning or hovering, and 1 when solved), in [0, 1]. It only tells a stalled
        rollout apart (simulated corrections); nothing trains on it."""
        env = self._env
        shaping = env.reward_shaping
        env.reward_shaping = True
        try:
            return float(env.reward(None)) / (env.reward_scale or 1.0)
        finally:
            env.reward_shaping = shaping

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self._renderer is not None:
                self._renderer.close()
        finally:
            self._env.close()

    def __enter__(self) -> "SimEnv":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("environment is closed")

    def _observe(self, render: bool = True) -> Observation:
        if not render:
            agentview = wrist = None
        elif self._renderer is None:
            agentview, wrist = self._blank.copy(), self._blank.copy()
        else:
            agentview = self._renderer.render(self._cam_ids[0])
            wrist = self._renderer.render(self._cam_ids[1])
        return Observation(
            agentview=agentview,
            wrist=wrist,
            eef_pos=self._eef_pos(),
            eef_quat=self._eef_quat(),
            gripper_qpos=self._gripper_qpos(),
            object_pos=self._object_pos(),
        )
