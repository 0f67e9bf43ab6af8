"""Benchmark the LIBERO scripted experts (pave_core.sim.libero_experts: libero_object, libero_spatial):
success per task.

For each task and split, the expert runs one episode from each of the first n init-state ids of
the split (``pave_core.episodes.splits.init_state_ids``), cameras off (rendering never changes the
physics), until LIBERO's success or the suite's step limit (``TaskSpec.horizon``, 280 for
libero_object; the adapter's 10 settle steps after each reset are not counted). Splits:

* ``demo``: freshly sampled placements (LIBERO's placement samplers seeded from the id), where
  PAVE's demonstrations come from; the figure the >= 90 % goal is about.
* ``dev``: freshly sampled placements of another id block (the libero_spatial expert was tuned
  on these);
* ``heldout``: LIBERO's 50 fixed init states per task (the standard evaluation protocol), a
  separate figure.
* ``dev-placed``: dev placements used the way LIBERO's evaluation uses its fixed states: placement
  i's objects (its whole state) set over the fixtures of placement i + 1, so what lies in or on a
  fixture (libero_spatial.4's bowl in the drawer) lies anywhere relative to it the two samplings
  allow, as on the fixed states, while nothing is taken from those (``LiberoEnv.placed_state``).

Reported per task and split: successes, success rate, the failed ids with the phase the expert
was in and the object's final position, mean and max episode length (successful episodes), and
wall time; the JSON also records the load average (the machine is shared).

Usage:
    python benchmarks/bench_libero_experts.py                         # 10 tasks x 50, both splits
    python benchmarks/bench_libero_experts.py --tasks libero_object.3 --episodes 5 --splits demo
    python benchmarks/bench_libero_experts.py --workers 2             # one process per task
    python benchmarks/bench_libero_experts.py --suite libero_spatial --splits heldout --episodes 10
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.bench_collect import _setup_child  # noqa: E402
from results_file import package_versions, write_results  # noqa: E402

DEFAULT_OUT = REPO / "benchmarks" / "results" / "libero_experts.json"
SPLITS = ("demo", "dev", "heldout", "dev-placed")
DEFAULT_SPLITS = ("demo", "heldout")


def run_task(args: tuple[str, str, int]) -> dict:
    """Episodes of one task on one split; returns that (task, split)'s figures."""
    task, split, n_episodes = args
    _setup_child()
    import numpy as np

    from pave_core.episodes.splits import init_state_ids
    from pave_core.sim.families import make_env, make_expert

    t0 = time.perf_counter()
    env = make_env(task, render=False)
    expert = make_expert(task)
    build_s = time.perf_counter() - t0
    placed = split == "dev-placed"
    ids = init_state_ids("dev" if placed else split, n_episodes + placed)
    fixtures_from = dict(zip(ids, ids[1:]))
    ids = ids[:n_episodes]
    lengths, successes, failures = [], [], []
    steps = 0
    for init_id in ids:
        if placed:
            env.reset(init_id)
            env.placed_state = env.initial_state
            obs = env.reset(fixtures_from[init_id])
        else:
            obs = env.reset(init_id)
        expert.reset(obs)
        ok = False
        for _ in range(env.horizon):
            res = env.step(expert.act(obs), render=False)
            obs = res.observation
            if res.success:
                ok = True
                break
        steps += env.steps
        successes.append(ok)
        lengths.append(env.steps)
        if not ok:
            failures.append(
                {"init_state_id": init_id, "phase": expert.phase,
                 "object_pos": [round(float(v), 3) for v in obs.object_pos]}
            )
    env.close()
    wall = time.perf_counter() - t0
    ok_len = [n for n, s in zip(lengths, successes) if s]
    return {
        "task": task,
        "split": split,
        "instruction": env.instruction,
        "n_episodes": n_episodes,
        "init_state_ids": f"{ids[0]}..{ids[-1]}" if ids else "",
        "successes": int(sum(successes)),
        "success_rate": round(float(np.mean(successes)), 4) if ids else None,
        "failures": failures,
        "mean_length_success": round(float(np.mean(ok_len)), 2) if ok_len else None,
        "max_length_success": int(max(ok_len)) if ok_len else None,
        "horizon": env.horizon,
        "build_s": round(build_s, 2),
        "wall_s": round(wall, 2),
        "steps_per_s": round(steps / (wall - build_s), 1) if wall > build_s else None,
    }



