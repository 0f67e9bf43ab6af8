"""advantages.parquet and labels.parquet on hand-computed episodes (N = H = 2 to keep them small)."""

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pave_core.episodes.manifest import write_parquet
from pave_core.labels import NonFiniteValueError, advantage_table, label_table


def _frames(episodes, behaviours=None):
    """Frames of (id, task, outcome, segments) episodes; segment 0 is the policy, 1 a correction;
    ``behaviours``: each episode's classified strategy (default direct)."""
    rows = []
    for episode_id, task, outcome, segments in episodes:
        for t, segment in enumerate(segments):
            rows.append({"episode_id": episode_id, "task": task, "t": t, "length": len(segments),
                         "outcome": outcome, "segment": segment, "behaviour": (behaviours or {}).get(episode_id, "direct"),
                         "action_source": "correction" if segment else "policy"})
    return pa.Table.from_pylist(rows)


def _values(values):
    """The same critic values in-sample and cross-fitted (the tables' arithmetic is the same)."""
    return {"in_sample": np.asarray(values), "cross_fit": np.asarray(values) - 0.01}


EPISODES = [
    ("ok", "Lift", "success", [0, 0, 0, 0]),  # L = 4
    ("bad", "Lift", "failure", [0, 0, 0]),  # L = 3
    ("short", "Lift", "success", [0]),  # L = 1 < N
    ("mixed", "Stack", "success", [0, 0, 1, 1]),  # correction from t = 2
]
M = {"Lift": 10, "Stack": 10}


def test_advantages_on_hand_computed_episodes():
    values = np.array([-0.2, -0.15, -0.1, -0.05, -0.9, -0.8, -0.7, -0.01, -0.3, -0.2, -0.1, -0.05])
    table = advantage_table(_frames(EPISODES), _values(values), M, n_step=2, chunk=2).to_pylist()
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
    assert [r["action_source"] for r in mixed] == ["policy", "policy", "correction", "correction"]
    # both scorings are kept: a constant shift of every V leaves A unchanged except where no bootstrap
    assert [r["advantage_in_sample"] for r in ok] == pytest.approx([0.0, 0.0, 0.05, 0.05])
    assert [r["advantage_cross_fit"] for r in ok] == pytest.approx([0.0, 0.0, 0.06, 0.06])
    assert [r["value_cross_fit"] for r in ok] == pytest.approx([-0.21, -0.16, -0.11, -0.06])
    scored_cross_fit = advantage_table(_frames(EPISODES), _values(values), M, n_step=2, chunk=2, scoring="cross_fit")
    assert scored_cross_fit["advantage"].to_pylist() == scored_cross_fit["advantage_cross_fit"].to_pylist()


def _lift_table():
    return advantage_table(_frames(EPISODES[:2]), _values([-0.2, -0.15, -0.1, -0.05, -0.9, -0.8, -0.7]),
                           M, n_step=2, chunk=2)


EXPERTS = pa.table({"episode_id": ["demo"], "task": ["Lift"], "t": pa.array([0], pa.int32())})


def test_labels_top_fraction_per_task_experts_and_warning():
    labels, warnings = label_table(_lift_table(), 0.3, EXPERTS)
    rows = labels.to_pylist()
    # eligible Lift chunks: ok t=0,1,2 (A = 0, 0, 0.05) and bad t=0,1 (A = 0.1, 0.25): ceil(0.3 * 5) = 2
    positive = [(r["episode_id"], r["t"]) for r in rows if r["label"] == "positive" and r["source"] == "critic"]
    assert sorted(positive) == [("bad", 0), ("bad", 1)]
    assert [r["label"] for r in rows if r["episode_id"] == "ok"] == ["negative", "negative", "negative", "no_action"]
    assert rows[-1] == {"episode_id": "demo", "task": "Lift", "t": 0, "advantage": None, "label": "positive",
                        "source": "expert"}
    assert warnings == []
    only_short = advantage_table(_frames(EPISODES[2:3] + [("f", "Lift", "failure", [0])]), _values([-0.1, -0.5]), M,
                                 n_step=2, chunk=2)
    labels, warnings = label_table(only_short, 0.3)
    assert labels["label"].to_pylist() == ["no_action", "no_action"] and "Lift" in warnings[0]


def test_control_modes_label_the_same_chunks_differently():
    table = _lift_table()
    critic = [r["label"] for r in label_table(table, 0.3, EXPERTS)[0].to_pylist()]
    modes = {mode: [r["label"] for r in label_table(table, 0.3, EXPERTS, mode=mode)[0].to_pylist()]
             for mode in ("unlabelled", "success_filtered", "oracle")}
    # rows: ok t=0..3 (success; t=3 ineligible), bad t=0..2 (failure; t=2 ineligible), then the demo
    assert modes["unlabelled"] == [label if label == "no_action" else "null" for label in critic]
    assert modes["success_filtered"] == ["null", "null", "null", "no_action", "no_action", "no_action", "no_action",
                                         "null"]
    assert modes["oracle"] == ["positive"] * 3 + ["no_action"] + ["negative"] * 2 + ["no_action", "positive"]
    demos_null = [r["label"] for r in label_table(table, 0.3, EXPERTS, mode="oracle", demo_label="null")[0].to_pylist()]
    assert demos_null == modes["oracle"][:-1] + ["null"]


