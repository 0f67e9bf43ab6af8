"""How close `pave-stage plan` comes: its estimate of every stage a finished run timed, against the
stage's measured span (data/timings.jsonl: the timed body plus the gap before it), and the totals.

A stage whose timing went into docs/rates.json checks nothing (it is marked fitted); a run at
another scale, or of another task family, does (e.g. make libero's workspace against rates from
robosuite runs), and so do a run's stages that finished after `pave-stage rates --finished-before`.

Usage: python benchmarks/bench_plan.py --run data/libero --out benchmarks/results/plan-libero.json
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from stages.common import StageError
from stages.plan import estimates_against_measured

from results_file import write_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a finished run's workspace (params.yaml, data/)")
    parser.add_argument("--rates", type=Path, default=Path("docs/rates.json"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/plan.json"))
    args = parser.parse_args()
    try:
        rows, totals = estimates_against_measured(args.run, args.rates)
    except StageError as err:
        raise SystemExit(f"error: {err}") from None
    for stage, row in {**rows, **totals}.items():
        print(f"{stage:<18} estimate {row['estimate_s']:>8.0f} s  measured {row['measured_s']:>8.0f} s  "
              f"{row['estimate_over_measured']:.2f}x{'  (fitted)' if row.get('in_fit') else ''}")
    write_results(args.out, {"run": str(args.run), "rates": str(args.rates), "cpu_count": os.cpu_count(),
                             "stages": rows, "totals": totals})


if __name__ == "__main__":
    main()