def _summary(rows: list[dict]) -> dict:
    """Per split: the worst task's rate, the pooled rate, and whether every task reached 90 %."""
    out = {}
    for split in sorted({r["split"] for r in rows}):
        sel = [r for r in rows if r["split"] == split]
        out[split] = {
            "tasks": len(sel),
            "episodes": sum(r["n_episodes"] for r in sel),
            "successes": sum(r["successes"] for r in sel),
            "min_task_success_rate": min(r["success_rate"] for r in sel),
            "all_tasks_at_least_90pct": all(r["success_rate"] >= 0.9 for r in sel),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default=None, help="comma-separated task names (default: the suite's ten)")
    ap.add_argument("--suite", default="libero_object", help="the suite whose ten tasks run without --tasks")
    ap.add_argument("--episodes", type=int, default=50, help="episodes per task and split")
    ap.add_argument("--splits", nargs="+", choices=SPLITS, default=list(DEFAULT_SPLITS))
    ap.add_argument("--workers", type=int, default=1, help="processes, one (task, split) each at a time")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output path")
    args = ap.parse_args(argv)

    _setup_child()
    from pave_core.sim.tasks import SCRIPTED_LIBERO_SUITES, get_task

    if args.tasks is None:
        tasks = [f"{args.suite}.{i}" for i in range(10)]
    else:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    for t in tasks:
        if get_task(t).suite not in SCRIPTED_LIBERO_SUITES:  # raises for an unregistered name
            ap.error(f"task {t!r} is not in a suite with a scripted expert ({', '.join(SCRIPTED_LIBERO_SUITES)})")
    if args.episodes < 1 or ("heldout" in args.splits and args.episodes > 50):
        ap.error("--episodes must be 1..50 (LIBERO has 50 fixed init states per task)")
    if args.workers < 1:
        ap.error("--workers must be >= 1")

    jobs = [(t, s, args.episodes) for s in args.splits for t in tasks]
    t0 = time.perf_counter()
    load_start = [round(x, 2) for x in os.getloadavg()]
    if args.workers == 1:
        rows = [run_task(j) for j in jobs]
    else:
        with mp.get_context("spawn").Pool(args.workers) as pool:
            rows = pool.map(run_task, jobs, chunksize=1)
    for r in rows:
        print(
            f"[{r['split']}] {r['task']}: {r['successes']}/{r['n_episodes']} success, mean length "
            f"{r['mean_length_success']} (max {r['max_length_success']}, limit {r['horizon']}), "
            f"{r['wall_s']} s",
            flush=True,
        )
    result = {
        "benchmark": "bench_libero_experts",
        "created_unix": int(time.time()),
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
            "loadavg_at_start": load_start,
            "loadavg_at_end": [round(x, 2) for x in os.getloadavg()],
            **package_versions("mujoco", "robosuite", "rpent-libero", "bddl", "numpy"),
        },
        "settings": {"tasks": tasks, "episodes": args.episodes, "splits": args.splits,
                     "workers": args.workers, "cameras": False},
        "summary": _summary(rows),
        "results": {s: {r["task"]: r for r in rows if r["split"] == s} for s in args.splits},
        "total_wall_s": round(time.perf_counter() - t0, 1),
    }
    for split, s in result["summary"].items():
        print(f"[{split}] {s['successes']}/{s['episodes']} overall, worst task "
              f"{s['min_task_success_rate']:.2f}, all >= 90%: {s['all_tasks_at_least_90pct']}")
    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
