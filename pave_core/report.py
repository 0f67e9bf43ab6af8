"""The run report: Markdown tables and PNG plots built only from evaluation, critic, label and
training artifacts, each number next to the hash of the artifact it was read from.

``RoundResults`` holds what one round produced (loaded by the caller); ``render_report`` and
``write_plots`` turn the rounds and the blind control's metrics into ``report.md`` plus plots.
Sections follow the paper's tables: success per round (Table 7 shape) with Wilson intervals and
the blind control's row, per perturbation dimension (Table 3 shape), test-condition sensitivity
(Table 8 shape), label diagnostics, critic calibration, label statistics, loss curves and online
efficiency (Table 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from pave_core.stats import wilson_interval

PLOTS = ("success_per_round.png", "robustness.png", "calibration.png", "losses.png")


@dataclass
class RoundResults:
    round: int
    metrics: dict  # data/r<R>/metrics.json
    robustness: dict  # data/r<R>/robustness.json
    train_log: pl.DataFrame  # the round's actor train_log.parquet
    hashes: dict[str, str]  # artifact kind -> hash (eval, actor, robustness collections, critic, labels)
    calibration: list[dict] | None = None  # the round's critic calibration bins (rounds >= 1)
    labels: pl.DataFrame | None = None  # labels.parquet (rounds >= 1)
    diagnostics: dict | None = None  # data/r<R>/diagnostics.json (rounds >= 1)
    conditions: dict | None = None  # data/r<R>/conditions.json (rounds >= 1)
    condition_use: dict | None = None  # data/r<R>/condition_use.json (rounds >= 1)
    media: list[str] = field(default_factory=list)  # GIF paths relative to the report


def _short(digest: str) -> str:
    return f"`{digest[:12]}`"


def _pct(rate: float | None) -> str:
    return "—" if rate is None else f"{100 * rate:.1f}"


def _wilson(rate: float, episodes: int) -> str:
    low, high = wilson_interval(round(rate * episodes), episodes)
    return f"{_pct(rate)} [{100 * low:.0f}, {100 * high:.0f}]"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def success_table(rounds: list[RoundResults], tasks: list[str], blind: dict) -> str:
    """One row per round, then the blind control's (``blind``: its metrics.json)."""
    rows = []
    for label, m in [(str(r.round), r.metrics) for r in rounds] + [("blind control", blind)]:
        cells = [_wilson(m["success_rate"][t], m["episodes"][t]) for t in tasks]
        rows.append([label, *cells, _pct(m["mean_success_rate"]), str(sum(m["episodes"].values())),
                     _short(m["artifact"])])
    return _table(["round", *[f"{t} % [95% CI]" for t in tasks], "mean %", "episodes", "eval artifact"], rows)


def robustness_table(rounds: list[RoundResults]) -> str:
    dimensions = sorted({d for r in rounds for d in r.robustness["dimensions"]})
    if not dimensions:
        return "_No perturbation dimension was evaluated (robustness.dimensions is empty)._"
    rows = []
    for r in rounds:
        dims = r.robustness["dimensions"]
        rows.append([str(r.round), _pct(r.metrics["mean_success_rate"]),
                     *[_pct(dims[d]["mean_success_rate"]) if d in dims else "—" for d in dimensions],
                     _pct(r.robustness["average"])])
    episodes = rounds[-1].robustness["episodes_per_task"]
    note = (f"Success % over tasks; {episodes} held-out episodes per task and dimension (the first of the "
            f"clean evaluation's), strength {rounds[-1].robustness['strength']}. Collections: " +
            ", ".join(f"{d} {_short(h)}" for d, h in sorted(
                (d, v["artifact"]) for d, v in rounds[-1].robustness["dimensions"].items())) + " (last round).")
    return _table(["round", "clean", *dimensions, "average"], rows) + "\n\n" + note


