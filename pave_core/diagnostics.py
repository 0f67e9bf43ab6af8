"""Does a round's advantage signal mean anything? Per-task label diagnostics (issue: labels that
carry signal), computed from the sidecars, never from held-out episodes.

A critic that memorises its pool makes the in-sample advantage A_t = e_{t+N} - e_t a difference
of fitting residuals, so every quality figure is given in-sample and trajectory-level
cross-fitted (each episode scored by critics that never trained on it):

- ``outcome_variance``: how many pooled episodes of the task succeeded; with none or all of them
  there is nothing for a critic to rank (its targets depend on t alone);
- ``roc_auc`` of the chunk advantage, of V(s_0) and of the positive label against the episode's
  success: 0.5 is chance, 1.0 orders every successful episode's chunks above every failed one's;
  with several attempts per initial state, ``within_start_auc`` compares attempts of one start
  only, where the state cannot be what the advantage ranks;
- positives by outcome: how the labels split successful and failed episodes' chunks;
- where the rollouts' strategies are classified (pave_core/sim/behaviour.py, the choices regime,
  whose right answer is known): the share of each strategy's chunks labelled positive, and the AUCs
  of the chunk advantage against "this chunk is direct"; the same over the *opening* chunks alone
  (each episode's chunk at its first step, where the policy chose its strategy). An N-step advantage
  credits a choice where the state reveals it: once a critic sees a detour or a hasty approach in
  the state, the value carries it, and later chunks of every strategy advantage about zero, so over
  all chunks even a perfect critic labels each strategy's chunks alike; the opening chunks are
  where a label can say which strategy to start;
- ``condition_use``: whether a trained actor reads its condition at all: how much worse it fits
  its own labelled chunks when their label is flipped (a label that changes nothing in the fit
  cannot change an action at test time), beside what a reader of the label alone would score on
  the same chunks (``label_reader_flip_gain``): flow-matching noise makes that figure small even
  for a label that is read, so it is no proof of an unused one; what the actor does under each
  label (the conditions stage's behaviour shares) is.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pave_core.episodes.splits import episode_start
from pave_core.labels import LABELS
from pave_core.stats import paired_difference

CONDITION_USE_FILE = "condition_use.json"  # data/r<R>/: condition_use of the round's actor and the base


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float | None:
    """Area under the ROC curve of ``scores`` for the binary ``positive``: the probability that a
    random positive outscores a random negative, ties counting one half (Mann-Whitney U / n1 n0).
    None when either class is empty."""
    scores = np.asarray(scores, dtype=float)
    positive = np.asarray(positive, dtype=bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(scores, kind="stable")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    # average ranks (1-based) over runs of tied scores
    boundaries = np.flatnonzero(np.diff(sorted_scores)) + 1
    starts = np.concatenate([[0], boundaries])
    stops = np.concatenate([boundaries, [len(scores)]])
    for start, stop in zip(starts, stops):
        ranks[order[start:stop]] = (start + 1 + stop) / 2
    u = ranks[positive].sum() - n_pos * (n_pos + 1) / 2
    return float(u / (n_pos * n_neg))


def within_start_auc(scores: np.ndarray, positive: np.ndarray, starts: np.ndarray) -> float | None:
    """roc_auc over the pairs that share an initial state only (collect_rollouts.attempts_per_state):
    the probability that a successful attempt's chunk outscores a failed attempt's chunk from the
    same start, ties one half, pooled over every start with both outcomes (each weighted by its
    pairs). What the state alone predicts cancels; None when no start has both outcomes."""
    scores, positive, starts = np.asarray(scores, dtype=float), np.asarray(positive, dtype=bool), np.asarray(starts)
    wins, pairs = 0.0, 0
    for start in np.unique(starts):
        mine = starts == start
        auc = roc_auc(scores[mine], positive[mine])
        if auc is not None:
            n = int(positive[mine].sum()) * int((~positive[mine]).sum())
            wins, pairs = wins + auc * n, pairs + n
    return wins / pairs if pairs else None


def outcome_variance(successes: int, episodes: int) -> dict:
    """Counts and the Bernoulli variance p (1 - p) of a task's pooled episode outcomes."""
    rate = successes / episodes if episodes else None
    return {"episodes": episodes, "successes": successes, "success_rate": rate,
            "outcome_variance": None if rate is None else rate * (1 - rate)}


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


