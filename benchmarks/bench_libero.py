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
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from results_file import write_results  # noqa: E402

DEFAULT_OUT = REPO / "benchmarks" / "results" / "libero.json"


def _actions(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, (n, 7))
    a[:, 6] = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    return a


def _timed(step, actions: np.ndarray) -> float:
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return len(actions) / (time.perf_counter() - t0)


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


def _build_tuned(task: str, size: int):
    from pave_core.sim.families import make_env

    t0 = time.perf_counter()
    env = make_env(task, image_size=size)
    return env, time.perf_counter() - t0


def _build_default(task: str, size: int):
    """LIBERO's OffScreenRenderEnv as openpi builds it (robosuite renders the camera observables
    with LIBERO's default render settings); hard_reset=False only so that a round's reset is cheap."""
    from pave_core.sim.libero import import_libero, libero_bddl_file
    from pave_core.sim.tasks import get_task

    import_libero()
    from libero.libero.envs import OffScreenRenderEnv

    spec = get_task(task)
    t0 = time.perf_counter()
    env = OffScreenRenderEnv(bddl_file_name=str(libero_bddl_file(spec.suite, spec.index)),
                             camera_heights=size, camera_widths=size, hard_reset=False)
    build = time.perf_counter() - t0
    env.seed(0)
    env.reset()
    return env, build


def _breakdown_round(env, actions: np.ndarray) -> dict[str, float]:
    """Seconds per control step: physics alone (mj_step x substeps on a copy of the state and
    controls), robosuite's step without rendering, each camera's render."""
    import mujoco

    raw = env.raw
    model, data = raw.sim.model._model, raw.sim.data._data
    substeps = int(round(raw.control_timestep / raw.model_timestep))
    scratch = mujoco.MjData(model)
    physics = step = 0.0
    cams = [0.0, 0.0]
    for a in actions:
        mujoco.mj_copyData(scratch, model, data)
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
    n = len(actions)
    return {"physics_mj_step": physics / n, "step_without_render": step / n,
            "controller_and_python": (step - physics) / n, "render_agentview": cams[0] / n,
            "render_wrist": cams[1] / n, "render_both": sum(cams) / n, "total": (step + sum(cams)) / n}


def _summary(rates: list[float]) -> dict:
    return {"steps_per_s": round(float(np.median(rates)), 2), "min": round(min(rates), 2),
            "max": round(max(rates), 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="libero_object.0")
    parser.add_argument("--steps", type=int, default=30, help="timed control steps per round and configuration")
    parser.add_argument("--rounds", type=int, default=5, help="rounds; each runs every configuration once")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()

    from pave_core.episodes.splits import init_state_ids
    from pave_core.sim.libero import fixed_init_states, import_libero
    from pave_core.sim.tasks import get_task

    load_start = os.getloadavg()
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    import_libero()
    import_s = time.perf_counter() - t0
    spec = get_task(args.task)
    heldout = init_state_ids("heldout", 1)[0]  # LIBERO's fixed init state 0
    fixed = fixed_init_states(spec.suite, spec.index)[0]
    actions = _actions(args.steps)

    tuned = {s: _build_tuned(args.task, s) for s in (128, 64)}
    default = {s: _build_default(args.task, s) for s in (128, 64)}

    def ours(size, render):
        env = tuned[size][0]
        env.reset(heldout)  # untimed: LIBERO's state 0, then the 10 settle steps
        return _timed(lambda a: env.step(a, render=render), actions)

    def theirs(size):
        env = default[size][0]
        env.set_init_state(fixed)  # untimed
        return _timed(env.step, actions)

    configs = {
        "tuned/2x128": lambda: ours(128, True),
        "tuned/2x64": lambda: ours(64, True),
        "no_render": lambda: ours(128, False),
        "libero_default/2x128": lambda: theirs(128),
        "libero_default/2x64": lambda: theirs(64),
    }
    rates: dict[str, list[float]] = {name: [] for name in configs}
    parts: list[dict[str, float]] = []
    for _ in range(args.rounds):  # interleaved, so a change in the shared machine's load hits all alike
        for name, run in configs.items():
            rates[name].append(run())
        tuned[128][0].reset(heldout)
        parts.append(_breakdown_round(tuned[128][0], actions))
    env = tuned[128][0].raw
    results = {
        "task": args.task,
        "init_state": "LIBERO's fixed init state 0 (heldout offset 0)",
        "timed_steps_per_round": args.steps,
        "rounds": args.rounds,
        "statistic": "median steps/s over rounds (min, max)",
        "libero_import_s": round(import_s, 2),
        "build_s": {**{f"tuned/2x{s}": round(b, 2) for s, (_, b) in tuned.items()},
                    **{f"libero_default/2x{s}": round(b, 2) for s, (_, b) in default.items()}},
        "steps_per_s": {name: _summary(r) for name, r in rates.items()},
        "breakdown_ms_2x128": {"substeps_per_step": int(round(env.control_timestep / env.model_timestep)),
                               **{k: round(1000 * float(np.median([p[k] for p in parts])), 2) for k in parts[0]}},
    }
    for env, _ in (*tuned.values(), *default.values()):
        env.close()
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
    write_results(args.out, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
