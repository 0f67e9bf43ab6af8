"""The choices regime's figures (conf/profile/choices.yaml): what each policy *does*, from the
workspaces that ran it (`scripts/workspace.sh choices DIR ...`).

The right answer is known beforehand there: under "positive" a round's actor should follow the
direct strategy (fast, reliable), under "negative" detour or hasty. Every evaluation episode is
classified (pave_core/sim/behaviour.py), so these tables read the condition by behaviour: per arm,
success within the horizon, mean steps to success and each strategy's share; the base actor's mix
beside the demonstrations' (the base should reproduce it within 15 points); and the labels' quality
(the share of each strategy's rollout chunks labelled positive, the AUC of the chunk advantage
against "this chunk is direct").

    python scripts/choices.py snapshot --workspace data/choices --name oracle-strategy --into docs/data/choices-dev.json
    python scripts/choices.py table --from docs/data/choices-dev.json --write docs/results.md --block choices-dev

A snapshot entry keeps each evaluated episode's (success, length, behaviour) by initial state, so the
table pairs conditions and seeds on the same states: differences carry a standard error clustered by
seed (pave_core/stats.py), or paired by state where one seed ran. Entries of one name and split with different seeds pool into one row.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import polars as pl
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from pave_core.artifacts import open_artifact  # noqa: E402
from pave_core.config import SimParams  # noqa: E402
from pave_core.episodes.mcap_episode import read_episode  # noqa: E402
from pave_core.sim.behaviour import BEHAVIOURS, first_grasp  # noqa: E402
from pave_core.stats import paired_difference, seed_clusters  # noqa: E402
from pave_core.values import episode_rewards, returns_to_go  # noqa: E402

from docblocks import add_entry, write_block  # noqa: E402  (scripts/ is on the path when run as a script)

CONDITIONS = ("positive", "null", "negative")
# diagnostics.json's figures of the labels' quality (pave_core/diagnostics.py), over all rollout
# chunks and over the opening ones (each episode's first, where the strategy is chosen)
LABEL_FIGURES = ("positive_share_by_behaviour", "auc_advantage_in_sample_direct", "auc_advantage_cross_fit_direct",
                 "opening_positive_share_by_behaviour", "auc_opening_advantage_cross_fit_direct",
                 "auc_opening_advantage_cross_fit_hasty",
                 # relabel.demo_label=critic: the demonstrations' chunks the critic ranked, by strategy
                 "demo_positive_share_by_behaviour", "demo_opening_positive_share_by_behaviour")
MANIFEST = "manifest.parquet"


def _episodes(manifest: Path) -> dict[str, list]:
    """init_state_id -> [success, length, behaviour] of one evaluation (one task: the profile's Lift)."""
    frame = pl.read_parquet(manifest, columns=["task", "init_state_id", "outcome", "length", "behaviour"])
    if frame["task"].n_unique() != 1:
        raise SystemExit(f"{manifest}: the choices tables read one task, found {frame['task'].unique().to_list()}")
    return {str(row["init_state_id"]): [int(row["outcome"] == "success"), row["length"], row["behaviour"]]
            for row in frame.iter_rows(named=True)}


def _mix(manifest: Path, column: str, horizon: int) -> dict[str, dict[str, float]]:
    """Each value of ``column`` (strategy or behaviour): its share of the episodes, its success and
    its mean return from the first step under the paper's reward (eq. 13: -1 a step, a failure a
    further -``horizon``), the order the critic is asked to find."""
    frame = pl.read_parquet(manifest, columns=[column, "outcome", "length"]).with_columns(
        won=pl.col("outcome") == "success")
    frame = frame.with_columns(G=pl.struct("length", "won").map_elements(
        lambda row: float(returns_to_go(episode_rewards(row["length"], row["won"], horizon))[0]), return_dtype=pl.Float64))
    return {row[column]: {"share": round(row["n"] / frame.height, 4), "success": round(row["success"], 4),
                          "return": round(row["G"], 1)}
            for row in frame.group_by(column).agg(n=pl.len(), success=pl.col("won").mean(), G=pl.col("G").mean())
            .sort(column).iter_rows(named=True)}


def _grasps(collection: Path, column: str) -> dict[str, list[list[float]]]:
    """"<strategy or behaviour> <outcome>" -> each episode's first grasp: [lateral miss, height above
    the object's start], mm (an episode that never closed the gripper is left out)."""
    grasps: dict[str, list[list[float]]] = {}
    for row in pl.read_parquet(collection / MANIFEST, columns=[column, "outcome", "file"]).iter_rows(named=True):
        episode = read_episode(collection / row["file"])
        grasp = first_grasp(episode.proprio[:, :3], episode.object_pos, episode.actions)
        if grasp is not None:
            grasps.setdefault(f"{row[column]} {row['outcome']}", []).append(
                [round(1000 * grasp.lateral, 1), round(1000 * grasp.height, 1)])
    return dict(sorted(grasps.items()))


def snapshot(workspace: Path) -> dict:
    params = yaml.safe_load((workspace / "params.yaml").read_text())
    data = workspace / "data"
    evaluate = params["evaluate"]
    # round 1 under evaluate's condition, and under the others where the conditions stage ran on
    # this round's actor (a control such as unlabelled BC is evaluated under null alone)
    evaluation = open_artifact(data / "r1" / "eval")
    arms = {evaluate["condition"]: _episodes(evaluation.path / MANIFEST)}
    # the base actor's evaluation, where it ran under this condition and guidance (a workspace that
    # re-ran only round 1's evaluation with other settings keeps the base's from before)
    base = json.loads((data / "r0" / "metrics.json").read_text())
    if (base["condition"], base["guidance"]) == (evaluate["condition"], evaluate["guidance"]):
        arms = {"base": _episodes(data / "r0" / "eval" / MANIFEST), **arms}
    summary = data / "r1" / "conditions.json"
    ran_alike = summary.is_file() and json.loads(summary.read_text()).get("guidance") == evaluate["guidance"]
    for condition in CONDITIONS:  # only a conditions run of this actor under the evaluation's guidance
        collection = data / "r1" / "conditions" / condition
        if ran_alike and (collection / MANIFEST).is_file() and \
                open_artifact(collection).meta["inputs"][0]["hash"] == evaluation.meta["inputs"][0]["hash"]:
            arms[condition] = _episodes(collection / MANIFEST)
    diagnostics = json.loads((data / "r1" / "diagnostics.json").read_text())
    task = params["sim"]["tasks"][0]
    horizon = SimParams(**params["sim"]).task_horizon(task)
    measured = diagnostics["tasks"][task]
    return {"seed": params["actor"]["seed"], "split": evaluate["split"], "guidance": evaluate["guidance"],
            "relabel": {k: params["relabel"][k] for k in ("mode", "demo_label")}, "task": task,
            "demos": _mix(data / "demo" / MANIFEST, "strategy", horizon),
            "rollouts": _mix(data / "r1" / "rollouts" / MANIFEST, "behaviour", horizon),
            "labels": {key: measured.get(key) for key in LABEL_FIGURES},
            "grasps": {"demos": _grasps(data / "demo", "strategy"),
                       "rollouts": _grasps(data / "r1" / "rollouts", "behaviour")},
            "arms": arms}


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f}"


