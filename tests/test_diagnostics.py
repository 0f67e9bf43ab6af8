"""Label diagnostics on hand-computed synthetic sidecars."""

import numpy as np
import polars as pl
import pytest

from pave_core.diagnostics import (advantage_diagnostics, at_most_per_group, gaussian_flow_loss, label_diagnostics,
                                   label_reader_flip_gain, outcome_variance, roc_auc, within_start_auc)



def test_roc_auc_counts_ordered_pairs_and_half_ties():
    # positives 0.9, 0.4; negatives 0.5, 0.1: pairs (0.9>0.5, 0.9>0.1, 0.4<0.5, 0.4>0.1) -> 3/4
    assert roc_auc([0.9, 0.5, 0.4, 0.1], [True, False, True, False]) == pytest.approx(0.75)
    # a tie between a positive and a negative counts one half: (1 + 0.5) / 2
    assert roc_auc([0.3, 0.3, 0.9, 0.1], [True, False, True, False]) == pytest.approx(0.875)
    assert roc_auc([1, 2, 3], [False, False, False]) is None
    assert roc_auc([1, 2], [False, True]) == 1.0 and roc_auc([2, 1], [False, True]) == 0.0


def test_outcome_variance():
    assert outcome_variance(3, 4) == {"episodes": 4, "successes": 3, "success_rate": 0.75,
                                      "outcome_variance": pytest.approx(0.1875)}
    assert outcome_variance(0, 5)["outcome_variance"] == 0.0


def _advantages():
    """Two Lift episodes (s succeeds, f fails) of three steps, the last step ineligible, and one
    Stack episode that failed (no variance)."""
    rows = []
    for episode, task, outcome, a_in, a_cf, v in [
        ("s", "Lift", "success", [0.2, 0.1, 0.0], [0.3, -0.1, 0.0], [-0.3, -0.2, -0.1]),
        ("f", "Lift", "failure", [0.15, 0.3, 0.0], [-0.2, -0.3, 0.0], [-0.4, -0.5, -0.6]),
        ("g", "Stack", "failure", [0.0, 0.1, 0.0], [0.0, 0.1, 0.0], [-0.5, -0.5, -0.5]),
    ]:
        for t in range(3):
            rows.append({"episode_id": episode, "task": task, "t": t, "outcome": outcome, "eligible": t < 2,
                         "advantage_in_sample": a_in[t], "advantage_cross_fit": a_cf[t],
                         "value_in_sample": v[t], "value_cross_fit": v[t] - 0.05})
    return pl.DataFrame(rows)


def test_advantage_diagnostics_per_task():
    d = advantage_diagnostics(_advantages())
    lift = d["Lift"]
    assert (lift["episodes"], lift["successes"], lift["eligible_chunks"]) == (2, 1, 4)
    # in-sample: success chunks 0.2, 0.1 vs failure 0.15, 0.3: pairs 0.2>0.15, 0.1<0.15, both < 0.3 -> 1/4
    assert lift["auc_advantage_in_sample"] == 0.25
    # cross-fit: 0.3, -0.1 vs -0.2, -0.3: 0.3 beats both, -0.1 beats both -> 1
    assert lift["auc_advantage_cross_fit"] == 1.0
    assert lift["auc_value_s0_cross_fit"] == 1.0  # V(s_0) -0.35 (success) above -0.45 (failure)
    assert d["Stack"]["outcome_variance"] == 0.0 and d["Stack"]["auc_advantage_cross_fit"] is None