def _opening(chunks: pl.DataFrame) -> pl.DataFrame:
    """Each episode's chunk at its first step."""
    return chunks.filter(pl.col("t") == pl.col("t").min().over("episode_id"))


def advantage_diagnostics(advantages: pl.DataFrame) -> dict[str, dict]:
    """Per task, from advantages.parquet rows of the critic-ranked (policy) steps: the outcome
    variance of its episodes, how many initial states had both outcomes among their attempts, and
    the AUCs against episode success of the eligible chunks' in-sample and cross-fitted advantages
    (over all pairs, and within starts) and of each episode's V(s_0); with classified strategies,
    the AUCs of the advantage against "direct" and "hasty", over all chunks and the opening ones."""
    result = {}
    advantages = advantages.with_columns(start=pl.col("episode_id").map_elements(episode_start, return_dtype=pl.String))
    for task in sorted(advantages["task"].unique().to_list()):
        rows = advantages.filter(pl.col("task") == task)
        episodes = rows.group_by("episode_id").agg(
            start=pl.col("start").first(), success=(pl.col("outcome").first() == "success"),
            v0_in_sample=pl.col("value_in_sample").sort_by("t").first(),
            v0_cross_fit=pl.col("value_cross_fit").sort_by("t").first()).sort("episode_id")
        mixed = episodes.group_by("start").agg(both=pl.col("success").n_unique() == 2)
        chunks = rows.filter(pl.col("eligible"))
        success, starts = (chunks["outcome"] == "success").to_numpy(), chunks["start"].to_numpy()
        result[task] = {
            **outcome_variance(int(episodes["success"].sum()), episodes.height),
            "starts": mixed.height, "starts_with_both_outcomes": int(mixed["both"].sum()),
            "eligible_chunks": chunks.height,
            "auc_advantage_in_sample": _rounded(roc_auc(chunks["advantage_in_sample"].to_numpy(), success)),
            "auc_advantage_cross_fit": _rounded(roc_auc(chunks["advantage_cross_fit"].to_numpy(), success)),
            "auc_advantage_in_sample_within_start": _rounded(within_start_auc(
                chunks["advantage_in_sample"].to_numpy(), success, starts)),
            "auc_advantage_cross_fit_within_start": _rounded(within_start_auc(
                chunks["advantage_cross_fit"].to_numpy(), success, starts)),
            "auc_value_s0_in_sample": _rounded(roc_auc(episodes["v0_in_sample"].to_numpy(),
                                                       episodes["success"].to_numpy())),
            "auc_value_s0_cross_fit": _rounded(roc_auc(episodes["v0_cross_fit"].to_numpy(),
                                                       episodes["success"].to_numpy())),
        }
        if "behaviour" in rows.columns:
            known = pl.col("behaviour").is_not_null()
            classified, opening = chunks.filter(known), _opening(rows).filter(pl.col("eligible") & known)
        else:
            classified = opening = chunks.clear()
        for scope, of in (("", classified), ("opening_", opening)):
            for behaviour in ("direct", "hasty") if of.height else ():
                chosen = (of["behaviour"] == behaviour).to_numpy()
                result[task] |= {f"auc_{scope}advantage_{name}_{behaviour}": _rounded(roc_auc(
                    of[f"advantage_{name}"].to_numpy(), chosen)) for name in ("in_sample", "cross_fit")}
    return result


