"""The robustness suite: seven seeded perturbations of held-out episodes, at evaluation only.

The dimensions are LIBERO-Plus's (paper Table 3), rebuilt on our robosuite tasks. Each is one
small class that touches exactly one thing, drawn once per episode from a generator seeded by
``(seed, dimension, task, init_state_id)``, so a perturbed episode is a pure function of its job:

==============  =====================================================================
camera          agentview camera moved (position) and turned (about a random axis)
robot_init      the arm's initial joint angles offset (robosuite adds its usual noise)
language        a paraphrase of the task instruction
lighting        the scene light's intensity, colour and position, and the headlight
background      floor, walls and table tinted (texture colours multiplied)
sensor_noise    Gaussian noise on both camera images and on proprioception
object_layout   the task objects moved together on the table after the reset
==============  =====================================================================

``strength`` scales every magnitude (1.0 = the defaults below); 0 gives the unperturbed episode.
The wrist camera is never moved, and no perturbation changes the task's success check.

Beside them, LIBERO-PRO's perturbations (``liberopro_swap``, ``liberopro_lan``, ``liberopro_task``:
:data:`pave_core.sim.tasks.LIBERO_PRO_DIMENSIONS`; LIBERO tasks only): the episode
runs on the task's registered LIBERO-PRO variant (``libero_object.0`` -> ``libero_object_swap.0``) from
the same held-out offset, i.e. the variant's own fixed init state; ``strength`` does not apply, and
``liberopro_task`` does change the success check (that is its perturbation).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import numpy as np

from pave_core.sim.env import Observation, SimEnv, StepResult
from pave_core.sim.families import make_env
from pave_core.sim.tasks import LIBERO_PRO_DIMENSIONS, get_task, liberopro_variant, paraphrases_of

# Scene materials of robosuite's tabletop arenas (those present in a model are tinted).
SCENE_MATERIALS = ("floorplane", "walls_mat", "table_ceramic", "table_mat", "light-wood", "dark-wood")


class Perturbation:
    """No change; each dimension overrides the hooks it needs. ``rng`` is the episode's generator."""

    def __init__(self, strength: float) -> None:
        self.strength = float(strength)

    def attach(self, env: SimEnv) -> None:
        """Remember the unperturbed values this dimension overwrites (called once per env)."""

    def before_reset(self, env: SimEnv, rng: np.random.Generator) -> None:
        """Change the model before ``env.reset`` (which runs the forward kinematics)."""

    def after_reset(self, env: SimEnv, rng: np.random.Generator) -> bool:
        """Change the state after the reset; True if it did (the observation is then re-read)."""
        return False

    def observe(self, observation: Observation, rng: np.random.Generator) -> Observation:
        return observation

    def instruction(self, task: str, instruction: str, rng: np.random.Generator) -> str:
        return instruction


def _model(env: SimEnv):
    return env.raw.sim.model._model


def _rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """A wxyz quaternion turning by up to ``max_angle`` radians about a random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    half = rng.uniform(-max_angle, max_angle) / 2
    return np.concatenate([[np.cos(half)], np.sin(half) * axis])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class CameraViewpoint(Perturbation):
    """agentview moved by up to 4 cm per axis and turned by up to 6 degrees (x strength)."""

    def attach(self, env: SimEnv) -> None:
        import mujoco

        model = _model(env)
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "agentview")
        self.pos, self.quat = model.cam_pos[self.camera].copy(), model.cam_quat[self.camera].copy()

    def before_reset(self, env: SimEnv, rng: np.random.Generator) -> None:
        model = _model(env)
        model.cam_pos[self.camera] = self.pos + rng.uniform(-0.04, 0.04, 3) * self.strength
        model.cam_quat[self.camera] = _quat_mul(_rotation(rng, np.radians(6.0) * self.strength), self.quat)


class RobotInitialState(Perturbation):
    """Each arm joint's initial angle offset by N(0, 0.1 rad) (x strength). A LIBERO task's fixed init
    state sets every joint, so there the offset is added after the state is placed, before its
    settle steps (``LiberoEnv.arm_offset``); the objects stay where the fixed state put them."""

    def attach(self, env: SimEnv) -> None:
        self.robot = env.raw.robots[0]
        self.init_qpos = np.array(self.robot.init_qpos, dtype=np.float64)

    def before_reset(self, env: SimEnv, rng: np.random.Generator) -> None:
        offset = rng.normal(0.0, 0.1, self.init_qpos.shape) * self.strength
        if get_task(env.task).family == "libero":
            env.arm_offset = offset
        else:
            self.robot.init_qpos = self.init_qpos + offset


class LanguageInstruction(Perturbation):
    """One of the task's paraphrases of the instruction (strength 0: the original); a LIBERO task's is
    its LIBERO-PRO ``lan`` variant's instruction (:func:`pave_core.sim.tasks.paraphrases_of`)."""

    def instruction(self, task: str, instruction: str, rng: np.random.Generator) -> str:
        # The paraphrases keep the task's meaning; a word-level tokenizer sees their new words as
        # [UNK], a pretrained Qwen tokenizer reads them.
        paraphrases = paraphrases_of(task)
        choice = paraphrases[rng.integers(len(paraphrases))]
        return choice if self.strength > 0 else instruction


