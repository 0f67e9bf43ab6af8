"""advantages.parquet and labels.parquet on hand-computed episodes (N = H = 2 to keep them small)."""

import numpy as np
import pyarrow as pa
import pytest

from pave_core.labels import NonFiniteValueError, advantage_table, label_table


def _frames(episodes):
    rows = []
    for episode_id, task, outcome, segments in episodes:
        for t, segment in enumerate(segments):
            rows.append({"episode_id": episode_id, "task": task, "t": t, "length": len(segments),
                         "outcome": outcome, "segment": segment})
    return pa.Table.from_pylist(rows)


EPISODES = [
    ("ok", "Lift", "success", [0, 0, 0, 0]),  # L = 4
    ("bad", "Lift", "failure", [0, 0, 0]),  # L = 3
    ("short", "Lift", "success", [0]),  # L = 1 < N
    ("mixed", "Stack", "success", [0, 0, 1, 1]),  # correction from t = 2
]
M = {"Lift": 10, "Stack": 10}


def test_advantages_on_hand_computed_episodes():
    values = np.array([-0.2, -0.15, -0.1, -0.05, -0.9, -0.8, -0.7, -0.01, -0.3, -0.2, -0.1, -0.05])
    table = advantage_table(_frames(EPISODES), values, M, n_step=2, chunk=2).to_pylist()
    ok = [r for r in table if r["episode_id"] == "ok"]
    # success, L = 4, M = 10: r = [-1, -1, -1, 0]; G = [-3, -2, -1, 0]; y = G / 20
    assert [r["reward"] for r in ok] == [-1, -1, -1, 0]
    assert [r["return"] for r in ok] == [-3, -2, -1, 0]
    assert [r["target"] for r in ok] == pytest.approx([-0.15, -0.1, -0.05, 0.0])
    # t = 0: Ghat = (-1 - 1) / 20 + V(s_2) = -0.1 - 0.1 = -0.2; A = -0.2 - (-0.2) = 0
    # t = 1: Ghat = -0.1 + V(s_3) = -0.15; A = -0.15 + 0.15 = 0
    # t = 2: no bootstrap (2 + 2 = L): Ghat = (-1 + 0) / 20 = -0.05; A = -0.05 + 0.1 = 0.05
    assert [r["nstep_return"] for r in ok] == pytest.approx([-0.2, -0.15, -0.05, 0.0])
    assert [r["advantage"] for r in ok] == pytest.approx([0.0, 0.0, 0.05, 0.05])
    assert [r["value_next"] for r in ok] == [pytest.approx(-0.1), pytest.approx(-0.05), None, None]
    assert [r["eligible"] for r in ok] == [True, True, True, False]  # t + H <= L
    bad = [r for r in table if r["episode_id"] == "bad"]
    # failure, L = 3: r = [-1, -1, -10]; t = 0: Ghat = -2/20 + V(s_2) = -0.1 - 0.7 = -0.8; A = 0.1
    assert [r["reward"] for r in bad] == [-1, -1, -10]
    assert [r["advantage"] for r in bad] == pytest.approx([0.1, -0.55 + 0.8, -0.5 + 0.7])
    short = [r for r in table if r["episode_id"] == "short"]
    assert short[0]["eligible"] is False and short[0]["nstep_return"] == 0.0  # r_0 = 0 (success)
    mixed = [r for r in table if r["episode_id"] == "mixed"]
    assert [r["eligible"] for r in mixed] == [True, False, True, False]  # chunk at t=1 crosses the break


def test_labels_top_fraction_per_task_experts_and_warning():
    table = advantage_table(_frames(EPISODES[:2]), np.array([-0.2, -0.15, -0.1, -0.05, -0.9, -0.8, -0.7]),
                            M, n_step=2, chunk=2)
    experts = pa.table({"episode_id": ["demo"], "task": ["Lift"], "t": pa.array([0], pa.int32())})
    labels, warnings = label_table(table, ["policy"] * table.num_rows, 0.3, experts)
    rows = labels.to_pylist()
    # eligible Lift chunks: ok t=0,1,2 (A = 0, 0, 0.05) and bad t=0,1 (A = 0.1, 0.25): ceil(0.3 * 5) = 2
    positive = [(r["episode_id"], r["t"]) for r in rows if r["label"] == "positive" and r["source"] == "critic"]
    assert sorted(positive) == [("bad", 0), ("bad", 1)]
    assert [r["label"] for r in rows if r["episode_id"] == "ok"] == ["negative", "negative", "negative", None]
    assert rows[-1] == {"episode_id": "demo", "task": "Lift", "t": 0, "advantage": None, "label": "positive",
                        "source": "expert"}
    assert warnings == []
    # the unlabelled BC control trains the same chunks, all under the null condition
    unlabelled, _ = label_table(table, ["policy"] * table.num_rows, 0.3, experts, unlabelled=True)
    assert [r["label"] for r in unlabelled.to_pylist()] == [None if r["label"] is None else "null" for r in rows]
    only_short = advantage_table(_frames(EPISODES[2:3]), np.array([-0.1]), M, n_step=2, chunk=2)
    labels, warnings = label_table(only_short, ["policy"], 0.3)
    assert labels["label"].to_pylist() == [None] and "Lift" in warnings[0]


def test_non_finite_critic_values_are_refused():
    with pytest.raises(NonFiniteValueError, match="episode bad"):
        advantage_table(_frames(EPISODES[:2]), np.array([0, 0, 0, 0, np.nan, 0, 0]), M, n_step=2, chunk=2)
