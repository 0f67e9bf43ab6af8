"""The report's tables, on hand-made round results (the smoke pipeline test runs the stage)."""

import polars as pl
import pytest

from pave_core.report import RoundResults, binomial_stderr, label_table, render_report, success_table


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


def test_binomial_standard_error():
    assert binomial_stderr(0.5, 4) == pytest.approx(0.25)
    assert binomial_stderr(1.0, 50) == 0.0


BLIND = {"success_rate": {"Lift": 0.25, "Stack": 0.0}, "episodes": {"Lift": 4, "Stack": 50},
         "mean_success_rate": 0.125, "artifact": "e" * 64}


def test_success_table_rows_carry_rates_errors_and_the_eval_hash_then_the_blind_control():
    table = success_table([_round(0, 0.5, 0.02), _round(1, 0.75, 0.1)], ["Lift", "Stack"], BLIND)
    lines = table.splitlines()
    assert lines[2] == "| 0 | 50.0 ± 25.0 | 2.0 ± 2.0 | 26.0 | 54 | `000000000000` |"
    assert lines[3].startswith("| 1 | 75.0 ± 21.7 | 10.0 ± 4.2 | 42.5 | 54 | `111111111111` |")
    assert lines[4] == "| blind control | 25.0 ± 21.7 | 0.0 ± 0.0 | 12.5 | 54 | `eeeeeeeeeeee` |"


def test_label_table_counts_labels_per_source_and_the_ineligible_nulls():
    labels = pl.DataFrame({"task": ["Lift"] * 6, "source": ["critic"] * 4 + ["expert"] * 2,
                           "label": ["positive", "negative", "negative", None, "positive", "positive"],
                           "advantage": [0.3, -0.1, -0.5, None, None, None]})
    row = label_table([_round(1, 0.5, 0.5, labels)]).splitlines()[2]
    assert row == "| 1 | Lift | 1 | 2 | 1 | 2 | -0.1000 | `dddddddddddd` |"


def test_report_has_every_section_and_weighted_calibration_error():
    text = render_report([_round(0, 0.5, 0.0), _round(1, 1.0, 0.5)], ["Lift", "Stack"],
                         {"p50_ms": 10.0, "p95_ms": 20.0, "online_parameters": 1000, "offline_only_parameters": 10,
                          "peak_rss_mib": 400.0, "calls": 5}, {"params": "`p`", "condition": "positive"}, BLIND)
    for heading in ("Held-out success per round", "Robustness suite", "Critic calibration", "Labels per round",
                    "Actor training", "Online efficiency", "Rollouts"):
        assert f"## {heading}" in text
    assert "| 1 | 4 | 0.1250 | `bbbbbbbbbbbb` |" in text  # (3 * 0.1 + 1 * 0.2) / 4
    assert "| 1 | 75.0 | 50.0 | 50.0 |" in text  # round, clean mean, camera, average
