"""LIBERO's figures on LIBERO's protocol (conf/profile/libero_object.yaml, docs/libero.md): every
task's 50 fixed init states, from the workspaces that ran them (`scripts/workspace.sh libero_object DIR`).

    python scripts/libero.py snapshot --workspace data/libero_object --name pave --into docs/data/libero-heldout.json
    python scripts/libero.py table --from docs/data/libero-heldout.json --write docs/results.md --block libero-heldout

A snapshot entry keeps each evaluated episode's success by (task, init state), for the base actor
("base") and the round-1 actor ("round1") where the workspace has one, and under each robustness
dimension that ran. The tables follow the paper's layout: success per suite (its LIBERO table) and
per perturbation dimension (its LIBERO-Plus table, LIBERO-PRO's three beside), each as the mean over
the suite's episodes ± its standard error clustered by seed (from one seed, the episodes' own); per
task with its 95% Wilson interval; runs against each other paired on (seed, task, state). Published
figures (docs/data/libero-published.json, each with its source) stand in a table of their own.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import polars as pl
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from pave_core.artifacts import ARTIFACT_FILE, open_artifact  # noqa: E402
from pave_core.sim.perturbations import DIMENSIONS  # noqa: E402
from pave_core.sim.tasks import LIBERO_PRO_DIMENSIONS  # noqa: E402
from pave_core.stats import paired_difference, seed_clusters, wilson_interval  # noqa: E402
from stages import evaluate, robustness  # noqa: E402
from stages.common import stage_params  # noqa: E402

from docblocks import add_entry, write_block  # noqa: E402  (scripts/ is on the path when run as a script)

MANIFEST = "manifest.parquet"
PUBLISHED = ROOT / "docs" / "data" / "libero-published.json"
#: The paper's column names for LIBERO's suites (its Table "LIBERO success rate").
SUITE_COLUMNS = {"libero_spatial": "Spatial", "libero_object": "Object", "libero_goal": "Goal", "libero_10": "Long"}


def _episodes(manifest: Path) -> dict[str, dict[str, int]]:
    """task -> init_state_id -> 1 if the episode succeeded."""
    frame = pl.read_parquet(manifest, columns=["task", "init_state_id", "outcome"])
    episodes: dict[str, dict[str, int]] = {}
    for row in frame.sort("task", "init_state_id").iter_rows(named=True):
        episodes.setdefault(row["task"], {})[str(row["init_state_id"])] = int(row["outcome"] == "success")
    return episodes


def _made_here(collection: Path, config_hash: str, actor_hash: str | None) -> bool:
    """Whether ``collection`` is finished and was made by this workspace's params from its actor: a
    copied workspace (a control arm) keeps the original's evaluations until its own stages replace
    them, and those are not the copy's."""
    if actor_hash is None or not (collection / MANIFEST).is_file():
        return False
    made = open_artifact(collection)
    return made.config_hash == config_hash and [r["hash"] for r in made.meta["inputs"]] == [actor_hash]


def snapshot(workspace: Path) -> dict:
    params = yaml.safe_load((workspace / "params.yaml").read_text())
    data = workspace / "data"
    evaluated = stage_params(workspace / "params.yaml", evaluate.READS)[1]
    perturbed = stage_params(workspace / "params.yaml", robustness.READS)[1]
    arms, perturbations = {}, {}
    for arm, round_dir in (("base", data / "r0"), ("round1", data / "r1")):
        actor = round_dir / "actor"
        actor_hash = open_artifact(actor).hash if (actor / ARTIFACT_FILE).is_file() else None
        if not _made_here(round_dir / "eval", evaluated, actor_hash):
            continue
        arms[arm] = _episodes(round_dir / "eval" / MANIFEST)
        dimensions = sorted(p.parent.name for p in (round_dir / "robustness").glob(f"*/{MANIFEST}")
                            if _made_here(p.parent, perturbed, actor_hash))
        if dimensions:
            perturbations[arm] = {d: _episodes(round_dir / "robustness" / d / MANIFEST) for d in dimensions}
    if not arms:
        raise SystemExit(f"{workspace}: no evaluation found (data/r0/eval/{MANIFEST}); run its evaluate_base stage first")
    return {"seed": params["actor"]["seed"], "split": params["evaluate"]["split"],
            "condition": params["evaluate"]["condition"], "guidance": params["evaluate"]["guidance"],
            "arms": arms, "robustness": perturbations}