def _grouped(entries: dict) -> dict[tuple[str, str, float], dict[int, dict]]:
    """(name, split, guidance) -> seed -> entry."""
    groups: dict[tuple[str, str, float], dict[int, dict]] = {}
    for key, entry in entries.items():
        name = key.rsplit("@s", 1)[0]
        groups.setdefault((name, entry["split"], entry["guidance"]), {})[entry["seed"]] = entry
    return groups


def _pooled(by_seed: dict[int, dict], arm: str) -> dict[tuple[int, str], list]:
    return {(seed, state): episode for seed, entry in by_seed.items() for state, episode in entry["arms"][arm].items()}


def _difference(a: dict, b: dict, value) -> str:
    d = paired_difference({k: value(v) for k, v in a.items()}, {k: value(v) for k, v in b.items()}, seed_clusters(a))
    se = "—" if d.se != d.se else f"{100 * d.se:.1f}"
    return f"{100 * d.mean:+.1f} ± {se}"


def behaviour_table(entries: dict) -> str:
    lines = ["| run (split, w) | seeds | arm | episodes | success % | mean steps to success | "
             + " | ".join(f"{b} %" for b in BEHAVIOURS) + " | success % / direct % per seed |",
             "|---" * (7 + len(BEHAVIOURS)) + "|"]
    for (name, split, guidance), by_seed in sorted(_grouped(entries).items()):
        seeds = ", ".join(map(str, sorted(by_seed)))
        demos = [e["demos"] for e in by_seed.values()][0]
        lines.append(f"| {name} ({split}, {guidance:g}) | {seeds} | demonstrations (by strategy) | — | "
                     f"{_pct(sum(v['share'] * v['success'] for v in demos.values()))} | — | "
                     + " | ".join(_pct(demos.get(b, {}).get("share", 0.0)) for b in BEHAVIOURS) + " | |")
        rollouts = [e["rollouts"] for e in by_seed.values()]
        lines.append(f"| | | base actor's round-1 rollouts (evolution states) | — | "
                     f"{_pct(sum(sum(v['share'] * v['success'] for v in r.values()) for r in rollouts) / len(rollouts))}"
                     " | — | " + " | ".join(_pct(sum(r.get(b, {}).get("share", 0.0) for r in rollouts) / len(rollouts))
                                          for b in BEHAVIOURS) + " | |")
        arms = [arm for arm in ("base", *CONDITIONS) if all(arm in entry["arms"] for entry in by_seed.values())]
        for arm in arms:
            episodes = list(_pooled(by_seed, arm).values())
            won = [length for success, length, _ in episodes if success]
            label = "base actor" if arm == "base" else f"round 1, {arm}"
            lines.append(f"| | | {label} | {len(episodes)} | {_pct(sum(e[0] for e in episodes) / len(episodes))} | "
                         f"{sum(won) / len(won):.1f} | " if won else f"| | | {label} | {len(episodes)} | 0.0 | — | ")
            per_seed = " / ".join(
                f"{_pct(sum(e[0] for e in entry['arms'][arm].values()) / len(entry['arms'][arm]))}, "
                f"{_pct(sum(e[2] == 'direct' for e in entry['arms'][arm].values()) / len(entry['arms'][arm]))}"
                for _, entry in sorted(by_seed.items()))
            lines[-1] += " | ".join(_pct(sum(e[2] == b for e in episodes) / len(episodes)) for b in BEHAVIOURS) \
                + f" | {per_seed} |"
        for a, b in (("positive", "negative"), (next((a for a in arms if a != "base"), None), "base")):
            if a not in arms or b not in arms:
                continue
            first, second = _pooled(by_seed, a), _pooled(by_seed, b)
            error = "s.e. clustered by seed" if len(by_seed) > 1 else "paired by state"
            lines.append(f"| | | {a} − {'base actor' if b == 'base' else b} ({error}) | {len(first)} | "
                         f"{_difference(first, second, lambda e: e[0])} | — | "
                         f"{_difference(first, second, lambda e: e[2] == 'direct')} | | | | |")
    return "\n".join(lines)


