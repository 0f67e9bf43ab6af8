"""Does a round's actor read its advantage condition? Measured on the chunks it was trained on.

For every labelled (positive or negative) anchor of round R's training set, the round-R actor's
flow-matching loss (eq. 3 per chunk, the same seeded noise and flow time under all three
conditions) under its own label, the flipped label and null, beside the same figure for a reader
of the label alone (one that knows each label's chunks in law, moment-matched, and nothing of the
observation: the flow-matching noise keeps it at a few percent even for a label that moves the
actions, so a small flip gain is no proof of an unused label; the conditions stage's behaviour
shares are). If flipping the label leaves the fit
of the actor's own training chunks unchanged, the condition carries nothing the actions depend on,
and no test-time condition can move the policy (Table 8's gap closes). The base actor, which never
saw a rollout label, is measured on the same chunks as the reference.

The actor stage writes the same measurement into data/r<R>/condition_use.json every round;
`measure` runs it on a checked-out experiment made before it did, into one JSON file of entries;
`table` reads such files and ablation snapshots (`scripts/ablations.py snapshot`), whose experiments
carry the file their actor stages wrote:

    dvc exp apply NAME && dvc checkout      # in the workspace: its data/ holds round R's artifacts
    python scripts/condition_use.py measure --round 1 --name NAME --into docs/data/condition-use.json
    python scripts/condition_use.py table --from docs/data/condition-use.json docs/data/SNAPSHOT.json \
        --write docs/results.md --block NAME
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from pave_core.artifacts import ArtifactError, write_bytes_atomic
from stages.common import DATA_ROOT, StageError
from stages.evolve import measure_condition_use

sys.path.insert(0, str(Path(__file__).resolve().parent))
from docblocks import write_block  # noqa: E402


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _percent(value: float | None) -> str:
    """A relative figure in percent; — where the file predates it (measured before the reader)."""
    return "—" if value is None else f"{100 * value:.1f}%"


def read_entries(path: Path) -> dict:
    """A `measure` file's entries, or a snapshot's: each experiment's data/r<R>/condition_use.json
    per round, as written by its actor stages."""
    data = json.loads(path.read_text())
    if "experiments" not in data:
        return data
    entries = {}
    for name, run in data["experiments"].items():
        files = sorted(f for f in run["metrics"] if f.endswith("/condition_use.json"))
        for file in files:  # an experiment of several rounds: one entry per round, named by its file
            entries[name if len(files) == 1 else f"{name} ({file})"] = run["metrics"][file]
    return entries


def table(measured: dict) -> str:
    lines = ["| experiment | actor | anchors | label | chunks (initial states) | loss, own label | flipped | null "
             "| flip gain ± s.e. (clustered by initial state) | gain / own loss | a reader of the label alone |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, entry in measured.items():
        for key in ("actor", "base"):
            who = f"round {entry['round']}" if key == "actor" else "base (reference)"
            for stratum, by_label in entry[key]["strata"].items():
                for label, row in by_label.items():
                    lines.append(
                        f"| {name} | {who} | {stratum} | {label} | {row['chunks']} ({row['episodes']}) "
                        f"| {_fmt(row['loss_own_label'])} | {_fmt(row['loss_flipped_label'])} | {_fmt(row['loss_null'])} "
                        f"| {_fmt(row['flip_gain'], 4)} ± {_fmt(row['flip_gain_se'], 4)} "
                        f"| {_fmt(None if row['flip_gain_relative'] is None else 100 * row['flip_gain_relative'], 1)}% "
                        f"| {_percent(row.get('label_reader_flip_gain_relative'))} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    m = sub.add_parser("measure", help="measure one data root's round and add it to a JSON file")
    m.add_argument("--round", type=int, required=True)
    m.add_argument("--name", required=True, help="the entry's name, e.g. the experiment's")
    m.add_argument("--into", type=Path, required=True, help="JSON file of entries (created, or the entry replaced)")
    m.add_argument("--draws", type=int, default=2, help="(noise, tau) draws averaged per chunk")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--threads", type=int, default=1)
    t = sub.add_parser("table", help="the markdown table of a JSON file's entries")
    t.add_argument("--from", dest="sources", type=Path, nargs="+", required=True,
                   help="measure files and ablation snapshots")
    t.add_argument("--write", type=Path, help="write it into this file's generated block (--block)")
    t.add_argument("--block")
    args = parser.parse_args(argv)
    if args.command == "measure":
        if args.round < 1:
            parser.error("--round: an evolution round (>= 1); the base actor has no rollout labels")
        torch.set_num_threads(args.threads)
        entries = json.loads(args.into.read_text()) if args.into.is_file() else {}
        try:
            entries[args.name] = measure_condition_use(args.round, DATA_ROOT, args.draws, args.seed)
        except (ArtifactError, StageError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        # a killed run leaves the previous file whole
        write_bytes_atomic(args.into, (json.dumps(entries, indent=1, sort_keys=True) + "\n").encode())
        return 0
    body = table({name: entry for source in args.sources for name, entry in read_entries(source).items()})
    if args.write is None:
        print(body)
        return 0
    if not args.block:
        parser.error("--write needs --block")
    command = ["python", "scripts/condition_use.py", "table", "--from", *map(str, args.sources), "--write",
               str(args.write), "--block", args.block]
    write_block(args.write, args.block, command, body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