def calibration_table(rounds: list[RoundResults]) -> str:
    rows = []
    for r in rounds:
        if not r.calibration:
            continue
        filled = [b for b in r.calibration if b["count"]]
        total = sum(b["count"] for b in filled)
        error = sum(b["count"] * abs(b["mean_value"] - b["mean_return"]) for b in filled) / total
        rows.append([str(r.round), str(total), f"{error:.4f}", _short(r.hashes["critic"])])
    return _table(["round", "states", "mean abs(V - y) by bin", "critic artifact"], rows)


def label_table(rounds: list[RoundResults]) -> str:
    rows = []
    for r in rounds:
        if r.labels is None:
            continue
        counts = r.labels.group_by(["task", "source", "label"]).len().sort(["task", "source", "label"])
        for task in counts["task"].unique().sort().to_list():
            of = counts.filter(pl.col("task") == task)
            get = lambda source, label: int(of.filter((pl.col("source") == source)  # noqa: E731
                                                      & (pl.col("label") == label))["len"].sum())
            critic = r.labels.filter((pl.col("task") == task) & (pl.col("source") == "critic"))
            scored = critic.filter(pl.col("label").is_in(["positive", "negative"]))
            mean_adv = scored["advantage"].mean()
            rows.append([str(r.round), task, str(get("critic", "positive")), str(get("critic", "negative")),
                         str(get("critic", "null")), str(get("critic", "no_action")),
                         str(get("correction", "positive")), str(get("expert", "positive") + get("expert", "null")),
                         "—" if mean_adv is None else f"{mean_adv:.4f}", _short(r.hashes["labels"])])
    return _table(["round", "task", "rollout +", "rollout −", "rollout null", "rollout no_action",
                   "correction +", "expert", "mean advantage (ranked)", "labels artifact"], rows)