def test_strategy_diagnostics_where_the_answer_is_known():
    behaviour = {"s": "direct", "f": "hasty", "g": "direct"}
    advantages = _advantages().with_columns(behaviour=pl.col("episode_id").replace_strict(behaviour))
    lift = advantage_diagnostics(advantages)["Lift"]
    # direct chunks are s's: as against success above, in-sample 1/4 and cross-fitted 1
    assert (lift["auc_advantage_in_sample_direct"], lift["auc_advantage_cross_fit_direct"]) == (0.25, 1.0)
    # two strategies: "hasty" ranks the same chunks the other way
    assert (lift["auc_advantage_in_sample_hasty"], lift["auc_advantage_cross_fit_hasty"]) == (0.75, 0.0)
    # the opening chunks alone (t = 0): s's 0.2 / 0.3 above f's 0.15 / -0.2
    assert (lift["auc_opening_advantage_in_sample_direct"], lift["auc_opening_advantage_cross_fit_direct"]) == (1.0, 1.0)
    assert lift["auc_opening_advantage_cross_fit_hasty"] == 0.0
    assert "auc_advantage_in_sample_direct" not in advantage_diagnostics(_advantages())["Lift"]
    labels = pl.DataFrame({"episode_id": ["s", "s", "f", "f", "f", "demo"], "task": ["Lift"] * 6,
                           "t": [0, 1, 0, 1, 2, 0],
                           "label": ["positive", "positive", "negative", "positive", None, "positive"],
                           "source": ["critic"] * 5 + ["expert"]})
    lift = label_diagnostics(labels, {"s": "success", "f": "failure"}, behaviour)["Lift"]
    assert lift["positive_share_by_behaviour"] == {"direct": {"chunks": 2, "positive_share": 1.0},
                                                   "hasty": {"chunks": 2, "positive_share": 0.5}}
    # f's positive chunk comes after its opening, which was labelled negative
    assert lift["opening_positive_share_by_behaviour"] == {"direct": {"chunks": 1, "positive_share": 1.0},
                                                           "hasty": {"chunks": 1, "positive_share": 0.0}}


def test_label_diagnostics_split_positives_by_outcome():
    labels = pl.DataFrame({
        "episode_id": ["s", "s", "s", "f", "f", "f", "demo"], "task": ["Lift"] * 7, "t": [0, 1, 2, 0, 1, 2, 0],
        "label": ["positive", "negative", "no_action", "positive", "negative", "no_action", "positive"],
        "source": ["critic"] * 6 + ["expert"]})
    d = label_diagnostics(labels, {"s": "success", "f": "failure"})["Lift"]
    assert d["labels_by_outcome"] == {"success": {"positive": 1, "negative": 1, "null": 0, "no_action": 1},
                                      "failure": {"positive": 1, "negative": 1, "null": 0, "no_action": 1}}
    assert d["auc_positive_label"] == 0.5  # one positive of each outcome: the labels say nothing


def test_condition_use_is_the_episode_clustered_loss_increase_from_own_to_flipped_label():
    from pave_core.diagnostics import condition_use

    # pool: episode a's two chunks positive, episodes b and c one negative chunk each; one demo chunk
    losses = {"positive": np.array([1.0, 1.0, 3.0, 2.0, 0.5]),
              "negative": np.array([2.0, 1.0, 2.0, 2.0, 0.7]),
              "null": np.array([1.5, 1.0, 2.5, 2.0, 0.6])}
    labels = np.array(["positive", "positive", "negative", "negative", "positive"])
    strata = np.array(["pool/Lift"] * 4 + ["demo/Lift"])
    episodes = np.array(["a", "a", "b", "c", "d"])
    use = condition_use(losses, labels, strata, episodes)
    assert set(use) == {"pool/Lift", "demo/Lift"}
    positive = use["pool/Lift"]["positive"]
    # flipped - own: 2 - 1 = 1 and 1 - 1 = 0: +0.5 on an own loss of 1.0; one episode, so no error
    assert (positive["chunks"], positive["episodes"]) == (2, 1)
    assert positive["loss_own_label"] == 1.0 and positive["loss_flipped_label"] == 1.5
    assert positive["loss_null"] == 1.25 and positive["flip_gain"] == 0.5
    assert positive["flip_gain_relative"] == 0.5 and positive["flip_gain_se"] is None
    negative = use["pool/Lift"]["negative"]
    # own 2.0, 2.0; flipped 3.0, 2.0: +1 and 0, mean 0.5 of 2.0; two episodes: CR1 with cluster
    # deviations +0.5, -0.5 is sqrt(2 / 1 * 0.5 / 2^2) = 0.5
    assert negative["flip_gain"] == 0.5 and negative["flip_gain_relative"] == 0.25
    assert negative["flip_gain_se"] == pytest.approx(0.5) and negative["episodes"] == 2
    demo = use["demo/Lift"]["positive"]
    assert demo["flip_gain"] == pytest.approx(0.2) and "negative" not in use["demo/Lift"]


