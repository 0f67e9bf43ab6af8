"""Fast offscreen camera rendering for a MuJoCo model (CPU / Mesa llvmpipe friendly).

robosuite's own camera observables render through a 640x480, 4x-multisampled framebuffer
with reflections and shadows on; on a CPU-only machine (llvmpipe) that costs ~55 ms per
64x64 camera. This renderer owns its GL and MuJoCo render contexts and

* turns reflections and shadows off (scene flags) and multisampling off (``offsamples=0``),
* sizes the offscreen framebuffer to the image size,
* culls, per camera, every geom whose bounding sphere lies entirely outside the camera's
  view frustum (by moving it to a hidden geom group for the duration of the render).

Culling is exact, not approximate: a geom whose bounding sphere is outside the frustum
cannot produce a fragment (reflections and shadows are off, so geoms off-screen have no
indirect effect). ``tests/sim/test_render.py`` checks bit-identical images with and
without culling. The rendering cost on llvmpipe is geometry-bound (the Panda meshes have
~170k triangles), so culling halves it.

Images are returned upright (row 0 = top of the image), unlike ``mjr_readPixels``.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402  (MUJOCO_GL must be set before the import)

__all__ = ["CameraRenderer"]

# Geom group that is never rendered (the default mjvOption shows groups 0-2 only; we also
# hide group 0, which robosuite uses for collision geoms).
_HIDDEN_GROUP = 5


class CameraRenderer:
    """Renders fixed cameras of ``model``/``data`` into uint8 RGB arrays.

    Args:
        model: the ``mujoco.MjModel`` (its visual options are adjusted in place:
            ``vis.quality.offsamples`` and ``vis.global_.offwidth/offheight``).
        data: the ``mujoco.MjData`` to render.
        width, height: image size in pixels.
        cull: enable frustum culling (default True; False is for testing).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        width: int,
        height: int,
        *,
        cull: bool = True,
    ) -> None:
        self._model = model
        self._data = data
        self.width = int(width)
        self.height = int(height)
        self.cull = cull

        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height

        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        try:
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        except mujoco.FatalError as exc:
            self._gl.free()
            backend = type(self._gl).__module__
            raise RuntimeError(
                f"cannot create a MuJoCo render context with GL backend {backend!r} "
                f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}). For headless rendering set "
                "MUJOCO_GL=egl before mujoco is first imported."
            ) from exc
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)

        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[0] = 0  # robosuite: group 0 = collision geoms, 1 = visual
        self._opt.geomgroup[_HIDDEN_GROUP] = 0
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

        # Planes are infinite (rbound 0); never cull them or anything without a bound.
        self._cullable = (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE) & (model.geom_rbound > 0)
        self._znear = float(model.vis.map.znear * model.stat.extent)
        self._closed = False

    def camera_id(self, name: str) -> int:
        cid = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise KeyError(f"no camera named {name!r} in the model")
        return cid

    def _outside_frustum(self, cam_id: int) -> np.ndarray | None:
        """Boolean mask of geoms whose bounding sphere misses the camera frustum."""
        m, d = self._model, self._data
        if m.cam_projection[cam_id] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE or np.any(
            m.cam_sensorsize[cam_id] > 0
        ):
            return None  # only the plain fovy pinhole model is handled
        rot = d.cam_xmat[cam_id].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
        rel = (d.geom_xpos - d.cam_xpos[cam_id]) @ rot
        fwd = -rel[:, 2]
        r = m.geom_rbound
        tan_y = np.tan(np.deg2rad(m.cam_fovy[cam_id]) / 2.0)
        tan_x = tan_y * self.width / self.height
        inside = (
            (fwd + r > self._znear)
            & (np.abs(rel[:, 0]) - fwd * tan_x <= r * np.sqrt(1.0 + tan_x * tan_x))
            & (np.abs(rel[:, 1]) - fwd * tan_y <= r * np.sqrt(1.0 + tan_y * tan_y))
        )
        return self._cullable & ~inside

    def render(self, cam_id: int) -> np.ndarray:
        """Render camera ``cam_id`` at the current state; returns an upright (H, W, 3) uint8 copy."""
        if self._closed:
            raise RuntimeError("renderer is closed")
        m = self._model
        self._gl.make_current()
        self._cam.fixedcamid = cam_id
        hide = self._outside_frustum(cam_id) if self.cull else None
        if hide is not None and hide.any():
            saved = m.geom_group[hide].copy()
            m.geom_group[hide] = _HIDDEN_GROUP
            try:
                self._update_scene()
            finally:
                m.geom_group[hide] = saved
        else:
            self._update_scene()
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf[::-1].copy()  # OpenGL rows are bottom-up

    def _update_scene(self) -> None:
        mujoco.mjv_updateScene(
            self._model,
            self._data,
            self._opt,
            self._pert,
            self._cam,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._gl.make_current()
            self._con.free()
        finally:
            self._gl.free()
