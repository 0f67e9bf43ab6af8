"""Queue the paper's ablations and controls as DVC experiments, snapshot them, tabulate them
(conf/ablations.yaml).

    python scripts/ablations.py queue --set core --seeds 0 1 2      # dvc exp run --queue ... per entry x seed
    python scripts/ablations.py drain -j 2                          # run them, two at a time
    python scripts/ablations.py tabulate --set core                 # from `dvc exp show --json`
    python scripts/ablations.py snapshot --set core --out docs/data/core.json   # what a table is made from
    python scripts/ablations.py tabulate --set core --from docs/data/core.json --write docs/results.md --block core

`--profile lift` runs every experiment on a profile (conf/profile/NAME.yaml) and prefixes its name.
`--only NAME...` picks entries of the set; `--setting KEY=VALUE` adds one -S to every experiment
(e.g. `--setting rounds=1 --target evaluate@1`: one evolution round, no robustness suite).
`--split dev` tunes: every experiment evaluates on the dev states (`-S evaluate.split=dev`) and is
named `NAME-dev-sN`; held-out rows come only from experiments queued without it (Appendix A).
A seed sets every trained part's seed (actor, critic, rollout noise); the frozen parts
(model.init_seed), the demonstrations and the evaluation states are shared by all seeds.
`--tag TAG` puts TAG in every name (`full-rounds3-s1`), so runs under other settings coexist.
`drain -j N` is `dvc queue start -j N` that lasts: DVC's workers can exit with tasks still queued
(treeverse/dvc#10562), so it polls `dvc queue status`, starts workers while fewer than N tasks run,
prints each change and returns when nothing is queued or running (non-zero if a task failed).

Tables: a row's mean is over seeds (± their sample standard deviation) with each seed's mean;
per task, the success pooled over seeds with its 95% Wilson interval. `--against NAME` adds the
paired difference to experiment NAME's row of the same round (`base`: the row's own base actor;
`untagged`: the same ablation queued without `--tag`, e.g. `--tag x8` against the default horizon;
`--against-tag TAG` instead: the same ablation queued with `--tag TAG`), over the same (seed, task,
state) episodes, with its standard error clustered by seed. `--rows rounds` gives one row per
evaluated round (0 = base), `conditions` the Table 8 rows (positive, null, negative on the same
states), `diagnostics` the label diagnostics per round and task.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from pave_core.stats import paired_difference, wilson_interval  # noqa: E402

from docblocks import write_block  # noqa: E402  (scripts/ is on the path when run as a script)

SEED_KEYS = ("actor.seed", "critic.seed", "collect_rollouts.seed")
# files of an experiment's commit that paired statistics read (not `dvc exp show` metrics: one
# value per episode would make one column per episode there)
OUTCOME_FILES = ("outcomes.json", "condition_outcomes.json")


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


def split_tag(split: str, tag: str | None) -> str | None:
    """Tuning runs on dev carry "dev" in their names, so no table mistakes them for held-out rows;
    an empty tag ('') is no tag."""
    return (tag or None) if split == "heldout" else "-".join(filter(None, ["dev", tag]))


def queue_commands(ablations: list[dict], seeds: list[int], targets: list[str], profile: str | None = None,
                   common: list[str] = (), tag: str | None = None, split: str = "heldout") -> list[list[str]]:
    commands = []
    for ablation in ablations:
        for seed in seeds:
            settings = [*([f"profile={profile}"] if profile else []), *common, *ablation["set"],
                        *([f"evaluate.split={split}"] if split != "heldout" else []),
                        *(f"{key}={seed}" for key in SEED_KEYS)]
            name = experiment_name(ablation, seed, profile, split_tag(split, tag))
            commands.append(["dvc", "exp", "run", "--queue", "-n", name,
                             *(arg for s in settings for arg in ("-S", s)), *targets])
    return commands


def experiments(exp_show: list[dict]) -> dict[str, dict]:
    """name -> {"rev", "params": params.yaml values, "metrics": metrics file -> values} of every experiment
    that finished. A name queued again after a failed run (on this commit or an older one) is the newest
    finished run of that name; a failed run's metrics are whatever its workspace held, never read."""
    found, stamps = {}, {}
    for baseline in exp_show:
        for group in baseline.get("experiments") or []:
            for rev in group["revs"]:
                data = rev.get("data") or {}
                name = rev.get("name")
                if not name or not data or rev.get("error"):
                    continue
                stamp = data.get("timestamp") or ""
                if name in found and stamps[name] >= stamp:
                    continue
                stamps[name] = stamp
                found[name] = {
                    "rev": rev.get("rev"), "params": data["params"]["params.yaml"]["data"],
                    "metrics": {f: m["data"] for f, m in data.get("metrics", {}).items() if "data" in m}}
    return found