class Lighting(Perturbation):
    """Light and headlight intensity x U(1 - 0.5 s, 1 + 0.5 s), each colour channel x
    U(1 - 0.2 s, 1 + 0.2 s), light moved up to 0.5 m per axis (s = strength)."""

    def attach(self, env: SimEnv) -> None:
        model = _model(env)
        self.diffuse, self.pos = model.light_diffuse.copy(), model.light_pos.copy()
        self.head_ambient = model.vis.headlight.ambient.copy()
        self.head_diffuse = model.vis.headlight.diffuse.copy()

    def before_reset(self, env: SimEnv, rng: np.random.Generator) -> None:
        model, s = _model(env), self.strength
        scale = rng.uniform(1 - 0.5 * s, 1 + 0.5 * s) * rng.uniform(1 - 0.2 * s, 1 + 0.2 * s, 3)
        model.light_diffuse[:] = np.clip(self.diffuse * scale, 0.0, 1.0)
        model.light_pos[:] = self.pos + rng.uniform(-0.5, 0.5, self.pos.shape) * s
        model.vis.headlight.ambient[:] = np.clip(self.head_ambient * scale, 0.0, 1.0)
        model.vis.headlight.diffuse[:] = np.clip(self.head_diffuse * scale, 0.0, 1.0)


class BackgroundTexture(Perturbation):
    """Floor, walls and table tinted: each material's RGB x U(1 - 0.6 s, 1) per channel."""

    def attach(self, env: SimEnv) -> None:
        import mujoco

        model = _model(env)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, name) for name in SCENE_MATERIALS]
        self.materials = [i for i in ids if i >= 0]
        self.rgba = model.mat_rgba[self.materials].copy()

    def before_reset(self, env: SimEnv, rng: np.random.Generator) -> None:
        tint = rng.uniform(1 - 0.6 * self.strength, 1.0, (len(self.materials), 3))
        model = _model(env)
        model.mat_rgba[self.materials, :3] = self.rgba[:, :3] * tint


class SensorNoise(Perturbation):
    """Pixel noise N(0, 8) on both views and proprio noise N(0, 5 mm) on the end-effector
    position, N(0, 0.02) on its quaternion and N(0, 2 mm) on the fingers (x strength).

    The pixel noise is drawn for a view whether or not it was rendered, so the noise an
    observation gets does not depend on which earlier observations had images."""

    def attach(self, env: SimEnv) -> None:
        self.image_shape = (env.image_size, env.image_size, 3)

    def observe(self, observation: Observation, rng: np.random.Generator) -> Observation:
        s = self.strength

        def noisy(image: np.ndarray | None) -> np.ndarray | None:
            noise = rng.normal(0.0, 8.0 * s, self.image_shape)
            return None if image is None else np.clip(image + noise, 0, 255).astype(np.uint8)

        return dataclasses.replace(
            observation, agentview=noisy(observation.agentview), wrist=noisy(observation.wrist),
            eef_pos=observation.eef_pos + rng.normal(0.0, 0.005 * s, 3),
            eef_quat=observation.eef_quat + rng.normal(0.0, 0.02 * s, 4),
            gripper_qpos=observation.gripper_qpos + rng.normal(0.0, 0.002 * s, 2))