def comparison_table(entries: dict, comparisons: list[tuple[str, str]]) -> str:
    """Each "NAME:ARM" pair of runs of one split, paired on (seed, state): the success difference,
    the direct share's and the steps to success over the states where both succeeded."""
    groups = {(name, split): by_seed for (name, split, _), by_seed in _grouped(entries).items()}
    lines = ["| comparison (split) | pairs | success, points ± s.e. | direct share, points ± s.e. | "
             "steps to success where both succeed: pairs, difference ± s.e. |", "|---|---|---|---|---|"]
    for first, second in comparisons:
        (a_name, a_arm), (b_name, b_arm) = first.split(":"), second.split(":")
        for split in sorted({split for name, split in groups if name == a_name}):
            if (b_name, split) not in groups:
                continue
            a, b = _pooled(groups[a_name, split], a_arm), _pooled(groups[b_name, split], b_arm)
            shared = set(a) & set(b)
            a, b = {k: a[k] for k in shared}, {k: b[k] for k in shared}
            both = {k for k in shared if a[k][0] and b[k][0]}
            steps = paired_difference({k: a[k][1] for k in both}, {k: b[k][1] for k in both}, seed_clusters(both)) \
                if both else None
            steps_cell = "—" if steps is None else \
                f"{steps.pairs}, {steps.mean:+.1f} ± {'—' if steps.se != steps.se else f'{steps.se:.1f}'}"
            lines.append(f"| {first} − {second} ({split}) | {len(shared)} | {_difference(a, b, lambda e: e[0])} | "
                         f"{_difference(a, b, lambda e: e[2] == 'direct')} | {steps_cell} |")
    return "\n".join(lines)