def test_condition_use_measures_at_most_cap_chunks_of_each_group():
    groups = np.array(["demo/Lift/positive"] * 5 + ["pool/Lift/negative"] * 2 + ["demo/Lift/positive"])
    kept = at_most_per_group(groups, cap=3, seed=0)
    assert list(kept) == sorted(kept) and len(set(kept.tolist())) == 5
    assert {5, 6} <= set(kept.tolist())  # a group of 2 is kept whole
    assert set(kept.tolist()) - {5, 6} <= {0, 1, 2, 3, 4, 7}  # 3 of the 6 demo chunks
    assert list(at_most_per_group(groups, cap=3, seed=0)) == list(kept)  # the seed decides the draw
    assert list(at_most_per_group(groups, cap=6, seed=0)) == list(range(8))
    assert len(at_most_per_group(np.array([], dtype=str), cap=3, seed=0)) == 0
    # 7 in all over 2 groups: 3 each; the group of 2 stays whole, and no group goes below 1
    shared = at_most_per_group(groups, cap=6, seed=0, total=7).tolist()
    assert len(shared) == 5 and {5, 6} <= set(shared)
    assert len(at_most_per_group(groups, cap=6, seed=0, total=1)) == 2


def test_within_start_auc_ranks_attempts_of_one_start_only():
    # start a: success 0.9, failure 0.5 -> 1 of 1; start b: success 0.1, failures 0.2 and 0.1 -> 0 + 1/2
    # of 2; start c has one outcome and counts nowhere, though its 0.95 would top every pair: (1 + 0.5) / 3
    scores = [0.9, 0.5, 0.1, 0.2, 0.1, 0.95, 0.0]
    success = [True, False, True, False, False, True, True]
    starts = ["a", "a", "b", "b", "b", "c", "c"]
    assert within_start_auc(scores, success, starts) == pytest.approx(0.5)
    assert within_start_auc([0.3, 0.2], [True, True], ["a", "a"]) is None


def test_advantage_diagnostics_count_the_starts_whose_attempts_differ():
    rows = []
    for episode, outcome, advantage in [("r1-Lift-1000000", "success", 0.4), ("r1-Lift-1000000-a1", "failure", 0.1),
                                        ("r1-Lift-1000001", "failure", 0.5), ("r1-Lift-1000001-a1", "failure", 0.6)]:
        rows.append({"episode_id": episode, "task": "Lift", "t": 0, "outcome": outcome, "eligible": True,
                     "advantage_in_sample": advantage, "advantage_cross_fit": -advantage,
                     "value_in_sample": -0.5, "value_cross_fit": -0.5})
    lift = advantage_diagnostics(pl.DataFrame(rows))["Lift"]
    assert (lift["starts"], lift["starts_with_both_outcomes"]) == (2, 1)
    # over all pairs the success (0.4) tops one of three failures; within start 1000000 it tops its one
    assert lift["auc_advantage_in_sample"] == pytest.approx(0.3333) and lift["auc_advantage_in_sample_within_start"] == 1.0
    assert lift["auc_advantage_cross_fit_within_start"] == 0.0


def test_gaussian_flow_loss_of_standard_normal_actions_is_pi_over_2_and_a_shift_costs_pi_over_4_per_unit2():
    # irreducible: E_tau[2 - (2 tau - 1)^2 / (2 tau^2 - 2 tau + 1)] = pi / 2; a model mean off by d adds
    # d^2 E_tau[(1 - tau)^2 / (2 tau^2 - 2 tau + 1)^2] = d^2 pi / 4 (u = 2 tau - 1 in both integrals)
    assert gaussian_flow_loss(0.0, 1.0, 0.0, 1.0) == pytest.approx(np.pi / 2, abs=1e-4)
    assert gaussian_flow_loss(3.0, 1.0, 5.0, 1.0) - gaussian_flow_loss(3.0, 1.0, 3.0, 1.0) == pytest.approx(np.pi, abs=1e-4)


def test_a_reader_of_the_label_alone_scores_the_shift_between_the_labels_laws():
    # each label's chunks: mean +-0.5, sample std 1 (two values 1/sqrt 2 either side): flipping costs
    # (pi/2 + 1 * pi/4) / (pi/2) - 1 = 0.5 of the own-label loss
    half = 1 / np.sqrt(2)
    chunks = np.array([0.5 - half, 0.5 + half, -0.5 - half, -0.5 + half]).reshape(4, 1, 1)
    labels = np.array(["positive", "positive", "negative", "negative"])
    assert label_reader_flip_gain(chunks, np.ones((4, 1), bool), labels) == {"positive": 0.5, "negative": 0.5}
    assert label_reader_flip_gain(chunks[:2], np.ones((2, 1), bool), labels[:2]) == {"positive": None}
    masked = np.concatenate([chunks, np.full((4, 1, 1), 99.0)], axis=1)  # a step no chunk trains
    assert label_reader_flip_gain(masked, np.array([[True, False]] * 4), labels)["positive"] == 0.5