def with_outcomes(runs: dict[str, dict], names: list[str]) -> dict[str, dict]:
    """The named runs with every per-episode outcome file of their commits (read with git)."""
    out = {}
    for name in names:
        run = runs[name]
        outcomes = {}
        for r in range(run["params"]["rounds"] + 1):
            for file in OUTCOME_FILES:
                path = f"data/r{r}/{file}"
                shown = subprocess.run(["git", "show", f"{run['rev']}:{path}"], capture_output=True, text=True)
                if shown.returncode == 0:
                    outcomes[path] = json.loads(shown.stdout)
        out[name] = {"params": run["params"], "metrics": run["metrics"], "outcomes": outcomes}
    return out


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
    return f"{mean:.1f} ± {100 * statistics.stdev(values):.1f}" if len(values) > 1 else f"{mean:.1f}"


def _pooled_wilson(found: list[dict], task: str) -> str:
    """Success on ``task`` pooled over seeds, with its 95% Wilson interval."""
    if not all(task in m["success_rate"] for m in found):
        return "—"
    n = sum(m["episodes"][task] for m in found)
    k = sum(round(m["success_rate"][task] * m["episodes"][task]) for m in found)
    low, high = wilson_interval(k, n)
    return f"{100 * k / n:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def _keyed(outcomes: dict[str, dict[str, int]], seed: int) -> dict[tuple, int]:
    return {(seed, task, state): success for task, states in outcomes.items() for state, success in states.items()}


def _difference(pairs: list[tuple[int, dict, dict]]) -> str:
    """'+d ± se (z SE)' in points over the (seed, outcomes a, outcomes b) pairs, clustered by seed."""
    if not pairs:
        return "—"
    a = {k: v for seed, outcomes, _ in pairs for k, v in _keyed(outcomes, seed).items()}
    b = {k: v for seed, _, outcomes in pairs for k, v in _keyed(outcomes, seed).items()}
    d = paired_difference(a, b, {k: k[0] for k in a})
    if d.clusters < 2:  # no seed-to-seed variation to cluster by: the states-paired error, said so
        d = paired_difference(a, b)
        return f"{100 * d.mean:+.1f} ± {100 * d.se:.1f} (1 seed: states paired, not clustered)"
    return f"{100 * d.mean:+.1f} ± {100 * d.se:.1f}" + (f" ({d.z:.1f} SE)" if math.isfinite(d.z) else "")


def _header(tasks: list[str], against: str | None, untagged: str | None) -> list[str]:
    columns = ["row", "experiment", "seeds", "mean % ± sd", "mean % per seed", *(f"{t} % [95% CI]" for t in tasks)]
    if against:
        control = against if against != "untagged" else \
            "the same without --tag" if untagged in (None, "dev") else f"the same as {untagged}"
        columns.append(f"vs {control}: points ± s.e. (seed-clustered)")
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


def _variants(ablations: list[dict], tags: Sequence[str | None]):
    """(ablation, tag, what the experiment column calls it) of every ablation under every tag."""
    for ablation in ablations:
        for tag in tags:
            yield ablation, tag, f"{ablation['name']}-{tag}" if tag else ablation["name"]