def _auc(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


def diagnostics_table(rounds: list[RoundResults]) -> str:
    """Per round and task: does the advantage order successful above failed episodes?"""
    rows = []
    for r in rounds:
        if r.diagnostics is None:
            continue
        for task, d in sorted(r.diagnostics["tasks"].items()):
            by = d.get("labels_by_outcome", {})
            share = lambda outcome: (f"{by[outcome]['positive']}/{sum(by[outcome].values())}"  # noqa: E731
                                     if by.get(outcome) and sum(by[outcome].values()) else "—")
            rows.append([str(r.round), task, f"{d['successes']}/{d['episodes']}",
                         "—" if d["outcome_variance"] is None else f"{d['outcome_variance']:.3f}",
                         f"{d['starts_with_both_outcomes']}/{d['starts']}",
                         _auc(d["auc_advantage_in_sample"]), _auc(d["auc_advantage_cross_fit"]),
                         _auc(d["auc_advantage_cross_fit_within_start"]),
                         _auc(d["auc_value_s0_cross_fit"]), _auc(d.get("auc_positive_label")),
                         share("success"), share("failure")])
    return _table(["round", "task", "successful episodes", "outcome variance", "starts with both outcomes",
                   "AUC A (in-sample)", "AUC A (cross-fit)", "AUC A within start (cross-fit)", "AUC V(s0) (cross-fit)",
                   "AUC positive label", "positives / chunks of successes", "positives / chunks of failures"], rows)


def conditions_table(rounds: list[RoundResults]) -> str:
    rows = []
    for r in rounds:
        if r.conditions is None:
            continue
        c = r.conditions
        rows.append([str(r.round), *(_pct(c["conditions"][k]["mean_success_rate"]) for k in ("positive", "null", "negative")),
                     *(f"{c[k]['points']:+.1f} ± {c[k]['se_points']:.1f}" for k in ("positive_minus_null",
                                                                                  "positive_minus_negative")),
                     str(c["episodes_per_task"])])
    return _table(["round", "positive %", "null %", "negative %", "positive − null (points ± s.e.)",
                   "positive − negative (points ± s.e.)", "states per task"], rows)


def _maybe(value: float | None, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def condition_use_table(rounds: list[RoundResults]) -> str:
    """Per round, stratum and label: the flip gain of the round's actor and of the base actor."""
    rows = []
    for r in rounds:
        if r.condition_use is None:
            continue
        base = r.condition_use["base"]["strata"]
        for stratum, by_label in sorted(r.condition_use["actor"]["strata"].items()):
            for label, row in sorted(by_label.items()):
                gain = lambda u: ("—" if u["flip_gain"] is None else  # noqa: E731
                                  f"{u['flip_gain']:+.4f} ± {_maybe(u['flip_gain_se'], '.4f')} "
                                  f"({_maybe(u['flip_gain_relative'], '+.1%')})")
                rows.append([str(r.round), stratum, label, f"{row['chunks']} ({row['episodes']})",
                             f"{row['loss_own_label']:.3f}", gain(row),
                             _maybe(row.get("label_reader_flip_gain_relative"), "+.1%"), gain(base[stratum][label])])
    return _table(["round", "anchors", "label", "chunks (initial states)", "loss, own label",
                   "flip gain ± s.e. (relative)", "a reader of the label alone", "base actor's flip gain"], rows)


def loss_table(rounds: list[RoundResults]) -> str:
    rows = []
    for r in rounds:
        last = r.train_log.sort("step").tail(1).to_dicts()[0]
        rows.append([str(r.round), str(last["step"] + 1), *(f"{last[k]:.4f}" for k in ("loss", "fm", "local", "mh")),
                     _short(r.hashes["actor"])])
    return _table(["round", "updates", "loss", "L_FM", "L_local", "L_MH", "actor artifact"], rows)


def efficiency_table(efficiency: dict, actor_hash: str) -> str:
    guided = efficiency["guided"]
    return _table(["p50 ms / chunk", "p95 ms / chunk", f"p50 ms, guidance w = {guided['guidance']:g}",
                   "guided / plain", "online parameters", "offline-only parameters", "peak RSS MiB", "actor artifact"],
                  [[f"{efficiency['p50_ms']:.2f}", f"{efficiency['p95_ms']:.2f}", f"{guided['p50_ms']:.2f}",
                    f"{guided['p50_ratio']:.2f}x", f"{efficiency['online_parameters']:,}",
                    f"{efficiency['offline_only_parameters']:,}", f"{efficiency['peak_rss_mib']:.0f}",
                    _short(actor_hash)]])


def write_plots(rounds: list[RoundResults], tasks: list[str], out: Path, blind: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = [r.round for r in rounds]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for task in tasks:
        ax.plot(ids, [100 * r.metrics["success_rate"][task] for r in rounds], marker="o", label=task)
    ax.plot(ids, [100 * r.metrics["mean_success_rate"] for r in rounds], "k--", marker="s", label="mean")
    ax.axhline(100 * blind["mean_success_rate"], color="grey", ls=":", label="blind control, mean")
    ax.set(xlabel="round", ylabel="held-out success %", xticks=ids, ylim=(-2, 102))
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / PLOTS[0], metadata={"Software": None})
    plt.close(fig)

    last = rounds[-1]
    dims = sorted(last.robustness["dimensions"])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(["clean", *dims], [100 * last.metrics["mean_success_rate"]]
           + [100 * last.robustness["dimensions"][d]["mean_success_rate"] for d in dims])
    ax.set(ylabel=f"success % (round {last.round})", ylim=(0, 100))
    ax.tick_params(axis="x", rotation=30)
    fig.tight_layout()
    fig.savefig(out / PLOTS[1], metadata={"Software": None})
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(4, 4))
    ax.plot([-1, 0], [-1, 0], color="grey", lw=1)
    for r in rounds:
        if r.calibration:
            filled = [b for b in r.calibration if b["count"]]
            ax.plot([b["mean_value"] for b in filled], [b["mean_return"] for b in filled], marker="o",
                    label=f"round {r.round}")
    ax.set(xlabel="predicted V (bin mean)", ylabel="realised normalised return", xlim=(-1, 0), ylim=(-1, 0))
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / PLOTS[2], metadata={"Software": None})
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for name, ax in zip(("fm", "local", "mh"), axes):
        for r in rounds:
            ax.plot(r.train_log["step"], r.train_log[name], label=f"round {r.round}")
        ax.set(title={"fm": "L_FM", "local": "L_local", "mh": "L_MH"}[name], xlabel="update", yscale="log")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out / PLOTS[3], metadata={"Software": None})
    plt.close(fig)


