"""The report's tables, on hand-made round results (the smoke pipeline test runs the stage)."""

import polars as pl
import pytest

from pave_core.report import (RoundResults, condition_use_table, conditions_table, diagnostics_table, label_table,
                              render_report, success_table)


def _round(r: int, lift: float, stack: float, labels: pl.DataFrame | None = None) -> RoundResults:
    metrics = {"success_rate": {"Lift": lift, "Stack": stack}, "episodes": {"Lift": 4, "Stack": 50},
               "mean_success_rate": (lift + stack) / 2, "artifact": f"{r}" * 64}
    robustness = {"dimensions": {"camera": {"mean_success_rate": lift / 2, "artifact": "c" * 64}},
                  "average": lift / 2, "episodes_per_task": 2, "strength": 1.0}
    log = pl.DataFrame({"step": [0, 9], "loss": [2.0, 1.0], "fm": [1.5, 0.5], "local": [0.3, 0.25], "mh": [0.2, 0.25]})
    calibration = [{"count": 3, "mean_value": -0.5, "mean_return": -0.4}, {"count": 1, "mean_value": -0.1,
                                                                            "mean_return": -0.3}] if r else None
    return RoundResults(r, metrics, robustness, log, {"actor": "a" * 64, "critic": "b" * 64, "labels": "d" * 64},
                        calibration=calibration, labels=labels)


BLIND = {"success_rate": {"Lift": 0.25, "Stack": 0.0}, "episodes": {"Lift": 4, "Stack": 50},
         "mean_success_rate": 0.125, "artifact": "e" * 64}


def test_success_table_rows_carry_rates_wilson_intervals_and_the_eval_hash_then_the_blind_control():
    table = success_table([_round(0, 0.5, 0.02), _round(1, 0.75, 0.1)], ["Lift", "Stack"], BLIND)
    lines = table.splitlines()
    # Wilson 95%: 2 of 4 -> [15, 85]; 1 of 50 -> [0.35, 10.5]; 3 of 4 -> [30, 95]; 0 of 50 -> [0, 7.1]
    assert lines[2] == "| 0 | 50.0 [15, 85] | 2.0 [0, 10] | 26.0 | 54 | `000000000000` |"
    assert lines[3] == "| 1 | 75.0 [30, 95] | 10.0 [4, 21] | 42.5 | 54 | `111111111111` |"
    assert lines[4] == "| blind control | 25.0 [5, 70] | 0.0 [0, 7] | 12.5 | 54 | `eeeeeeeeeeee` |"


def test_label_table_counts_labels_per_source_and_the_chunks_that_train_no_action():
    labels = pl.DataFrame({"task": ["Lift"] * 8, "source": ["critic"] * 5 + ["correction"] + ["expert"] * 2,
                           "label": ["positive", "negative", "negative", "no_action", "null", "positive", "positive",
                                     "positive"],
                           "advantage": [0.3, -0.1, -0.5, None, 0.0, 0.2, None, None]})
    row = label_table([_round(1, 0.5, 0.5, labels)]).splitlines()[2]
    assert row == "| 1 | Lift | 1 | 2 | 1 | 1 | 1 | 2 | -0.1000 | `dddddddddddd` |"


DIAGNOSTICS = {"tasks": {"Lift": {
    "successes": 3, "episodes": 4, "outcome_variance": 0.1875, "starts": 2, "starts_with_both_outcomes": 1,
    "auc_advantage_in_sample": 0.5, "auc_advantage_cross_fit": 0.875, "auc_advantage_cross_fit_within_start": 0.25,
    "auc_value_s0_cross_fit": 1.0, "auc_positive_label": 0.75,
    "labels_by_outcome": {"success": {"positive": 3, "negative": 1, "null": 0, "no_action": 2},
                          "failure": {"positive": 0, "negative": 2, "null": 0, "no_action": 0}}}}}