def _suite(task: str) -> str:
    return task.split(".", 1)[0]


def _rows(entries: dict) -> dict[tuple[str, str, str], dict[int, dict[str, dict[str, int]]]]:
    """(name, arm, split) -> seed -> the arm's episodes."""
    rows: dict[tuple[str, str, str], dict[int, dict]] = {}
    for key, entry in entries.items():
        for arm, episodes in entry["arms"].items():
            rows.setdefault((key.rsplit("@s", 1)[0], arm, entry["split"]), {})[entry["seed"]] = episodes
    return rows


def _flat(by_seed: dict[int, dict[str, dict[str, int]]], keep=lambda task: True) -> dict[tuple, int]:
    return {(seed, task, state): won for seed, tasks in by_seed.items() for task, states in tasks.items()
            if keep(task) for state, won in states.items()}


def _mean_se(episodes: dict[tuple, int]) -> str:
    if not episodes:
        return "—"
    d = paired_difference(episodes, dict.fromkeys(episodes, 0), seed_clusters(episodes))
    return f"{100 * d.mean:.1f} ± {'—' if d.se != d.se else f'{100 * d.se:.1f}'}"


def suite_table(entries: dict) -> str:
    """The paper's LIBERO table: a row per run and arm, a column per suite present, their average."""
    rows = _rows(entries)
    suites = [s for s in SUITE_COLUMNS if any(_suite(t) == s for by_seed in rows.values()
                                               for tasks in by_seed.values() for t in tasks)]
    lines = ["| run, arm (split) | seeds | " + " | ".join(f"{SUITE_COLUMNS[s]} %" for s in suites)
             + " | Avg. % | episodes |", "|---" * (4 + len(suites)) + "|"]
    for (name, arm, split), by_seed in sorted(rows.items()):
        cells = [_mean_se(_flat(by_seed, lambda t, s=s: _suite(t) == s)) for s in suites]
        everything = _flat(by_seed)
        lines.append(f"| {name}, {arm} ({split}) | {', '.join(map(str, sorted(by_seed)))} | " + " | ".join(cells)
                     + f" | {_mean_se(everything)} | {len(everything)} |")
    return "\n".join(lines)


def task_table(entries: dict) -> str:
    """Per task: its episodes pooled over seeds, the success % and its 95% Wilson interval."""
    rows = _rows(entries)
    tasks = sorted({t for by_seed in rows.values() for tasks in by_seed.values() for t in tasks},
                   key=lambda t: (_suite(t), int(t.rsplit(".", 1)[1])))  # libero_object.10 after .9
    lines = ["| task | " + " | ".join(f"{name}, {arm} ({split})" for name, arm, split in sorted(rows)) + " |",
             "|---" * (1 + len(rows)) + "|"]
    for task in tasks:
        cells = []
        for key in sorted(rows):
            won = [w for tasks_ in rows[key].values() for w in tasks_.get(task, {}).values()]
            if not won:
                cells.append("—")
                continue
            low, high = wilson_interval(sum(won), len(won))
            cells.append(f"{100 * sum(won) / len(won):.1f} [{100 * low:.0f}, {100 * high:.0f}] of {len(won)}")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def comparison_table(entries: dict, comparisons: list[tuple[str, str]]) -> str:
    """Each "NAME:ARM" pair of one split, paired on (seed, task, init state)."""
    rows = _rows(entries)
    lines = ["| comparison (split) | pairs | success, points ± s.e. |", "|---|---|---|"]
    for first, second in comparisons:
        (a_name, a_arm), (b_name, b_arm) = first.split(":"), second.split(":")
        for split in sorted({split for name, arm, split in rows if (name, arm) == (a_name, a_arm)}):
            if (b_name, b_arm, split) not in rows:
                continue
            a, b = _flat(rows[a_name, a_arm, split]), _flat(rows[b_name, b_arm, split])
            shared = sorted(set(a) & set(b))
            if not shared:
                continue
            d = paired_difference({k: a[k] for k in shared}, {k: b[k] for k in shared}, seed_clusters(shared))
            se = "—" if d.se != d.se else f"{100 * d.se:.1f}"
            lines.append(f"| {first} − {second} ({split}) | {d.pairs} | {100 * d.mean:+.1f} ± {se} |")
    return "\n".join(lines)


