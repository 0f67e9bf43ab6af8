import hashlib
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from pave_core.sim.env import Observation
from pave_core.sim.families import make_env
from tests.observations import FIELDS, assert_same, rollout

pytestmark = pytest.mark.sim

REPO = Path(__file__).resolve().parents[2]


def digest(obs: list[Observation]) -> str:
    h = hashlib.sha256()
    for o in obs:
        for f in FIELDS:
            h.update(np.ascontiguousarray(getattr(o, f)).tobytes())
    return h.hexdigest()


def test_observation_shapes(lift_env, stack_env):
    for env, n_obj in ((lift_env, 3), (stack_env, 6)):
        o = env.reset(0)
        for img in (o.agentview, o.wrist):
            assert img.shape == (64, 64, 3) and img.dtype == np.uint8
            assert img.std() > 5  # not blank
        assert o.eef_pos.shape == (3,) and o.eef_pos.dtype == np.float64
        assert o.eef_quat.shape == (4,) and o.eef_quat.dtype == np.float64
        assert np.isclose(np.linalg.norm(o.eef_quat), 1.0)
        assert o.gripper_qpos.shape == (2,) and o.gripper_qpos.dtype == np.float64
        assert o.object_pos.shape == (n_obj,) and o.object_pos.dtype == np.float64
        p = o.proprio
        assert p.shape == (9,) and p.dtype == np.float32
        np.testing.assert_array_equal(
            p, np.concatenate([o.eef_pos, o.eef_quat, o.gripper_qpos]).astype(np.float32)
        )


def test_eef_quat_is_xyzw(lift_env):
    # The Panda hand points down at the start: a ~180 deg turn about x, i.e. |x| ~ 1 in
    # xyzw order (w ~ 0). In wxyz order the first entry would be ~0.
    o = lift_env.reset(0)
    assert abs(o.eef_quat[0]) > 0.9 and abs(o.eef_quat[3]) < 0.2


def test_images_upright_brightness(lift_env):
    o = lift_env.reset(3)
    agent = o.agentview.astype(float).mean(axis=-1)
    wrist = o.wrist.astype(float).mean(axis=-1)
    # agentview: the white table fills the bottom rows, robot/floor are at the top.
    assert agent[-16:].mean() > agent[:16].mean() + 50
    # wrist: the dark gripper fingers/palm are at the bottom, the table at the top.
    assert wrist[:16].mean() > wrist[-8:].mean() + 80


def _project(env, cam_name: str, point: np.ndarray, size: int) -> np.ndarray:
    """(row, col) of a world point in an upright image (row 0 = top), pinhole model."""
    m, d = env.raw.sim.model._model, env.raw.sim.data._data
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cam_name)
    rel = (point - d.cam_xpos[cam]) @ d.cam_xmat[cam].reshape(3, 3)
    f = (size / 2) / np.tan(np.deg2rad(m.cam_fovy[cam]) / 2)
    depth = -rel[2]
    return np.array([size / 2 - f * rel[1] / depth, size / 2 + f * rel[0] / depth])


def _red_centroid(img: np.ndarray) -> np.ndarray:
    im = img.astype(int)
    mask = (im[..., 0] > im[..., 1] + 40) & (im[..., 0] > im[..., 2] + 40)
    rows, cols = np.nonzero(mask)
    assert rows.size >= 5
    return np.array([rows.mean() + 0.5, cols.mean() + 0.5])


def test_images_upright_projection(stack_env):
    # The red cube's pixels sit where the camera model projects it, with row 0 at the top.
    checked = 0
    for init_id in range(8):
        o = stack_env.reset(init_id)
        pred = _project(stack_env, "agentview", o.object_pos[:3], 64)
        if abs(pred[0] - 32) < 5:
            continue  # too close to the middle row to tell up from down
        meas = _red_centroid(o.agentview)
        assert np.abs(meas - pred).max() < 3, (init_id, pred, meas)
        assert np.abs(_red_centroid(o.agentview[::-1]) - pred).max() > 6
        checked += 1
    assert checked >= 2


def test_reset_determinism_across_instances_and_resets(lift_env):
    with make_env("Lift") as other:
        a = rollout(lift_env, 11)
        rollout(lift_env, 4)  # an unrelated episode in between
        b = rollout(lift_env, 11)
        c = rollout(other, 11)
        assert_same(a, b)
        assert_same(a, c)
        d = other.reset(12)
        assert not np.array_equal(d.object_pos, a[0].object_pos)


def test_reset_determinism_fresh_process(lift_env):
    code = (
        "import hashlib, numpy as np\n"
        "from tests.sim.test_env import rollout, digest\n"
        "from pave_core.sim.families import make_env\n"
        "with make_env('Lift') as env:\n"
        "    print(digest(rollout(env, 5, n_steps=5)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "MUJOCO_GL": "egl"},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == digest(rollout(lift_env, 5, n_steps=5))


def test_render_off_same_physics(lift_env):
    with make_env("Lift", render=False) as blind:
        a = rollout(lift_env, 2, n_steps=15)
        b = rollout(blind, 2, n_steps=15)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x.proprio, y.proprio)
            np.testing.assert_array_equal(x.object_pos, y.object_pos)
        assert not b[-1].agentview.any()


def test_a_step_without_rendering_has_no_images_and_the_same_physics(lift_env):
    every = rollout(lift_env, 2, n_steps=6)
    some = [lift_env.reset(2)]
    rng = np.random.default_rng(0)  # rollout's actions
    for t in range(6):
        some.append(lift_env.step(rng.uniform(-1, 1, 7), render=t % 2 == 1).observation)
    for t, (x, y) in enumerate(zip(every, some)):
        np.testing.assert_array_equal(x.proprio, y.proprio)
        np.testing.assert_array_equal(x.object_pos, y.object_pos)
        if t % 2 == 0:
            np.testing.assert_array_equal(x.agentview, y.agentview)
            np.testing.assert_array_equal(x.wrist, y.wrist)
        else:
            assert y.agentview is None and y.wrist is None


def test_frustum_culling_is_exact(stack_env):
    r = stack_env._renderer
    cams = stack_env._cam_ids
    rng = np.random.default_rng(1)
    stack_env.reset(0)
    try:
        for step in range(12):
            stack_env.step(rng.uniform(-1, 1, 7))
            for cam in cams:
                r.cull = True
                culled = r.render(cam)
                r.cull = False
                full = r.render(cam)
                assert np.array_equal(culled, full), (step, cam)
    finally:
        r.cull = True


def test_action_checks_and_clipping(lift_env):
    with make_env("Lift", render=False) as env:
        with pytest.raises(RuntimeError):
            env.step(np.zeros(7))
        env.reset(0)
        with pytest.raises(ValueError):
            env.step(np.zeros(6))
        with pytest.raises(ValueError):
            env.step(np.full(7, np.nan))
        with pytest.raises(TypeError):
            env.reset(1.5)  # type: ignore[arg-type]
        big = np.array([3.0, -2.0, 5.0, 0.0, 0.0, 0.0, 9.0])
        env.reset(0)
        a = env.step(big).observation
        env.reset(0)
        b = env.step(np.clip(big, -1, 1)).observation
        np.testing.assert_array_equal(a.proprio, b.proprio)
    with pytest.raises(RuntimeError):
        env.reset(0)  # closed


def test_step_result(lift_env):
    lift_env.reset(0)
    res = lift_env.step(np.zeros(7))
    assert isinstance(res.reward, float) and res.reward == 0.0
    assert res.success is False
    assert lift_env.steps == 1
