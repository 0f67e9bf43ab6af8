"""How long `make smoke` takes from nothing, and where the time goes: the whole loop on the smoke
profile (what `make smoke` runs: scripts/workspace.sh smoke DIR) in a fresh workspace, --repeats
times. Each run's data/timings.jsonl splits its wall time into the stages' timed bodies, the gaps
between them (a stage's interpreter start-up and imports before its timer, and DVC's own work) and
the set-up before the first stage (copying the code, params, `dvc init`, the plan).

Run it on an idle machine: the figures are wall times.

Usage: python benchmarks/bench_smoke.py --repeats 3 --out benchmarks/results/smoke.json
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stages.plan import read_timings

from results_file import write_results

ROOT = Path(__file__).resolve().parents[1]
SMOKE_ENV = {"MUJOCO_GL": "egl", "DVC_NO_ANALYTICS": "1", "HF_HUB_OFFLINE": "1"}  # what the Makefile exports


def smoke_once(workspace: Path) -> dict:
    """Wall time of one smoke run in ``workspace`` (which must not exist), split as the module says."""
    # the venv's bin first, so pave-stage and dvc are this interpreter's
    env = {**SMOKE_ENV, **os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    start = time.time()  # the clock of the timings' "finished"
    run = subprocess.run([str(ROOT / "scripts/workspace.sh"), "smoke", str(workspace)], cwd=ROOT, env=env,
                         capture_output=True, text=True)
    end = time.time()
    if run.returncode != 0:
        raise SystemExit(f"error: make smoke's workspace run failed in {workspace}:\n{run.stderr[-2000:]}")
    records = read_timings(workspace / "data")
    bodies = sum(r["seconds"] for r in records)
    first_start = records[0]["finished"] - records[0]["seconds"]
    return {"wall_s": round(end - start, 1), "stages": len(records), "stage_bodies_s": round(bodies, 1),
            "setup_s": round(first_start - start, 1),
            "between_stages_s": round(records[-1]["finished"] - first_start - bodies, 1),
            "after_last_stage_s": round(end - records[-1]["finished"], 1),
            "stage_s": {r["stage"]: r["seconds"] for r in records}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/smoke.json"))
    args = parser.parse_args()
    runs = []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="bench-smoke-") as tmp:
            runs.append(smoke_once(Path(tmp) / "smoke"))
        print(f"run {i + 1}/{args.repeats}: {runs[-1]['wall_s']:.1f} s", flush=True)
    walls = [r["wall_s"] for r in runs]
    write_results(args.out, {"cpu_count": os.cpu_count(), "load_avg_1min_at_end": round(os.getloadavg()[0], 2),
                             "wall_s": walls, "median_wall_s": statistics.median(walls), "max_wall_s": max(walls),
                             "runs": runs})


if __name__ == "__main__":
    main()