class ObjectLayout(Perturbation):
    """The task objects moved together by up to 4 cm per horizontal axis (x strength)."""

    def attach(self, env: SimEnv) -> None:
        model = _model(env)
        joints = [model.body_jntadr[body] for body in env.object_body_ids()]
        self.qpos_addresses = [int(model.jnt_qposadr[j]) for j in joints]

    def after_reset(self, env: SimEnv, rng: np.random.Generator) -> bool:
        shift = rng.uniform(-0.04, 0.04, 2) * self.strength
        sim = env.raw.sim
        for address in self.qpos_addresses:  # free joint: x, y, z, then the quaternion
            sim.data.qpos[address:address + 2] += shift
        sim.forward()
        return True


DIMENSIONS: dict[str, type[Perturbation]] = {
    "camera": CameraViewpoint, "robot_init": RobotInitialState, "language": LanguageInstruction,
    "lighting": Lighting, "background": BackgroundTexture, "sensor_noise": SensorNoise,
    "object_layout": ObjectLayout,
}


def episode_rng(seed: int, dimension: str, task: str, init_state_id: int) -> np.random.Generator:
    digest = hashlib.sha256(f"pave-perturb/{seed}/{dimension}/{task}/{init_state_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


class PerturbedEnv:
    """A :class:`SimEnv` whose episodes are perturbed along one dimension."""

    def __init__(self, env: SimEnv, dimension: str, strength: float, seed: int) -> None:
        self.env, self.dimension, self.seed = env, dimension, seed
        # a LIBERO-PRO dimension's change is the env itself (the variant task): no hooks
        self.perturbation = (Perturbation if dimension in LIBERO_PRO_DIMENSIONS else DIMENSIONS[dimension])(strength)
        self.perturbation.attach(env)
        self.instruction = env.instruction
        self._rng: np.random.Generator | None = None

    def __getattr__(self, name: str):  # task, horizon, raw, steps, success: the wrapped env's
        return getattr(self.env, name)

    def reset(self, init_state_id: int) -> Observation:
        rng = self._rng = episode_rng(self.seed, self.dimension, self.env.task, init_state_id)
        self.instruction = self.perturbation.instruction(self.env.task, self.env.instruction, rng)
        self.perturbation.before_reset(self.env, rng)
        observation = self.env.reset(init_state_id)
        if self.perturbation.after_reset(self.env, rng):
            observation = self.env.observe()
        return self.perturbation.observe(observation, rng)

    def step(self, action: np.ndarray, render: bool = True) -> StepResult:
        result = self.env.step(action, render)
        return dataclasses.replace(result, observation=self.perturbation.observe(result.observation, self._rng))

    def close(self) -> None:
        self.env.close()


@dataclass(frozen=True)
class PerturbedEnvSpec:
    """A picklable recipe (see ``pave_core.collect.EnvSpec``) for a perturbed simulator."""

    dimension: str
    strength: float = 1.0
    seed: int = 0
    image_size: int = 64

    def __post_init__(self) -> None:
        if self.dimension not in DIMENSIONS and self.dimension not in LIBERO_PRO_DIMENSIONS:
            raise ValueError(f"unknown perturbation dimension {self.dimension!r}; known: "
                             f"{sorted(DIMENSIONS) + sorted(LIBERO_PRO_DIMENSIONS)}")

    def build(self, task: str) -> PerturbedEnv:
        """The perturbed env for ``task``; a LIBERO-PRO dimension builds ``task``'s variant."""
        if self.dimension in LIBERO_PRO_DIMENSIONS:
            task = liberopro_variant(task, LIBERO_PRO_DIMENSIONS[self.dimension])
        return PerturbedEnv(make_env(task, image_size=self.image_size), self.dimension, self.strength, self.seed)
