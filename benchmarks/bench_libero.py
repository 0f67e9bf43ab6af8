"""Benchmark a LIBERO task's env speed: steps/s per worker, build time, and where a step's time goes.

One worker (this process), one configuration after another, each stepping the same seeded actions
from the same fixed init state:

* ``tuned``: our env (``make_env``: PAVE's CameraRenderer, no shadows/reflections/multisampling,
  framebuffer at the image size, frustum culling) with both cameras at 128 and at 64 px;
* ``no_render``: our env stepping with ``render=False`` (physics, controller and Python only);
* ``libero_default``: LIBERO's own ``OffScreenRenderEnv`` as openpi builds it (robosuite's renderer
  through its camera observables, LIBERO's default render settings) at 128 and at 64 px;
* ``breakdown`` (tuned, 128 px): per step, the physics alone (``mj_step`` x the control step's
  substeps on a copy of the state), robosuite's step without rendering (physics + OSC controller +
  Python), and each camera's render.

Build times: the LIBERO import (once per process) and each env build, separately. The machine is
shared: its load average at start and end and the process's CPU time are recorded.

Usage:
    python benchmarks/bench_libero.py                      # ~2 min on 2 CPUs
    python benchmarks/bench_libero.py --steps 200 --task libero_spatial.0
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

DEFAULT_OUT = REPO / "benchmarks" / "results" / "libero.json"


def _actions(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, (n, 7))
    a[:, 6] = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    return a


def _rate(step, actions: np.ndarray, warmup: int = 3) -> float:
    for a in actions[:warmup]:
        step(a)
    t0 = time.perf_counter()
    for a in actions[warmup:]:
        step(a)
    return (len(actions) - warmup) / (time.perf_counter() - t0)


def _gl_renderer() -> str | None:
    try:
        import mujoco
        from OpenGL import GL

        ctx = mujoco.GLContext(8, 8)
        ctx.make_current()
        name = GL.glGetString(GL.GL_RENDERER)
        ctx.free()
        return name.decode() if isinstance(name, bytes) else str(name)
    except Exception as exc:  # pragma: no cover - informational only
        return f"unknown ({type(exc).__name__})"


def bench_tuned(task: str, size: int, actions: np.ndarray, heldout: int) -> dict:
    from pave_core.sim.env import make_env

    t0 = time.perf_counter()
    env = make_env(task, image_size=size)
    build = time.perf_counter() - t0
    try:
        env.reset(heldout)
        rate = _rate(lambda a: env.step(a), actions)
        env.reset(heldout)
        blind = _rate(lambda a: env.step(a, render=False), actions)
        out = {"build_s": round(build, 2), "steps_per_s": round(rate, 2), "no_render_steps_per_s": round(blind, 2)}
        if size == 128:
            out["breakdown_ms"] = breakdown(env, actions, heldout)
        return out
    finally:
        env.close()


def breakdown(env, actions: np.ndarray, heldout: int) -> dict:
    """Milliseconds per control step: physics alone, robosuite's step without rendering, each camera."""
    import mujoco

    raw = env.raw
    model, data = raw.sim.model._model, raw.sim.data._data
    substeps = int(round(raw.control_timestep / raw.model_timestep))
    env.reset(heldout)
    scratch = mujoco.MjData(model)
    n = len(actions)
    physics = step = 0.0
    cams = [0.0, 0.0]
    for a in actions:
        mujoco.mj_copyData(scratch, model, data)  # the same state and controls, stepped aside
        t0 = time.perf_counter()
        for _ in range(substeps):
            mujoco.mj_step(model, scratch)
        physics += time.perf_counter() - t0
        t0 = time.perf_counter()
        env.step(a, render=False)
        step += time.perf_counter() - t0
        for i, cam in enumerate(env._cam_ids):
            t0 = time.perf_counter()
            env._renderer.render(cam)
            cams[i] += time.perf_counter() - t0
    render = sum(cams)
    ms = lambda s: round(1000 * s / n, 2)  # noqa: E731
    return {
        "substeps": substeps,
        "physics_mj_step": ms(physics),
        "step_without_render": ms(step),
        "controller_and_python": ms(step - physics),
        "render_agentview": ms(cams[0]),
        "render_wrist": ms(cams[1]),
        "render_both": ms(render),
        "total": ms(step + render),
    }


def bench_libero_default(task: str, size: int, actions: np.ndarray, k: int) -> dict:
    """LIBERO's OffScreenRenderEnv as openpi builds it: robosuite renders the camera observables."""
    from pave_core.sim.libero import fixed_init_states, import_libero, libero_bddl_file
    from pave_core.sim.tasks import get_task

    import_libero()
    from libero.libero.envs import OffScreenRenderEnv

    spec = get_task(task)
    t0 = time.perf_counter()
    env = OffScreenRenderEnv(
        bddl_file_name=str(libero_bddl_file(spec.suite, spec.index)), camera_heights=size, camera_widths=size
    )
    build = time.perf_counter() - t0
    try:
        env.seed(0)
        env.reset()
        env.set_init_state(fixed_init_states(spec.suite, spec.index)[k])
        obs = {}

        def step(a):
            obs.update(env.step(a)[0])

        rate = _rate(step, actions)
        assert obs["agentview_image"].shape == (size, size, 3)
        sim = env.env.sim
        t0 = time.perf_counter()
        for _ in range(10):
            sim.render(camera_name="agentview", width=size, height=size)
        one_cam = (time.perf_counter() - t0) / 10
        return {"build_s": round(build, 2), "steps_per_s": round(rate, 2),
                "render_one_camera_ms": round(1000 * one_cam, 2)}
    finally:
        env.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="libero_object.0")
    parser.add_argument("--steps", type=int, default=60, help="timed control steps per configuration")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()

    from pave_core.episodes.splits import init_state_ids
    from pave_core.sim.libero import import_libero

    load_start = os.getloadavg()
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    import_libero()
    import_s = time.perf_counter() - t0
    heldout = init_state_ids("heldout", 1)[0]  # LIBERO's fixed init state 0
    actions = _actions(args.steps + 3)

    results = {
        "task": args.task,
        "timed_steps": args.steps,
        "init_state": "LIBERO fixed init state 0 (heldout offset 0)",
        "libero_import_s": round(import_s, 2),
        "tuned": {f"2x{s}": bench_tuned(args.task, s, actions, heldout) for s in (128, 64)},
        "libero_default": {f"2x{s}": bench_libero_default(args.task, s, actions, 0) for s in (128, 64)},
    }
    results["machine"] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "gl_renderer": _gl_renderer(),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        "load_average_start": [round(x, 2) for x in load_start],
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
        "process_cpu_s": round(time.process_time() - cpu0, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    text = json.dumps(results, indent=2)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
