"""Behaviour metrics of an evaluation (pave_core/evaluation.py) on hand-made outcomes."""

import polars as pl
import pytest

from pave_core.evaluation import success_metrics


def _manifest(rows):
    return pl.DataFrame(rows, schema={"task": pl.String, "outcome": pl.String, "length": pl.Int32,
                                      "behaviour": pl.String}, orient="row")


def test_success_steps_and_strategy_shares():
    manifest = _manifest([
        ("Lift", "success", 30, "direct"), ("Lift", "success", 40, "direct"), ("Lift", "success", 70, "detour"),
        ("Lift", "failure", 90, "hasty"), ("Lift", "success", 35, "hasty"),
        ("Stack", "failure", 180, "other"), ("Stack", "censored", 12, "direct")])
    metrics = success_metrics(manifest)
    assert metrics["success_rate"] == {"Lift": 0.8, "Stack": 0.0}
    assert metrics["mean_success_rate"] == 0.4
    # the throughput the reward pays for: steps of the successful episodes only
    assert metrics["mean_steps_to_success"] == {"Lift": pytest.approx((30 + 40 + 70 + 35) / 4), "Stack": None}
    assert metrics["mean_length"]["Lift"] == 53.0
    assert metrics["censored"] == {"Lift": 0, "Stack": 1}
    assert metrics["behaviour_share"]["Lift"] == {"direct": 0.4, "detour": 0.2, "hasty": 0.4, "other": 0.0}
    assert metrics["behaviour_share"]["Stack"] == {"direct": 0.5, "detour": 0.0, "hasty": 0.0, "other": 0.5}
    assert metrics["behaviour_success_rate"]["Lift"] == {"direct": 1.0, "detour": 1.0, "hasty": 0.5, "other": None}


def test_unclassified_episodes_give_no_strategy_shares():
    metrics = success_metrics(_manifest([("libero_object.0", "success", 100, None)]))
    assert metrics["success_rate"] == {"libero_object.0": 1.0}
    assert "behaviour_share" not in metrics