def test_critic_demo_labels_rank_demonstration_chunks_against_the_rollouts():
    # the rollouts' positives are bad t=0, 1 (A = 0.1, 0.25): a demonstration chunk needs A of 0.1 or more
    demos = pa.table({"episode_id": ["d"] * 3 + ["e"], "task": ["Lift"] * 4, "t": pa.array([0, 1, 2, 0], pa.int32())})
    demo_advantages = pa.table({"episode_id": ["d"] * 3 + ["e"], "t": [0, 1, 2, 0], "advantage": [0.12, 0.05, None, 0.3],
                                "eligible": [True, True, False, True]})
    labels, warnings = label_table(_lift_table(), 0.3, demos, demo_label="critic", demo_advantages=demo_advantages)
    # d t=2 has no advantage (its last steps): positive, as the paper labels demonstrations
    assert labels["label"].to_pylist()[-4:] == ["positive", "negative", "positive", "positive"] and warnings == []
    assert labels["label"].to_pylist()[:-4] == label_table(_lift_table(), 0.3, demos)[0]["label"].to_pylist()[:-4]
    with pytest.raises(ValueError, match="mode 'critic'"):
        label_table(_lift_table(), 0.3, demos, mode="oracle", demo_label="critic", demo_advantages=demo_advantages)
    with pytest.raises(ValueError, match="demonstration e t=0: no advantage"):
        label_table(_lift_table(), 0.3, demos, demo_label="critic", demo_advantages=demo_advantages.slice(0, 3))


def test_oracle_strategy_labels_direct_chunks_positive_whatever_their_outcome():
    # ok succeeded by a detour, bad failed the direct way: the known answer is the strategy, not the outcome
    table = advantage_table(_frames(EPISODES[:2], {"ok": "detour", "bad": "direct"}),
                            _values([-0.2, -0.15, -0.1, -0.05, -0.9, -0.8, -0.7]), M, n_step=2, chunk=2)
    assert table["behaviour"].to_pylist() == ["detour"] * 4 + ["direct"] * 3
    demos = pa.table({"episode_id": ["d0", "d1", "d2"], "task": ["Lift"] * 3, "t": pa.array([0, 0, 0], pa.int32()),
                      "strategy": ["direct", "hasty", "detour"]})
    labels = [r["label"] for r in label_table(table, 0.3, demos, mode="oracle_strategy")[0].to_pylist()]
    assert labels == ["negative"] * 3 + ["no_action"] + ["positive"] * 2 + ["no_action"] + ["positive", "negative", "negative"]
    demos_null = label_table(table, 0.3, demos, mode="oracle_strategy", demo_label="null")[0]
    assert demos_null["label"].to_pylist()[-3:] == ["null"] * 3


def test_a_task_without_outcome_variance_is_trained_under_null_unless_asked():
    both_fail = [("a", "Lift", "failure", [0, 0, 0]), ("b", "Lift", "failure", [0, 0, 0, 1, 1])]
    table = advantage_table(_frames(both_fail), _values(np.linspace(-0.9, -0.5, 8)), M, n_step=2, chunk=2)
    labels, warnings = label_table(table, 0.3)
    # a: t=0,1 eligible, t=2 too short; b: policy t=0,1 eligible, t=2 crosses the break, t=3-4 corrections
    assert labels["label"].to_pylist() == ["null", "null", "no_action", "null", "null", "no_action", "positive",
                                           "positive"]
    assert len(warnings) == 1 and "every one of its 2 pooled episodes failed" in warnings[0]
    ranked, warnings = label_table(table, 0.3, rank_without_variance=True)
    assert set(ranked["label"].to_pylist()[:4]) - {"no_action"} == {"positive", "negative"} and warnings == []


def test_non_finite_critic_values_are_refused():
    with pytest.raises(NonFiniteValueError, match="episode bad"):
        advantage_table(_frames(EPISODES[:2]), _values([0, 0, 0, 0, np.nan, 0, 0]), M, n_step=2, chunk=2)


def test_a_polars_read_of_the_labels_tells_null_from_no_action(tmp_path):
    # success_filtered gives both kinds in one task: chunks trained under null, and chunks that train no action
    labels, _ = label_table(_lift_table(), 0.3, EXPERTS, mode="success_filtered")
    write_parquet(labels, tmp_path / "labels.parquet")
    counts = pl.read_parquet(tmp_path / "labels.parquet").group_by("task", "label").len().sort("label")
    printed = str(counts.select("task", "label")).split("╞")[1].splitlines()[1:-1]  # the rows under the header
    assert len(printed) == len(set(printed)) == 2, "\n".join(printed)
    assert counts.select("label", "len").rows() == [("no_action", 4), ("null", 4)]
