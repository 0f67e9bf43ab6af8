"""Queue the paper's ablations as DVC experiments and tabulate them (conf/ablations.yaml).

    python scripts/ablations.py queue --set core --seeds 0 1 2      # dvc exp run --queue ... per entry x seed
    dvc queue start -j 1                                            # run them (or: dvc exp run --run-all)
    python scripts/ablations.py tabulate --set core --out ablations.md

`--profile lift` runs every experiment on a profile (conf/profile/NAME.yaml, e.g. Lift only, which
two CPU cores can afford) and prefixes its name with the profile, so both tables can coexist.
`--only NAME...` picks entries of the set; `--setting KEY=VALUE` adds one -S to every experiment
(e.g. `--setting rounds=1 --target evaluate@1`: one evolution round, no robustness suite).
A seed sets every trained part's seed (actor, critic, rollout noise); the held-out manifest is
fixed. `--target evaluate_base` queues only the base-actor stages (the `base` rows). The table
shows which seeds were found, the mean ± sample standard deviation over them, and each seed's mean.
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


def experiment_name(ablation: dict, seed: int, profile: str | None = None) -> str:
    return f"{profile + '-' if profile else ''}{ablation['name']}-s{seed}"


def queue_commands(ablations: list[dict], seeds: list[int], targets: list[str],
                   profile: str | None = None, common: list[str] = ()) -> list[list[str]]:
    commands = []
    for ablation in ablations:
        for seed in seeds:
            settings = [*([f"profile={profile}"] if profile else []), *common, *ablation["set"],
                        *(f"{key}={seed}" for key in SEED_KEYS)]
            commands.append(["dvc", "exp", "run", "--queue", "-n", experiment_name(ablation, seed, profile),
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


def _metrics_file(kind: str, params: dict) -> str:
    return "data/r0/metrics.json" if kind == "base" else f"data/r{params['rounds']}/metrics.json"


def _mean_std(values: list[float]) -> str:
    mean = 100 * statistics.fmean(values)
    std = 100 * statistics.stdev(values) if len(values) > 1 else float("nan")
    return f"{mean:.1f} ± {std:.1f}" if len(values) > 1 else f"{mean:.1f}"


def tabulate(ablations: list[dict], exp_show: list[dict], seeds: list[int], profile: str | None = None,
             kinds: tuple[str, ...] = ("base", "last")) -> str:
    runs = experiments(exp_show)
    tasks = sorted({t for run in runs.values() for m in run["metrics"].values() for t in m.get("success_rate", {})})
    lines = ["| row | experiment | seeds | mean % | mean % per seed | " + " | ".join(f"{t} %" for t in tasks) + " |",
             "|" + "---|" * (5 + len(tasks))]
    for ablation in ablations:
        for kind, label in ablation["rows"].items():
            if kind not in kinds:
                continue
            by_seed = {s: (run, m) for s in seeds if (run := runs.get(experiment_name(ablation, s, profile)))
                       and (m := run["metrics"].get(_metrics_file(kind, run["params"])))}
            if not by_seed:
                lines.append(f"| {label} | {ablation['name']} ({kind}) | — | — | — | " + " | ".join("—" for _ in tasks) + " |")
                continue
            found = [m for _, m in by_seed.values()]
            shown_as = kind
            if kind == "last":  # which round "last" was differs by experiment (-S rounds=N): show it
                rounds = sorted({run["params"]["rounds"] for run, _ in by_seed.values()})
                shown_as = f"round{'s' if len(rounds) > 1 else ''} {', '.join(map(str, rounds))}"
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
    sub.choices["queue"].add_argument("--target", action="append", default=[],
                                      help="only this dvc stage and its upstream, e.g. evaluate_base")
    sub.choices["queue"].add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                                      help="one more -S for every experiment, e.g. rounds=1")
    sub.choices["queue"].add_argument("--dry-run", action="store_true", help="print the commands only")
    sub.choices["tabulate"].add_argument("--rows", choices=("base", "last"), action="append",
                                         help="only these rows (default: both)")
    sub.choices["tabulate"].add_argument("--out", type=Path, help="also write the Markdown table here")
    args = parser.parse_args(argv)
    ablations = load_ablations(args.set, args.only)
    if args.command == "queue":
        for command in queue_commands(ablations, args.seeds, args.target, args.profile, args.setting):
            print(" ".join(command))
            if not args.dry_run:
                subprocess.run(command, check=True)
        return 0
    shown = subprocess.run(["dvc", "exp", "show", "--json"], check=True, capture_output=True, text=True).stdout
    table = tabulate(ablations, json.loads(shown), args.seeds, args.profile, tuple(args.rows or ("base", "last")))
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