def tabulate(ablations: list[dict], runs: dict[str, dict], seeds: list[int], profile: str | None = None,
             kinds: tuple[str, ...] = ("base", "last"), tags: Sequence[str | None] = (None,),
             against: str | None = None, untagged: str | None = None) -> str:
    """Success rows of each ablation under each tag (``runs``: experiment name -> params, metrics
    and, for ``against``, outcomes). ``against="untagged"`` pairs each row with the same ablation
    under the ``untagged`` tag (the split's own: None on held-out, "dev" on dev)."""
    tasks = sorted({t for run in runs.values() for f, m in run["metrics"].items() if f.endswith("/metrics.json")
                    for t in m.get("success_rate", {})})
    lines = _header(tasks, against, untagged)
    for ablation, tag, name in _variants(ablations, tags):
        runs_by_seed = {s: run for s in seeds if (run := runs.get(experiment_name(ablation, s, profile, tag)))}
        control_name, control_tag = (ablation["name"], untagged) if against == "untagged" else (against, tag)
        control = {s: run for s in seeds if against and against != "base"
                   and (run := runs.get(experiment_name({"name": control_name}, s, profile, control_tag)))}
        for label, shown_as, evaluated_round in _rows(ablation, list(runs_by_seed.values()), kinds):
            by_seed = {s: (run, m) for s, run in runs_by_seed.items()
                       if (m := run["metrics"].get(f"data/r{evaluated_round(run['params'])}/metrics.json"))}
            if shown_as is None:  # "last" differs by experiment (-S rounds=N): show which rounds it was
                rounds = sorted({evaluated_round(run["params"]) for run, _ in by_seed.values()})
                shown_as = f"round{'s' if len(rounds) > 1 else ''} {', '.join(map(str, rounds))}" if rounds else "last"
            cells = [f"{label}", f"{name} ({shown_as})"]
            if not by_seed:
                lines.append("| " + " | ".join(cells + ["—"] * (3 + len(tasks) + bool(against))) + " |")
                continue
            found = [m for _, m in by_seed.values()]
            cells += [", ".join(map(str, by_seed)), _mean_std([m["mean_success_rate"] for m in found]),
                      " / ".join(f"{100 * m['mean_success_rate']:.1f}" for m in found),
                      *(_pooled_wilson(found, t) for t in tasks)]
            own_control = ((control_name, control_tag) == (ablation["name"], tag) or against == "base"
                           and all(evaluated_round(run["params"]) == 0 for run, _ in by_seed.values()))
            if against and own_control:
                cells.append("reference")
            elif against:
                cells.append(_difference(_pairs(by_seed, control, evaluated_round, against)))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pairs(by_seed: dict, control: dict, evaluated_round, against: str) -> list[tuple[int, dict, dict]]:
    """Per seed, the row's episode outcomes and the control's at the same round (``base``: round 0
    of the same experiment)."""
    pairs = []
    for seed, (run, _) in by_seed.items():
        r = evaluated_round(run["params"])
        mine = run["outcomes"].get(f"data/r{r}/outcomes.json")
        other_run = run if against == "base" else control.get(seed)
        other_round = 0 if against == "base" else (evaluated_round(other_run["params"]) if other_run else None)
        theirs = other_run["outcomes"].get(f"data/r{other_round}/outcomes.json") if other_run else None
        if mine is not None and theirs is not None:
            pairs.append((seed, mine, theirs))
    return pairs


def tabulate_conditions(ablations: list[dict], runs: dict[str, dict], seeds: list[int], profile: str | None = None,
                        tags: Sequence[str | None] = (None,)) -> str:
    """Table 8 rows: each evaluated round's actor under positive, null and negative on the same states,
    means over seeds and the paired differences clustered by seed."""
    lines = ["| experiment | round | seeds | positive % | null % | negative % | positive − null | positive − negative |",
             "|---|---|---|---|---|---|---|---|"]
    for ablation, tag, name in _variants(ablations, tags):
        runs_by_seed = {s: run for s in seeds if (run := runs.get(experiment_name(ablation, s, profile, tag)))}
        rounds = sorted({int(f.split("/")[1][1:]) for run in runs_by_seed.values() for f in run["metrics"]
                         if f.endswith("/conditions.json")})
        for r in rounds:
            by_seed = {s: run for s, run in runs_by_seed.items() if f"data/r{r}/conditions.json" in run["metrics"]}
            means = {c: _mean_std([run["metrics"][f"data/r{r}/conditions.json"]["conditions"][c]["mean_success_rate"]
                                   for run in by_seed.values()]) for c in ("positive", "null", "negative")}
            outcomes = {s: run["outcomes"].get(f"data/r{r}/condition_outcomes.json") for s, run in by_seed.items()}
            contrast = lambda other: _difference([(s, o["positive"], o[other]) for s, o in outcomes.items() if o])  # noqa: E731
            lines.append(f"| {name} | {r} | {', '.join(map(str, by_seed))} | {means['positive']} | "
                         f"{means['null']} | {means['negative']} | {contrast('null')} | {contrast('negative')} |")
    return "\n".join(lines)


def _mean_of(values: list[float | None]) -> str:
    present = [v for v in values if v is not None]
    return "—" if not present else (f"{statistics.fmean(present):.2f}" if len(present) == len(values)
                                    else f"{statistics.fmean(present):.2f} ({len(present)} seeds)")