CONDITIONS = {"episodes_per_task": 2, "conditions": {c: {"mean_success_rate": r} for c, r in
                                                     (("positive", 0.75), ("null", 0.5), ("negative", 0.25))},
              "positive_minus_null": {"points": 25.0, "se_points": 16.37}, "positive_minus_negative":
                  {"points": 50.0, "se_points": 18.9}}


def test_diagnostics_and_conditions_tables():
    row = diagnostics_table([_round(1, 0.5, 0.5)] + [RoundResults(2, {}, {}, pl.DataFrame(), {}, diagnostics=DIAGNOSTICS)])
    assert row.splitlines()[2] == "| 2 | Lift | 3/4 | 0.188 | 1/2 | 0.50 | 0.88 | 0.25 | 1.00 | 0.75 | 3/6 | 0/2 |"
    table = conditions_table([RoundResults(1, {}, {}, pl.DataFrame(), {}, conditions=CONDITIONS)])
    assert table.splitlines()[2] == "| 1 | 75.0 | 50.0 | 25.0 | +25.0 ± 16.4 | +50.0 ± 18.9 | 2 |"


def _use(own: float, gain: float | None, se: float | None, reader: float | None = None) -> dict:
    return {"chunks": 6, "episodes": 3, "loss_own_label": own, "loss_flipped_label": None if gain is None else own + gain,
            "loss_null": own, "flip_gain": gain, "flip_gain_se": se, "flip_gain_relative": None if gain is None else gain / own,
            "label_reader_flip_gain_relative": reader}


CONDITION_USE = {"actor": {"strata": {"pool/Lift": {"negative": _use(2.0, 0.1, 0.02, 0.019),
                                                    "positive": _use(0.5, -0.01, 0.005)}}},
                 "base": {"strata": {"pool/Lift": {"negative": _use(8.0, 0.0, 0.01), "positive": _use(4.0, 0.04, None)}}}}


def test_condition_use_table_sets_each_flip_gain_beside_the_base_actors():
    lines = condition_use_table([_round(0, 0.5, 0.5), RoundResults(1, {}, {}, pl.DataFrame(), {},
                                                                 condition_use=CONDITION_USE)]).splitlines()
    assert lines[2:] == [
        "| 1 | pool/Lift | negative | 6 (3) | 2.000 | +0.1000 ± 0.0200 (+5.0%) | +1.9% | +0.0000 ± 0.0100 (+0.0%) |",
        "| 1 | pool/Lift | positive | 6 (3) | 0.500 | -0.0100 ± 0.0050 (-2.0%) | — | +0.0400 ± — (+1.0%) |"]


def test_report_has_every_section_and_weighted_calibration_error():
    text = render_report([_round(0, 0.5, 0.0), _round(1, 1.0, 0.5)], ["Lift", "Stack"],
                         {"p50_ms": 10.0, "p95_ms": 20.0, "online_parameters": 1000, "offline_only_parameters": 10,
                          "peak_rss_mib": 400.0, "calls": 5,
                          "guided": {"p50_ms": 19.0, "p95_ms": 30.0, "guidance": 2.0, "p50_ratio": 1.9}},
                         {"params": "`p`", "condition": "positive", "split": "heldout", "execute_steps": 20}, BLIND)
    assert "| 10.00 | 20.00 | 19.00 | 1.90x | 1,000 | 10 | 400 |" in text  # guidance w = 2 beside the plain latency
    for heading in ("Success per round on heldout", "Robustness suite", "Test-condition sensitivity",
                    "Label diagnostics", "Critic calibration", "Labels per round", "Actor training",
                    "Online efficiency", "Rollouts"):
        assert f"## {heading}" in text
    assert "| 1 | 4 | 0.1250 | `bbbbbbbbbbbb` |" in text  # (3 * 0.1 + 1 * 0.2) / 4
    assert "| 1 | 75.0 | 50.0 | 50.0 |" in text  # round, clean mean, camera, average
