"""Benchmark the scripted experts' strategies (pave_core/sim/experts.py) and the behaviour
classifier (pave_core/sim/behaviour.py) on sampled states.

For each task and strategy, the expert runs one episode from each of the first n demo-split init
states, cameras off (rendering never changes the physics), until success or the task's horizon.
Reported per (task, strategy): success rate, mean and max length of the successful episodes, and
what the classifier names each episode (its share right is the check the classifier must pass:
>= 95% on the experts' own episodes).

Usage:
    python benchmarks/bench_strategies.py                               # Lift, Stack, PickPlaceCan
    python benchmarks/bench_strategies.py --tasks Lift --episodes 50 --out benchmarks/results/strategies-lift.json
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing as mp
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.bench_collect import _setup_child  # noqa: E402
from results_file import package_versions, write_results  # noqa: E402

DEFAULT_OUT = REPO / "benchmarks" / "results" / "strategies.json"


def run_task(args: tuple[str, int, int | None]) -> dict:
    """Every strategy of one task on its first n demo states."""
    task, n_episodes, horizon = args
    _setup_child()
    import numpy as np

    from pave_core.episodes.splits import init_state_ids
    from pave_core.sim.behaviour import expert_episode
    from pave_core.sim.families import make_env, make_expert
    from pave_core.sim.tasks import STRATEGIES, get_task

    horizon = horizon or get_task(task).horizon
    env = make_env(task, render=False)
    rows = {}
    for strategy in STRATEGIES:
        t0 = time.perf_counter()
        lengths, successes, named = [], [], collections.Counter()
        for state in init_state_ids("demo", n_episodes):
            episode = expert_episode(env, make_expert(task, strategy), state, horizon)
            successes.append(episode.success)
            lengths.append(episode.length)
            named[episode.behaviour] += 1
        won = [n for n, s in zip(lengths, successes) if s]
        rows[strategy] = {
            "episodes": n_episodes, "success_rate": round(float(np.mean(successes)), 4),
            "mean_length_success": round(float(np.mean(won)), 2) if won else None,
            "max_length_success": max(won) if won else None,
            "classified": dict(sorted(named.items())),
            "classified_right": round(named[strategy] / n_episodes, 4),
            "wall_s": round(time.perf_counter() - t0, 1)}
    env.close()
    return {"task": task, "horizon": horizon, "strategies": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=["Lift", "Stack", "PickPlaceCan"])
    parser.add_argument("--episodes", type=int, default=30, help="demo states per task and strategy")
    parser.add_argument("--horizon", type=int, default=None, help="max steps (default: each task's M_task)")
    parser.add_argument("--workers", type=int, default=2, help="processes, one task each")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args()
    jobs = [(task, args.episodes, args.horizon) for task in args.tasks]
    with mp.get_context("spawn").Pool(min(args.workers, len(jobs))) as pool:
        tasks = pool.map(run_task, jobs)
    write_results(args.out, {"benchmark": "strategies", "episodes": args.episodes, "tasks": tasks,
                             "packages": package_versions("mujoco", "robosuite")})


if __name__ == "__main__":
    main()
