"""Queue the paper's ablations as DVC experiments and tabulate them (conf/ablations.yaml).

    python scripts/ablations.py queue --set core --seeds 0 1 2      # dvc exp run --queue ... per entry x seed
    dvc queue start -j 1                                            # run them (or: dvc exp run --run-all)
    python scripts/ablations.py tabulate --set core --out ablations.md

`--profile lift` runs every experiment on a profile (conf/profile/NAME.yaml, e.g. Lift only, which
two CPU cores can afford) and prefixes its name with the profile, so both tables can coexist.
`--only NAME...` picks entries of the set; `--setting KEY=VALUE` adds one -S to every experiment
(e.g. `--setting rounds=1 --target evaluate@1`: one evolution round, no robustness suite).
A seed sets every trained part's seed (actor, critic, rollout noise); the held-out manifest is
fixed. `--target evaluate_base` queues only the base-actor stages (the `base` rows). `--tag TAG`
puts TAG in every name (`full-rounds3-s1`), so runs of one ablation under other settings coexist.
The table shows which seeds were found, the mean ± sample standard deviation over them, and each
seed's mean; `--rows rounds` gives one row per evaluated round (0 = base) instead of base and last.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SEED_KEYS = ("actor.seed", "critic.seed", "collect_rollouts.seed")


def load_ablations(name: str, only: list[str] | None = None, path: Path = ROOT / "conf" / "ablations.yaml") -> list[dict]:
    sets = yaml.safe_load(path.read_text())
    if name != "all" and name not in sets:
        raise SystemExit(f"error: {path}: no ablation set {name!r} (known: {', '.join(sets)}, all)")
    entries = [entry for entries in sets.values() for entry in entries] if name == "all" else sets[name]
    if only:
        unknown = sorted(set(only) - {entry["name"] for entry in entries})
        if unknown:
            raise SystemExit(f"error: {path}: set {name!r} has no ablation named {', '.join(unknown)}")
        entries = [entry for entry in entries if entry["name"] in only]
    return entries


def experiment_name(ablation: dict, seed: int, profile: str | None = None, tag: str | None = None) -> str:
    return f"{profile + '-' if profile else ''}{ablation['name']}-{tag + '-' if tag else ''}s{seed}"


def queue_commands(ablations: list[dict], seeds: list[int], targets: list[str],
                   profile: str | None = None, common: list[str] = (), tag: str | None = None) -> list[list[str]]:
    commands = []
    for ablation in ablations:
        for seed in seeds:
            settings = [*([f"profile={profile}"] if profile else []), *common, *ablation["set"],
                        *(f"{key}={seed}" for key in SEED_KEYS)]
            commands.append(["dvc", "exp", "run", "--queue", "-n", experiment_name(ablation, seed, profile, tag),
                             *(arg for s in settings for arg in ("-S", s)), *targets])
    return commands


def experiments(exp_show: list[dict]) -> dict[str, dict]:
    """name -> {"params": params.yaml values, "metrics": metrics file -> values} of every experiment."""
    found = {}
    for baseline in exp_show:
        for group in baseline.get("experiments") or []:
            for rev in group["revs"]:
                data = rev.get("data") or {}
                if rev.get("name") and data:
                    found[rev["name"]] = {
                        "params": data["params"]["params.yaml"]["data"],
                        "metrics": {f: m["data"] for f, m in data.get("metrics", {}).items() if "data" in m}}
    return found


def _rows(ablation: dict, runs: list[dict], kinds: tuple[str, ...]):
    """(label, what the experiment column calls it, the round it reads as a function of an experiment's
    params) of each of one ablation's table rows: base = data/r0, last = data/r<rounds> (named once
    the rounds are known), rounds = one row per round up to the largest `rounds` of its experiments."""
    labels = ablation["rows"]
    for kind in kinds:
        if kind == "rounds":
            for r in range(max((run["params"]["rounds"] for run in runs), default=0) + 1):
                yield labels.get("base" if r == 0 else "last", ablation["name"]), f"round {r}", lambda params, r=r: r
        elif kind == "base" and "base" in labels:
            yield labels["base"], "base", lambda params: 0
        elif kind == "last" and "last" in labels:
            yield labels["last"], None, lambda params: params["rounds"]


def _mean_std(values: list[float]) -> str:
    mean = 100 * statistics.fmean(values)
    std = 100 * statistics.stdev(values) if len(values) > 1 else float("nan")
    return f"{mean:.1f} ± {std:.1f}" if len(values) > 1 else f"{mean:.1f}"


def tabulate(ablations: list[dict], exp_show: list[dict], seeds: list[int], profile: str | None = None,
             kinds: tuple[str, ...] = ("base", "last"), tag: str | None = None) -> str:
    runs = experiments(exp_show)
    tasks = sorted({t for run in runs.values() for m in run["metrics"].values() for t in m.get("success_rate", {})})
    lines = ["| row | experiment | seeds | mean % | mean % per seed | " + " | ".join(f"{t} %" for t in tasks) + " |",
             "|" + "---|" * (5 + len(tasks))]
    for ablation in ablations:
        runs_by_seed = {s: run for s in seeds if (run := runs.get(experiment_name(ablation, s, profile, tag)))}
        for label, shown_as, evaluated_round in _rows(ablation, list(runs_by_seed.values()), kinds):
            by_seed = {s: (run, m) for s, run in runs_by_seed.items()
                       if (m := run["metrics"].get(f"data/r{evaluated_round(run['params'])}/metrics.json"))}
            if shown_as is None:  # "last" differs by experiment (-S rounds=N): show which rounds it was
                rounds = sorted({evaluated_round(run["params"]) for run, _ in by_seed.values()})
                shown_as = f"round{'s' if len(rounds) > 1 else ''} {', '.join(map(str, rounds))}" if rounds else "last"
            if not by_seed:
                lines.append(f"| {label} | {ablation['name']} ({shown_as}) | — | — | — | " + " | ".join("—" for _ in tasks) + " |")
                continue
            found = [m for _, m in by_seed.values()]
            cells = [_mean_std([m["success_rate"][t] for m in found]) if all(t in m["success_rate"] for m in found)
                     else "—" for t in tasks]
            per_seed = " / ".join(f"{100 * m['mean_success_rate']:.1f}" for m in found)
            lines.append(f"| {label} | {ablation['name']} ({shown_as}) | {', '.join(map(str, by_seed))} | "
                         f"{_mean_std([m['mean_success_rate'] for m in found])} | {per_seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("queue", "tabulate"):
        p = sub.add_parser(name)
        p.add_argument("--set", default="core", help="ablation set of conf/ablations.yaml (core, extended, all)")
        p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
        p.add_argument("--profile", help="conf/profile/NAME.yaml under every experiment (e.g. lift)")
        p.add_argument("--only", nargs="+", metavar="NAME", help="only these ablations of the set")
        p.add_argument("--tag", help="a word in every experiment name, for runs under other settings (e.g. rounds3)")
    sub.choices["queue"].add_argument("--target", action="append", default=[],
                                      help="only this dvc stage and its upstream, e.g. evaluate_base")
    sub.choices["queue"].add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                                      help="one more -S for every experiment, e.g. rounds=1")
    sub.choices["queue"].add_argument("--dry-run", action="store_true", help="print the commands only")
    sub.choices["tabulate"].add_argument("--rows", choices=("base", "last", "rounds"), action="append",
                                         help="only these rows (default: base and last; rounds: every round)")
    sub.choices["tabulate"].add_argument("--out", type=Path, help="also write the Markdown table here")
    args = parser.parse_args(argv)
    ablations = load_ablations(args.set, args.only)
    if args.command == "queue":
        for command in queue_commands(ablations, args.seeds, args.target, args.profile, args.setting, args.tag):
            print(" ".join(command))
            if not args.dry_run:
                subprocess.run(command, check=True)
        return 0
    shown = subprocess.run(["dvc", "exp", "show", "--json"], check=True, capture_output=True, text=True).stdout
    table = tabulate(ablations, json.loads(shown), args.seeds, args.profile, tuple(args.rows or ("base", "last")),
                     args.tag)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
