"""Benchmark data collection in the simulator: env steps/s and scripted-expert success.

Throughput: workers (1, then 2 in parallel; 'spawn' processes) each build an env with
both 64x64 cameras (build time reported separately), wait at a barrier, then run the
scripted expert for a fixed wall-clock window, resetting on success or at the horizon,
and count control steps (resets included in the time). Reported per task: steps/s of
one worker, the total of two workers, and the ratio two/one. The machine is shared:
the load average at start/end and each worker's CPU time are recorded alongside.

Experts (``--experts``): success rate and episode lengths of each task's scripted expert
over init_state_ids 0..n-1, within the task horizon. Cameras are off by default for
speed (``--expert-render`` turns them on); rendering does not change the physics, so the
trajectories are identical either way (tests/sim checks this).

Evaluation frames (``--policy ACTOR_DIR``): the evaluate stage's episodes (that actor, 8
actions per chunk) on the first n held-out states of each task, each run twice in one
process, with every image rendered and kept (``evaluate.all_frames=true``) and with only the
policy's decision steps (false), the order alternating by episode so both see the same load.
Reported per task: seconds of each, their ratio, and whether every episode's actions and
outcome are the same both ways.

Usage:
    python benchmarks/bench_collect.py                    # throughput, ~2 min
    python benchmarks/bench_collect.py --experts          # + expert success, ~+2 min
    python benchmarks/bench_collect.py --experts --no-throughput --n-episodes 50
    python benchmarks/bench_collect.py --no-throughput --policy data/r0/actor --n-episodes 4 \
        --out benchmarks/results/eval_frames.json
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import sys
import time
from pathlib import Path

from results_file import package_versions, write_results

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "benchmarks" / "results" / "collect.json"
DEFAULT_TASKS = ("Lift", "Stack", "PickPlaceCan")


def _setup_child() -> None:
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    os.environ.setdefault("MUJOCO_GL", "egl")


def _throughput_worker(task: str, image_size: int, seconds: float, first_id: int, barrier, queue):
    _setup_child()
    from pave_core.sim.families import make_env, make_expert

    t0 = time.perf_counter()
    env = make_env(task, image_size=image_size)
    expert = make_expert(task)
    obs = env.reset(first_id)
    expert.reset(obs)
    build_s = time.perf_counter() - t0
    barrier.wait()
    steps = episodes = 0
    init_id = first_id
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    deadline = t_start + seconds
    while time.perf_counter() < deadline:
        res = env.step(expert.act(obs))
        obs = res.observation
        steps += 1
        if res.success or env.steps >= env.horizon:
            episodes += 1
            init_id += 1
            obs = env.reset(init_id)
            expert.reset(obs)
    elapsed = time.perf_counter() - t_start
    cpu = time.process_time() - cpu_start
    env.close()
    queue.put(
        {
            "steps": steps,
            "episodes_finished": episodes,
            "elapsed_s": round(elapsed, 3),
            "steps_per_s": round(steps / elapsed, 2),
            # CPU time of this process (all threads): steps per CPU-second is less
            # sensitive to other load on a shared machine than steps/s.
            "cpu_s": round(cpu, 3),
            "steps_per_cpu_s": round(steps / cpu, 2) if cpu > 0 else None,
            "build_s": round(build_s, 3),
        }
    )


def _run_workers(ctx, task: str, n_workers: int, image_size: int, seconds: float) -> dict:
    barrier = ctx.Barrier(n_workers)
    queue = ctx.Queue()
    procs = [
        ctx.Process(
            target=_throughput_worker,
            args=(task, image_size, seconds, 1000 * (i + 1), barrier, queue),
        )
        for i in range(n_workers)
    ]
    t0 = time.perf_counter()
    for p in procs:
        p.start()
    results = [queue.get(timeout=seconds + 600) for _ in procs]
    for p in procs:
        p.join()
        if p.exitcode != 0:
            raise RuntimeError(f"worker exited with code {p.exitcode}")
    return {
        "workers": n_workers,
        "steps_per_s": round(sum(r["steps_per_s"] for r in results), 2),
        "per_worker": results,
        "wall_s_incl_spawn_and_build": round(time.perf_counter() - t0, 2),
    }


def bench_throughput(tasks, image_size: int, seconds: float, start_method: str) -> dict:
    ctx = mp.get_context(start_method)
    out = {}
    for task in tasks:
        one = _run_workers(ctx, task, 1, image_size, seconds)
        two = _run_workers(ctx, task, 2, image_size, seconds)
        out[task] = {
            "one_worker": one,
            "two_workers": two,
            "ratio_two_over_one": round(two["steps_per_s"] / one["steps_per_s"], 3),
        }
        print(
            f"[throughput] {task}: 1 worker {one['steps_per_s']:.1f} steps/s, "
            f"2 workers {two['steps_per_s']:.1f} steps/s "
            f"(x{out[task]['ratio_two_over_one']:.2f}); "
            f"build {one['per_worker'][0]['build_s']:.2f} s",
            flush=True,
        )
    return out


def _expert_worker(args) -> dict:
    task, n_episodes, render = args
    _setup_child()
    import numpy as np

    from pave_core.sim.families import make_env, make_expert

    env = make_env(task, render=render)
    expert = make_expert(task)
    lengths, successes = [], []
    t0 = time.perf_counter()
    for init_id in range(n_episodes):
        obs = env.reset(init_id)
        expert.reset(obs)
        ok = False
        for _ in range(env.horizon):
            res = env.step(expert.act(obs))
            obs = res.observation
            if res.success:
                ok = True
                break
        successes.append(ok)
        lengths.append(env.steps)
    env.close()
    ok_len = [n for n, s in zip(lengths, successes) if s]
    return {
        "task": task,
        "n_episodes": n_episodes,
        "init_state_ids": f"0..{n_episodes - 1}",
        "successes": int(sum(successes)),
        "success_rate": round(float(np.mean(successes)), 4),
        "failed_init_state_ids": [i for i, s in enumerate(successes) if not s],
        "mean_length_success": round(float(np.mean(ok_len)), 2) if ok_len else None,
        "max_length_success": int(max(ok_len)) if ok_len else None,
        "horizon": env.horizon,
        "cameras": render,
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def bench_experts(tasks, n_episodes: int, render: bool, start_method: str) -> dict:
    ctx = mp.get_context(start_method)
    with ctx.Pool(processes=min(2, len(tasks))) as pool:
        results = pool.map(_expert_worker, [(t, n_episodes, render) for t in tasks], chunksize=1)
    out = {}
    for r in results:
        out[r.pop("task")] = r
    for task, r in out.items():
        print(
            f"[experts] {task}: {r['successes']}/{r['n_episodes']} success, "
            f"mean length {r['mean_length_success']} (max {r['max_length_success']}, "
            f"horizon {r['horizon']})",
            flush=True,
        )
    return out


def bench_eval_frames(actor_dir: Path, tasks, n_episodes: int, image_size: int) -> dict:
    import tempfile

    import numpy as np
    import torch

    from pave_core.collect import CollectSettings, EpisodeJob, SimEnvSpec, run_episode
    from pave_core.episodes.mcap_episode import read_episode
    from pave_core.episodes.splits import init_state_ids
    from pave_core.policy import PolicySpec
    from pave_core.sim.tasks import get_task

    torch.set_num_threads(1)  # as in the evaluate stage's workers
    out = {}
    for task in tasks:
        env = SimEnvSpec(image_size).build(task)
        controller = PolicySpec(actor_dir=str(actor_dir), policy_version="bench").build(task)
        settings = {all_frames: CollectSettings(SimEnvSpec(image_size), {task: get_task(task).horizon}, "bench",
                                                all_frames) for all_frames in (True, False)}
        seconds, steps, same, successes = {True: 0.0, False: 0.0}, 0, True, 0
        with tempfile.TemporaryDirectory() as tmp:
            for i, state in enumerate(init_state_ids("heldout", n_episodes)):
                episodes = {}
                for all_frames in ((True, False) if i % 2 == 0 else (False, True)):
                    path = Path(tmp) / f"{state}-{all_frames}.mcap"
                    start = time.perf_counter()
                    run_episode(env, controller, EpisodeJob(task, state, "heldout", 0), settings[all_frames], path)
                    seconds[all_frames] += time.perf_counter() - start
                    episodes[all_frames] = read_episode(path)
                every, decisions = episodes[True], episodes[False]
                same &= every.meta.outcome == decisions.meta.outcome and np.array_equal(every.actions,
                                                                                        decisions.actions)
                steps += every.meta.length
                successes += every.meta.outcome == "success"
        env.close()
        out[task] = {
            "episodes": n_episodes, "successes": successes, "steps": steps,
            "all_frames_s": round(seconds[True], 2), "decision_frames_s": round(seconds[False], 2),
            "ratio_all_over_decision": round(seconds[True] / seconds[False], 3),
            "same_actions_and_outcomes": bool(same)}
        print(f"[eval frames] {task}: {steps} steps, every image {seconds[True]:.1f} s, decision steps only "
              f"{seconds[False]:.1f} s (x{out[task]['ratio_all_over_decision']:.2f}); same actions: {same}",
              flush=True)
    return out



def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output path")
    ap.add_argument("--tasks", default=",".join(DEFAULT_TASKS), help="comma-separated task names")
    ap.add_argument("--seconds", type=float, default=12.0, help="measurement window per run")
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--start-method", choices=("spawn", "forkserver"), default="spawn")
    ap.add_argument("--no-throughput", action="store_true", help="skip the steps/s benchmark")
    ap.add_argument("--experts", action="store_true", help="also measure expert success")
    ap.add_argument("--n-episodes", type=int, default=50, help="episodes per task for --experts and --policy")
    ap.add_argument("--expert-render", action="store_true", help="cameras on during --experts")
    ap.add_argument("--policy", type=Path, metavar="ACTOR_DIR",
                    help="also time evaluation episodes of this actor with every image and with decision steps only")
    args = ap.parse_args(argv)

    _setup_child()
    from pave_core.sim.tasks import get_task

    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    for t in tasks:
        get_task(t)  # fail fast on a typo

    result: dict = {
        "benchmark": "bench_collect",
        "created_unix": int(time.time()),
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "loadavg_at_start": [round(x, 2) for x in os.getloadavg()],
            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"),
            **package_versions("mujoco", "robosuite", "numpy"),
        },
        "settings": {
            "tasks": tasks,
            "image_size": args.image_size,
            "cameras": ["agentview", "robot0_eye_in_hand"],
            "seconds_per_run": args.seconds,
            "start_method": args.start_method,
            "actions": "scripted expert (pave_core.sim.experts)",
        },
    }
    t0 = time.perf_counter()
    if not args.no_throughput:
        result["throughput"] = bench_throughput(tasks, args.image_size, args.seconds, args.start_method)
    if args.experts:
        result["experts"] = bench_experts(tasks, args.n_episodes, args.expert_render, args.start_method)
    if args.policy:
        result["settings"]["policy"] = str(args.policy)
        result["eval_frames"] = bench_eval_frames(args.policy, tasks, args.n_episodes, args.image_size)
    result["total_wall_s"] = round(time.perf_counter() - t0, 1)
    result["machine"]["loadavg_at_end"] = [round(x, 2) for x in os.getloadavg()]

    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