def label_diagnostics(labels: pl.DataFrame, outcomes: dict[str, str],
                      behaviours: dict[str, str | None] | None = None, source: str = "critic") -> dict[str, dict]:
    """Per task, from labels.parquet's rows of ``source`` (the critic's; "expert" for demonstrations
    ranked by it, relabel.demo_label=critic) and each episode's outcome: the labels
    of successful and failed episodes' chunks, and the AUC of "positive" against success over the
    chunks that were ranked (labelled positive or negative); with each episode's classified
    strategy (``behaviours``), the share of each strategy's ranked chunks labelled positive, over all
    of them and over the opening ones."""
    result = {}
    rows = labels.filter(pl.col("source") == source).with_columns(
        outcome=pl.col("episode_id").replace_strict(outcomes, default=None),
        behaviour=pl.col("episode_id").replace_strict(behaviours or {}, default=None, return_dtype=pl.String))
    for task in sorted(rows["task"].unique().to_list()):
        of = rows.filter(pl.col("task") == task)
        counts = {outcome: {label: int(of.filter((pl.col("outcome") == outcome) & (pl.col("label") == label)).height)
                            for label in LABELS}
                  for outcome in ("success", "failure")}
        ranked = of.filter(pl.col("label").is_in(["positive", "negative"]))
        result[task] = {"labels_by_outcome": counts, "auc_positive_label": _rounded(roc_auc(
            (ranked["label"] == "positive").to_numpy(), (ranked["outcome"] == "success").to_numpy()))}
        ranked_known = pl.col("label").is_in(["positive", "negative"]) & pl.col("behaviour").is_not_null()
        for scope, chunks in (("", of.filter(ranked_known)), ("opening_", _opening(of).filter(ranked_known))):
            if chunks.height:
                shares = chunks.group_by("behaviour").agg(chunks=pl.len(), positive=(pl.col("label") == "positive").mean())
                result[task][f"{scope}positive_share_by_behaviour"] = {
                    row["behaviour"]: {"chunks": row["chunks"], "positive_share": _rounded(row["positive"])}
                    for row in shares.sort("behaviour").iter_rows(named=True)}
    return result