def render_report(rounds: list[RoundResults], tasks: list[str], efficiency: dict, pipeline: dict,
                  blind: dict) -> str:
    last = rounds[-1]
    media = "\n".join(f"![{Path(p).stem}]({p})" for p in last.media) or "_No GIFs (evaluate.gifs_per_task = 0)._"
    return f"""# PAVE run report

Tasks: {", ".join(tasks)}. Rounds: {last.round}. Every number below is read from the artifact whose
hash stands next to it (`pave-stage show data/...` prints its lineage). Params config: {pipeline['params']}.

## Success per round on {pipeline['split']} (Table 7 shape)

Condition {pipeline['condition']} (`evaluate.condition`), {pipeline['execute_steps']} actions executed per chunk;
brackets hold the 95% Wilson interval over the episodes of that task. The blind control is the base
actor's model, data and budget with its visual tokens zeroed (proprioception only), on the same
episodes: read the rounds against it.

{success_table(rounds, tasks, blind)}

![success per round]({PLOTS[0]})

## Robustness suite per dimension (Table 3 shape)

{robustness_table(rounds)}

![robustness]({PLOTS[1]})

## Test-condition sensitivity (Table 8 shape)

Each round's actor under every advantage condition on the same first states per task of the
evaluation; differences are paired over those states, ± their standard error. An actor that reads
its condition, trained on labels that mean something, gives positive > null > negative.

{conditions_table(rounds)}

## Label diagnostics

Per task, over the pooled rollouts: how many episodes succeeded (with no variance there is nothing
to rank, and the task is trained under null), and the ROC-AUC against episode success of the eligible
chunks' advantage (in-sample: the critic scoring its own training pool; cross-fit: each episode scored by
critics that never saw its start), of V(s_0) and of the positive label. 0.5 is chance. With several
attempts per initial state (`collect_rollouts.attempts_per_state`), the starts whose attempts had both
outcomes, and the AUC over pairs of attempts of one start: what the advantage knows beyond the state.

{diagnostics_table(rounds)}

## Does the actor read its condition? (training chunks)

On every labelled chunk the round's actor trained on: its flow-matching loss (eq. 3, the same noise
and flow time under every condition) under the chunk's own label, and the flip gain, the rise in
that loss when the label is flipped (± its standard error, clustered by initial state). The base actor,
which never saw a rollout label, is the reference: a flip gain no larger than the base's means the
condition tells the actor nothing about those chunks, and no test-time condition can move it.

{condition_use_table(rounds)}

## Critic calibration

Cross-fitted V against the realised normalised return, weighted over bins (a constant predictor at
the pool's mean also scores well here: read the AUCs above for what the values rank).

{calibration_table(rounds)}

![calibration]({PLOTS[2]})

## Labels per round

{label_table(rounds)}

## Actor training (final logged losses)

{loss_table(rounds)}

![losses]({PLOTS[3]})

## Online efficiency of the round-{last.round} actor (Table 5 shape)

Batch 1, one torch thread, {efficiency['calls']} timed calls on a held-out observation, measured when this
report was written (a timing, so it varies from run to run); peak RSS of a process that only loads the
policy and acts. Guidance runs the null condition beside the conditional one in the same batch: its
calls alternate with the plain ones, and the ratio is of their medians.

{efficiency_table(efficiency, last.hashes['actor'])}

## Rollouts (round {last.round}, held-out)

{media}
"""
