"""Collection on the Ray backend: env steps/s of 1 and 2 Ray workers and of local processes, and
whether the artifacts are byte-identical (episodes and manifest; same config hash given).

Scripted-expert demonstrations (both 64x64 cameras) of ``--episodes`` Lift states per run, timed
from the first task submitted to the last episode in, worker start-up included (a Ray worker
imports the simulator once, then keeps its env between episodes). Each Ray instance is started
before its timed run. The machine is shared: the load average is recorded at start and end.

Usage: MUJOCO_GL=egl python benchmarks/bench_ray.py --out benchmarks/results/ray.json
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import ray

from pave_core.collect import CollectSettings, EpisodeJob, ExpertSpec, SimEnvSpec, collect_to_artifact
from pave_core.episodes.manifest import MANIFEST_FILE
from pave_core.episodes.splits import init_state_ids
from pave_core.ray_backend import RayBackend
from pave_core.sim.tasks import get_task

from results_file import write_results


def run(dest: Path, jobs, workers: int, backend: RayBackend | None) -> dict:
    settings = CollectSettings(env=SimEnvSpec(64), horizons={"Lift": get_task("Lift").horizon}, config_hash="b" * 64)
    if backend is not None:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        start = time.perf_counter()
        collect_to_artifact(dest, jobs, ExpertSpec(), settings, workers=workers, stage="collect", round=0,
                            backend=backend)
        seconds = time.perf_counter() - start
    finally:
        if backend is not None:
            ray.shutdown()
    import polars as pl

    steps = int(pl.read_parquet(dest / MANIFEST_FILE)["length"].sum())
    return {"workers": workers, "backend": "ray" if backend else "local", "seconds": round(seconds, 2),
            "env_steps": steps, "steps_per_s": round(steps / seconds, 2)}


def same_bytes(a: Path, b: Path) -> bool:
    names = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file())
    return names == sorted(p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file()) and \
        all((a / n).read_bytes() == (b / n).read_bytes() for n in names)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/ray.json"))
    parser.add_argument("--episodes", type=int, default=48,
                        help="a collection stage's size: a dozen would time mostly worker start-up")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    jobs = [EpisodeJob("Lift", state, "demo", 0) for state in init_state_ids("demo", args.episodes)]
    report = {"episodes": args.episodes, "task": "Lift", "cpu_count": os.cpu_count(), "load_average_start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        runs = {"ray_1": run(root / "ray_1", jobs, 1, RayBackend(num_cpus=1)),
                "ray_2": run(root / "ray_2", jobs, 2, RayBackend(num_cpus=2)),
                "local_2": run(root / "local_2", jobs, 2, None)}
        report["runs"] = runs
        report["ray_2_over_ray_1"] = round(runs["ray_2"]["steps_per_s"] / runs["ray_1"]["steps_per_s"], 2)
        report["ray_2_over_local_2"] = round(runs["ray_2"]["steps_per_s"] / runs["local_2"]["steps_per_s"], 2)
        report["byte_identical_to_local"] = same_bytes(root / "ray_2", root / "local_2") and \
            same_bytes(root / "ray_1", root / "local_2")
    report["load_average_end"] = os.getloadavg()
    write_results(args.out, report)


if __name__ == "__main__":
    main()