def tabulate_diagnostics(ablations: list[dict], runs: dict[str, dict], seeds: list[int], profile: str | None = None,
                         tags: Sequence[str | None] = (None,)) -> str:
    """Label diagnostics per round and task, means over seeds (data/r<R>/diagnostics.json)."""
    lines = ["| experiment | round | task | seeds | successful pooled episodes | starts with both outcomes | "
             "AUC A in-sample | AUC A cross-fit | AUC A within start (cross-fit) | AUC V(s0) cross-fit | "
             "AUC positive label |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for ablation, tag, name in _variants(ablations, tags):
        runs_by_seed = {s: run for s in seeds if (run := runs.get(experiment_name(ablation, s, profile, tag)))}
        files = sorted({f for run in runs_by_seed.values() for f in run["metrics"] if f.endswith("/diagnostics.json")})
        for file in files:
            found = {s: run["metrics"][file]["tasks"] for s, run in runs_by_seed.items() if file in run["metrics"]}
            for task in sorted({t for tasks in found.values() for t in tasks}):
                rows = [tasks[task] for tasks in found.values() if task in tasks]
                episodes = " / ".join(f"{d['successes']}/{d['episodes']}" for d in rows)
                # diagnostics written before starts were counted have none: "—"
                starts = " / ".join(f"{d['starts_with_both_outcomes']}/{d['starts']}" if "starts" in d else "—"
                                    for d in rows)
                lines.append(f"| {name} | {file.split('/')[1][1:]} | {task} | {', '.join(map(str, found))} | "
                             f"{episodes} | {starts} | " + " | ".join(_mean_of([d.get(k) for d in rows]) for k in (
                                 "auc_advantage_in_sample", "auc_advantage_cross_fit",
                                 "auc_advantage_cross_fit_within_start", "auc_value_s0_cross_fit",
                                 "auc_positive_label")) + " |")
    return "\n".join(lines)


def _exp_show(commits: int) -> dict[str, dict]:
    """The experiments of the last ``commits`` commits (`dvc exp show -n`; -A walks every commit, minutes)."""
    shown = subprocess.run(["dvc", "exp", "show", "--json", "-n", str(commits)], check=True, capture_output=True,
                           text=True).stdout
    return experiments(json.loads(shown))


def queue_state(status_text: str) -> dict[str, list[str]]:
    """`dvc queue status`'s tasks by status (Queued, Running, Success, Failed), each a list of names
    (the task id where it has none), read by the columns of its header."""
    state: dict[str, list[str]] = {}
    lines = status_text.splitlines()
    header = next((line for line in lines if line.split()[:2] == ["Task", "Name"]), None)
    if header is None:
        return state
    name_at, created_at = header.index("Name"), header.index("Created")
    for line in lines[lines.index(header) + 1:]:
        words = line.split()
        if words and words[-1] in ("Queued", "Running", "Success", "Failed"):
            state.setdefault(words[-1], []).append(line[name_at:created_at].strip() or words[0])
    return state


def _dvc_queue_status() -> str:
    return subprocess.run(["dvc", "queue", "status"], check=True, capture_output=True, text=True).stdout


def _dvc_queue_start(workers: int) -> None:
    """Workers 1..``workers`` alive (`dvc queue start -j N` spawns only the missing ones). Not through
    a pipe: the workers inherit it and keep it open, so reading it to the end would wait for them."""
    subprocess.run(["dvc", "queue", "start", "-j", str(workers)], check=True, stdout=subprocess.DEVNULL)


def drain(jobs: int, poll_s: float = 60.0, status=_dvc_queue_status, start=_dvc_queue_start, sleep=time.sleep,
          say=lambda line: print(line, flush=True)) -> int:
    """Run the queue until nothing is queued or running, ``jobs`` tasks at a time; 1 if a task that
    was queued or running when it began failed. A start is followed by a full poll before the next
    count, so a worker that has not yet picked its task up is not doubled."""
    watched: set[str] = set()  # the tasks this drain saw queued or running: the failures it answers for
    shown = None
    while True:
        state = queue_state(status())
        queued, running = state.get("Queued", []), state.get("Running", [])
        watched |= set(queued) | set(running)
        line = f"{len(running)} running ({', '.join(running) or '-'}), {len(queued)} queued"
        if line != shown:
            say(f"[{time.strftime('%H:%M:%S')}] {line}")
            shown = line
        if not queued and not running:
            failed = sorted(watched & set(state.get("Failed", [])))
            if failed:
                say(f"failed: {', '.join(failed)} (dvc queue logs NAME)")
            return 1 if failed else 0
        if queued and len(running) < jobs:
            start(jobs)  # DVC spawns whichever of workers 1..jobs is not alive
        sleep(poll_s)


def merged_snapshots(paths: list[Path]) -> dict[str, dict]:
    """The experiments of several snapshots (made on different commits or machines) as one table's
    source; a name that two of them record differently is refused."""
    runs: dict[str, dict] = {}
    for path in paths:
        for name, record in json.loads(path.read_text())["experiments"].items():
            if runs.get(name, record) != record:
                raise SystemExit(f"{path}: experiment {name} differs from the one of that name in an earlier --from")
            runs[name] = record
    return runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("queue", "snapshot", "tabulate"):
        p = sub.add_parser(name)
        p.add_argument("--set", default="core", help="ablation set of conf/ablations.yaml (core, controls, extended, all)")
        p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
        p.add_argument("--profile", help="conf/profile/NAME.yaml under every experiment (e.g. lift)")
        p.add_argument("--only", nargs="+", metavar="NAME", help="only these ablations of the set")
        p.add_argument("--tag", nargs="+" if name != "queue" else None,
                       help="a word in every experiment name, for runs under other settings (e.g. rounds3); "
                            "snapshot and tabulate take several ('' for the runs queued without one)")
        p.add_argument("--split", choices=("heldout", "dev"), default="heldout",
                       help="dev: tuning runs, evaluated on the dev states and named NAME-dev-sN")
        if name != "queue":
            p.add_argument("--commits", type=int, default=1,
                           help="read the experiments queued on the last N commits (1: the checked-out one)")
    drainer = sub.add_parser("drain", help="run the queued experiments to the end, -j at a time")
    drainer.add_argument("-j", "--jobs", type=int, default=2, help="tasks at a time (2 on a 2-core machine)")
    drainer.add_argument("--poll", type=float, default=60.0, help="seconds between looks at the queue")
    queue, snapshot, table = (sub.choices[n] for n in ("queue", "snapshot", "tabulate"))
    queue.add_argument("--target", action="append", default=[],
                       help="only this dvc stage and its upstream, e.g. evaluate_base")
    queue.add_argument("--setting", action="append", default=[], metavar="KEY=VALUE",
                       help="one more -S for every experiment, e.g. rounds=1")
    queue.add_argument("--dry-run", action="store_true", help="print the commands only")
    snapshot.add_argument("--out", type=Path, required=True, help="JSON with the experiments' params, metrics, outcomes")
    table.add_argument("--rows", choices=("base", "last", "rounds", "conditions", "diagnostics"), action="append",
                       help="only these rows (default: base and last; rounds: every round)")
    table.add_argument("--against", metavar="NAME",
                       help="paired difference to this experiment's row (base: the row's own base actor; "
                            "untagged: the same ablation queued without --tag)")
    table.add_argument("--against-tag", metavar="TAG",
                       help="paired difference to the same ablation queued with this --tag (e.g. the same "
                            "experiment under other settings)")
    table.add_argument("--from", dest="sources", type=Path, nargs="+",
                       help="snapshots instead of `dvc exp show` (several: their experiments together)")
    table.add_argument("--write", type=Path, help="write the table into this file's generated block --block")
    table.add_argument("--block", help="the block of --write to replace")
    args = parser.parse_args(argv)
    if args.command == "drain":
        return drain(args.jobs, args.poll)
    ablations = load_ablations(args.set, args.only)
    if args.command == "queue":
        for command in queue_commands(ablations, args.seeds, args.target, args.profile, args.setting, args.tag,
                                      args.split):
            print(" ".join(command))
            if not args.dry_run:
                subprocess.run(command, check=True)
        return 0
    tags = [split_tag(args.split, tag) for tag in (args.tag or [None])]
    if args.command == "snapshot":
        runs = _exp_show(args.commits)
        names = [n for a, tag, _ in _variants(ablations, tags) for s in args.seeds
                 if (n := experiment_name(a, s, args.profile, tag)) in runs]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"experiments": with_outcomes(runs, names)}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {args.out}: {len(names)} experiments ({', '.join(names)})")
        return 0
    if bool(args.write) != bool(args.block):
        parser.error("--write and --block go together")
    if args.against and args.against_tag is not None:
        parser.error("--against and --against-tag: one control per table")
    if args.sources:
        runs = merged_snapshots(args.sources)
    else:
        found = _exp_show(args.commits)
        runs = with_outcomes(found, list(found))
    kinds = tuple(args.rows or ("base", "last"))
    if kinds == ("conditions",):
        text = tabulate_conditions(ablations, runs, args.seeds, args.profile, tags)
    elif kinds == ("diagnostics",):
        text = tabulate_diagnostics(ablations, runs, args.seeds, args.profile, tags)
    elif {"conditions", "diagnostics"} & set(kinds):
        parser.error("--rows conditions and --rows diagnostics make tables of their own")
    else:
        text = tabulate(ablations, runs, args.seeds, args.profile, kinds, tags,
                        "untagged" if args.against_tag is not None else args.against,
                        split_tag(args.split, args.against_tag))
    print(text)
    if args.write:
        write_block(args.write, args.block, ["python", "scripts/ablations.py", *(argv or sys.argv[1:])], text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
