"""Generated parts of the docs that are not ablation tables.

    python scripts/docs.py pipeline --write README.md    # the pipeline figure, from dvc.yaml
    python scripts/docs.py plan-check --run RUN --write docs/results.md   # the plan against a timed run

The figure is `dvc dag --mermaid --collapse-foreach-matrix`: one node per stage, the per-round
stages (collect, encode, pool, critic, advantages, relabel, actor, evaluate, conditions,
robustness) collapsed into one node each; their edges into themselves are round r-1 feeding round r.

The plan check prices every stage a run timed with docs/rates.json and the run's params, beside the
time the stage took (RUN: a copy of the run's params.yaml and data/timings.jsonl), and says whether
the stage's timing went into the rates (`pave-stage rates --finished-before` leaves later ones out).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from docblocks import write_block

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from stages.common import StageError  # noqa: E402  (the repo root is on the path only from here)
from stages.plan import estimates_against_measured  # noqa: E402


def pipeline_figure() -> str:
    dag = subprocess.run(["dvc", "dag", "--mermaid", "--collapse-foreach-matrix"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return f"```mermaid\n{dag.strip()}\n```"


def plan_check_table(run: Path, rates_file: Path) -> str:
    try:
        rows, totals = estimates_against_measured(run, rates_file)
    except StageError as err:
        raise SystemExit(f"error: {err}") from None
    lines = ["| stage | plan's estimate, min | measured, min | estimate / measured | timing in the rates' fit |",
             "|---|---|---|---|---|"]
    for stage, row in rows.items():
        lines.append(f"| `{stage}` | {row['estimate_s'] / 60:.1f} | {row['measured_s'] / 60:.1f} | "
                     f"{row['estimate_over_measured']:.2f}x | {'yes' if row['in_fit'] else 'no'} |")
    for name, row in totals.items():
        lines.append(f"| **{name}** | {row['estimate_s'] / 60:.1f} | {row['measured_s'] / 60:.1f} | "
                     f"{row['estimate_over_measured']:.2f}x | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("pipeline").add_argument("--write", type=Path, required=True, help="file with a pipeline block")
    check = sub.add_parser("plan-check", help="the plan's estimates against the stages a run timed")
    check.add_argument("--run", type=Path, required=True, help="folder with the run's params.yaml and data/timings.jsonl")
    check.add_argument("--rates", type=Path, default=Path("docs/rates.json"), help="rates the plan prices with")
    check.add_argument("--write", type=Path, required=True, help="file with a plan-check block")
    args = parser.parse_args(argv)
    command = ["python", "scripts/docs.py", *(argv or sys.argv[1:])]
    if args.command == "pipeline":
        write_block(args.write, "pipeline", command, pipeline_figure())
    else:
        write_block(args.write, "plan-check", command, plan_check_table(args.run, args.rates))
    return 0


if __name__ == "__main__":
    sys.exit(main())