def robustness_table(entries: dict) -> str:
    """The paper's LIBERO-Plus table (its seven dimensions, their average), LIBERO-PRO's beside."""
    by_row: dict[tuple[str, str, str], dict[str, dict[int, dict]]] = {}
    for key, entry in entries.items():
        for arm, dimensions in entry["robustness"].items():
            for dimension, episodes in dimensions.items():
                by_row.setdefault((key.rsplit("@s", 1)[0], arm, entry["split"]), {}) \
                    .setdefault(dimension, {})[entry["seed"]] = episodes
    if not by_row:
        return "_No robustness dimension in these entries._"
    present = {d for dims in by_row.values() for d in dims}
    plus = [d for d in DIMENSIONS if d in present]
    pro = [d for d in LIBERO_PRO_DIMENSIONS if d in present]
    lines = ["| " + " | ".join(["run, arm (split)", *(f"{d} %" for d in plus), "LIBERO-Plus avg. %",
                                *(f"{d} %" for d in pro)]) + " |", "|---" * (2 + len(plus) + len(pro)) + "|"]
    for (name, arm, split), dims in sorted(by_row.items()):
        # the average pools the seven dimensions' episodes, as the paper's Avg. column averages them
        pooled = {(seed, dim, *rest): won for dim in plus if dim in dims
                  for (seed, *rest), won in _flat(dims[dim]).items()}
        cell = lambda d: _mean_se(_flat(dims[d])) if d in dims else "—"  # noqa: E731
        lines.append("| " + " | ".join([f"{name}, {arm} ({split})", *map(cell, plus), _mean_se(pooled),
                                        *map(cell, pro)]) + " |")
    return "\n".join(lines)


def published_table(published: dict) -> str:
    """Figures others reported, each with its source: facts to read ours beside, not ours."""
    lines = ["| method | " + " | ".join(f"{c} %" for c in SUITE_COLUMNS.values()) + " | Avg. % | source |",
             "|---" * (3 + len(SUITE_COLUMNS)) + "|"]
    for row in published["rows"]:
        cells = [row["figures"].get(c, "—") for c in (*SUITE_COLUMNS.values(), "Avg.")]
        lines.append(f"| {row['method']} | " + " | ".join(map(str, cells)) + f" | {row['source']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("snapshot", help="add one workspace's evaluations to a JSON file of entries")
    s.add_argument("--workspace", type=Path, required=True)
    s.add_argument("--name", required=True, help="the run's name; entries of one name and split pool over seeds")
    s.add_argument("--into", type=Path, required=True)
    t = sub.add_parser("table", help="the LIBERO tables of JSON files of entries")
    t.add_argument("--from", dest="sources", type=Path, nargs="+", required=True)
    t.add_argument("--compare", nargs=2, action="append", default=[], metavar=("NAME:ARM", "NAME:ARM"),
                   help="a paired comparison of two runs' arms (base, round1), e.g. pave:round1 unlabelled-bc:round1")
    t.add_argument("--published", type=Path, default=PUBLISHED)
    t.add_argument("--write", type=Path)
    t.add_argument("--block")
    args = parser.parse_args(argv)
    if args.command == "snapshot":
        add_entry(args.into, args.name, snapshot(args.workspace))
        return 0
    entries = {key: entry for source in args.sources for key, entry in json.loads(source.read_text()).items()}
    body = (suite_table(entries) + "\n\nPer task (episodes pooled over seeds; 95% Wilson interval):\n\n"
            + task_table(entries) + "\n\nPer perturbation dimension:\n\n" + robustness_table(entries))
    if args.compare:
        body += "\n\nRuns against each other, paired on (seed, task, init state):\n\n" \
            + comparison_table(entries, [tuple(pair) for pair in args.compare])
    body += ("\n\nPublished figures, not ours (each as its source reports it; read ours beside them, "
             "not as a like-for-like comparison):\n\n" + published_table(json.loads(args.published.read_text())))
    if args.write is None:
        print(body)
        return 0
    if not args.block:
        parser.error("--write needs --block")
    compare = [word for pair in args.compare for word in ("--compare", *pair)]
    published = [] if args.published == PUBLISHED else ["--published", str(args.published)]
    write_block(args.write, args.block, ["python", "scripts/libero.py", "table", "--from", *map(str, args.sources),
                                         *compare, *published, "--write", str(args.write), "--block", args.block], body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