def labels_table(entries: dict) -> str:
    lines = ["| run | seed | relabel | demos | round-1 rollouts, direct / detour / hasty / other: % of episodes "
             "(% successful; mean return, eq. 13) | rollout chunks labelled positive, direct / detour / hasty / other | "
             "AUC of A vs direct, in-sample / cross-fitted | opening chunks labelled positive, direct / detour / "
             "hasty / other | opening AUC of A (cross-fitted) vs direct / vs hasty | demonstration chunks ranked "
             "positive (relabel.demo_label=critic), direct / detour / hasty / other: all; opening |", "|---" * 10 + "|"]
    fmt = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731

    def shares(by_behaviour: dict | None) -> str:
        by_behaviour = by_behaviour or {}
        return " / ".join("—" if b not in by_behaviour else
                          f"{_pct(by_behaviour[b]['positive_share'])}% of {by_behaviour[b]['chunks']}" for b in BEHAVIOURS)

    for key, entry in sorted(entries.items()):
        auc = entry["labels"]
        rollouts = " / ".join("—" if b not in entry["rollouts"] else
                              f"{_pct(entry['rollouts'][b]['share'])} ({_pct(entry['rollouts'][b]['success'])}"
                              f"; {entry['rollouts'][b].get('return', '—')})" for b in BEHAVIOURS)
        lines.append(f"| {key} | {entry['seed']} | {entry['relabel']['mode']} | {entry['relabel']['demo_label'] or 'mode'} "
                     f"| {rollouts} | {shares(auc['positive_share_by_behaviour'])} | "
                     f"{fmt(auc['auc_advantage_in_sample_direct'])} / {fmt(auc['auc_advantage_cross_fit_direct'])} | "
                     f"{shares(auc.get('opening_positive_share_by_behaviour'))} | "
                     f"{fmt(auc.get('auc_opening_advantage_cross_fit_direct'))} / "
                     f"{fmt(auc.get('auc_opening_advantage_cross_fit_hasty'))} | "
                     + ("—" if auc.get("demo_positive_share_by_behaviour") is None else
                        f"{shares(auc['demo_positive_share_by_behaviour'])}; "
                        f"{shares(auc.get('demo_opening_positive_share_by_behaviour'))}") + " |")
    return "\n".join(lines)


def grasps_table(entries: dict) -> str:
    """Where the first grasp landed, by the demonstrations' strategy and the base actor's rollouts'
    behaviour and outcome: one group of rows per distinct set of base rollouts (the runs of one seed
    that share every stage before relabel@1 show theirs once, under the first entry's name)."""
    lines = ["| seed (entry) | episodes | strategy or behaviour, outcome | n | lateral miss, mm: median (90th pct.) | "
             "height above the object's start, mm: median |", "|---|---|---|---|---|---|"]
    by_data = {}
    for key, entry in sorted(entries.items(), key=lambda item: (item[1]["seed"], item[0])):
        if "grasps" in entry:
            by_data.setdefault(json.dumps(entry["grasps"], sort_keys=True), (entry["seed"], key, entry["grasps"]))
    shared_demos = len({json.dumps(grasps["demos"]) for _, _, grasps in by_data.values()}) == 1
    for i, (seed, key, grasps) in enumerate(by_data.values()):
        sources = [("rollouts", "base actor's round-1 rollouts")]
        if not shared_demos or i == 0:
            sources.insert(0, ("demos", "demonstrations" + (" (every seed's)" if shared_demos else "")))
        for source, label in sources:
            for group, values in grasps[source].items():
                lateral, height = np.array(values).T
                lines.append(f"| {seed} ({key}) | {label} | {group} | {len(values)} | "
                             f"{np.median(lateral):.0f} ({np.percentile(lateral, 90):.0f}) | {np.median(height):.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("snapshot", help="add one workspace's round 1 to a JSON file of entries")
    s.add_argument("--workspace", type=Path, required=True)
    s.add_argument("--name", required=True, help="the arm's name; entries of one name and split pool over seeds")
    s.add_argument("--into", type=Path, required=True)
    t = sub.add_parser("table", help="the behaviour and label tables of JSON files of entries")
    t.add_argument("--from", dest="sources", type=Path, nargs="+", required=True)
    t.add_argument("--compare", nargs=2, action="append", default=[], metavar=("NAME:ARM", "NAME:ARM"),
                   help="a paired comparison of two runs' arms (base, positive, null, negative), e.g. "
                        "full:positive unlabelled-bc:null")
    t.add_argument("--write", type=Path)
    t.add_argument("--block")
    args = parser.parse_args(argv)
    if args.command == "snapshot":
        add_entry(args.into, args.name, snapshot(args.workspace))
        return 0
    entries = {key: entry for source in args.sources for key, entry in json.loads(source.read_text()).items()}
    body = behaviour_table(entries) + "\n\nLabels of round 1 (rollout chunks the critic or the oracle ranked):\n\n" \
        + labels_table(entries)
    if any("grasps" in entry for entry in entries.values()):
        body += "\n\nWhere the first grasp landed (the hand when the gripper first closed):\n\n" + grasps_table(entries)
    if args.compare:
        body += "\n\nRuns against each other, paired on (seed, state):\n\n" \
            + comparison_table(entries, [tuple(pair) for pair in args.compare])
    if args.write is None:
        print(body)
        return 0
    if not args.block:
        parser.error("--write needs --block")
    compare = [word for pair in args.compare for word in ("--compare", *pair)]
    write_block(args.write, args.block, ["python", "scripts/choices.py", "table", "--from", *map(str, args.sources),
                                         *compare, "--write", str(args.write), "--block", args.block], body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