def at_most_per_group(groups: np.ndarray, cap: int, seed: int, total: int | None = None) -> np.ndarray:
    """Sorted indices into ``groups`` that keep every entry of a group of at most ``cap`` and
    ``cap`` entries drawn with ``seed`` of a larger one: condition_use's means need hundreds of
    chunks per stratum and label, not the tens of thousands of a 3-task run's demonstrations.
    ``total`` lowers ``cap`` to an equal share of that many (at least 1 per group), so a
    10-task suite costs what 3 tasks do."""
    groups, rng = np.asarray(groups), np.random.default_rng(seed)
    kept = [np.flatnonzero(groups == group) for group in sorted(set(groups.tolist()))]
    if total is not None and kept:
        cap = min(cap, max(1, total // len(kept)))
    kept = [members if len(members) <= cap else rng.choice(members, cap, replace=False) for members in kept]
    return np.sort(np.concatenate(kept)) if kept else np.zeros(0, dtype=np.int64)


FLIPPED = {"positive": "negative", "negative": "positive"}


# flow times of the closed-form expectation below (midpoints: tau = 0 and 1 are never drawn)
_READER_TAUS = (np.arange(200) + 0.5) / 200


def gaussian_flow_loss(mean: np.ndarray, std: np.ndarray, model_mean: np.ndarray, model_std: np.ndarray) -> np.ndarray:
    """Eq. 3's expected loss per coordinate, E_tau E ||v(x_tau) - (a - eps)||^2, for actions
    a ~ N(mean, std^2) and eps ~ N(0, 1), of the exact flow velocity of a Gaussian model
    N(model_mean, model_std^2): v(x) = m' + k (x - tau m'), k = (tau s'^2 - (1 - tau)) /
    ((1 - tau)^2 + tau^2 s'^2), with x = (1 - tau) eps + tau a. With the model equal to the actions'
    own law it is the irreducible loss; the difference is what a wrong model costs."""
    shape = np.broadcast_shapes(*(np.shape(x) for x in (mean, std, model_mean, model_std)))
    m, s, m2, s2 = (np.broadcast_to(np.asarray(x, np.float64), shape).reshape(1, -1)
                    for x in (mean, std, model_mean, model_std))
    tau = _READER_TAUS[:, None]
    k = (tau * s2 ** 2 - (1 - tau)) / ((1 - tau) ** 2 + tau ** 2 * s2 ** 2)
    coef_a, coef_eps, offset = k * tau - 1, k * (1 - tau) + 1, m2 - k * tau * m2
    return ((offset + coef_a * m) ** 2 + coef_a ** 2 * s ** 2 + coef_eps ** 2).mean(axis=0).reshape(shape)


def label_reader_flip_gain(chunks: np.ndarray, masks: np.ndarray, labels: np.ndarray) -> dict[str, float | None]:
    """The relative flip gain of a reader that knows each label's chunks exactly in law, moment-
    matched per coordinate (step x action dimension), and nothing of the observation: for the
    chunks (n, H, A) of each label with their step masks (n, H), the loss under the other label's
    law over the loss under its own, minus 1 (../shared/probes/condition's ceiling, on real chunks).
    A label's marginal effect on the actions bounds what flipping it can cost an actor that reads
    it alone; None for a label without chunks or with no other label to flip to."""
    chunks, masks, labels = np.asarray(chunks, np.float64), np.asarray(masks, bool), np.asarray(labels)
    moments = {}
    for label in FLIPPED:
        rows = labels == label
        weight = np.broadcast_to(masks[rows][..., None], chunks[rows].shape).astype(np.float64)
        count = weight.sum(axis=0)
        if not rows.any() or not (count > 1).any():
            continue
        mean = (chunks[rows] * weight).sum(axis=0) / np.maximum(count, 1)
        var = (((chunks[rows] - mean) ** 2) * weight).sum(axis=0) / np.maximum(count - 1, 1)
        moments[label] = (mean, np.sqrt(np.maximum(var, 1e-12)), count / rows.sum())
    result: dict[str, float | None] = {}
    for label, flipped in FLIPPED.items():
        if label not in set(labels.tolist()):
            continue
        if label not in moments or flipped not in moments:
            result[label] = None
            continue
        (m, s, share), (m2, s2, _) = moments[label], moments[flipped]
        own = (share * gaussian_flow_loss(m, s, m, s)).sum()
        result[label] = _rounded(float((share * gaussian_flow_loss(m, s, m2, s2)).sum() / own - 1))
    return result


def condition_use(losses: dict[str, np.ndarray], labels: np.ndarray, strata: np.ndarray,
                  episodes: np.ndarray, reader: dict[str, dict[str, float | None]] | None = None) -> dict[str, dict]:
    """Per stratum (e.g. ``demo/Lift``) and label, from each labelled chunk's flow-matching loss
    (eq. 3, one value per chunk, same noise and time) under each condition ``losses[c]``: the mean
    loss under its own label, the flipped one and null, and ``flip_gain``, the mean increase from
    own to flipped label, with its standard error clustered by ``episodes`` (chunks of one episode
    share a state trajectory; pass each chunk's start, episode_start, where attempts share one;
    none from a single cluster) and relative to the own-label loss.
    0 means the condition is unused; a positive gain, that the actor's actions depend on it where
    it was trained. ``reader`` (per stratum and label, :func:`label_reader_flip_gain`) goes beside
    each row as ``label_reader_flip_gain_relative``: the same figure for a reader of the label alone."""
    labels, strata, episodes = np.asarray(labels), np.asarray(strata), np.asarray(episodes)
    result: dict[str, dict] = {}
    for stratum in sorted(set(strata.tolist())):
        for label, flipped in FLIPPED.items():
            rows = np.flatnonzero((strata == stratum) & (labels == label))
            if len(rows) == 0:
                continue
            own, other = losses[label][rows], losses[flipped][rows]
            gain = paired_difference(dict(enumerate(other)), dict(enumerate(own)),
                                     dict(enumerate(episodes[rows])))
            result.setdefault(stratum, {})[label] = {
                "chunks": len(rows), "episodes": gain.clusters,
                "loss_own_label": _rounded(float(own.mean())), "loss_flipped_label": _rounded(float(other.mean())),
                "loss_null": _rounded(float(losses["null"][rows].mean())),
                "flip_gain": _rounded(gain.mean),
                "flip_gain_se": _rounded(gain.se) if np.isfinite(gain.se) else None,
                "flip_gain_relative": _rounded(gain.mean / float(own.mean())) if own.mean() > 0 else None,
                "label_reader_flip_gain_relative": (reader or {}).get(stratum, {}).get(label)}
    return result
