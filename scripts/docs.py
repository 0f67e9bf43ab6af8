"""Generated parts of the docs that are not results tables.

    python scripts/docs.py pipeline --write README.md    # the pipeline figure, from dvc.yaml

The figure is `dvc dag --mermaid --collapse-foreach-matrix`: one node per stage, the per-round
stages (collect, encode, pool, critic, advantages, relabel, actor, evaluate, conditions,
robustness) collapsed into one node each; their edges into themselves are round r-1 feeding round r.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from docblocks import write_block

ROOT = Path(__file__).resolve().parents[1]


def pipeline_figure() -> str:
    dag = subprocess.run(["dvc", "dag", "--mermaid", "--collapse-foreach-matrix"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    return f"```mermaid\n{dag.strip()}\n```"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("pipeline").add_argument("--write", type=Path, required=True, help="file with a pipeline block")
    args = parser.parse_args(argv)
    write_block(args.write, "pipeline", ["python", "scripts/docs.py", *(argv or sys.argv[1:])], pipeline_figure())
    return 0


if __name__ == "__main__":
    sys.exit(main())
