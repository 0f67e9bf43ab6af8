"""scripts/choices.py: the choices regime's behaviour table pools seeds on paired states."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
spec = importlib.util.spec_from_file_location("choices", ROOT / "scripts" / "choices.py")
choices = importlib.util.module_from_spec(spec)
spec.loader.exec_module(choices)


def _entry(seed: int, positive: list, negative: list) -> dict:
    # an entry snapshotted before the mix recorded its return shows none
    mix = {"direct": {"share": 0.5, "success": 1.0, "return": -30.0}, "hasty": {"share": 0.5, "success": 0.5}}
    base = {"0": [1, 40, "direct"], "1": [0, 120, "hasty"]}
    return {"seed": seed, "split": "dev", "guidance": 1.0, "relabel": {"mode": "oracle_strategy", "demo_label": None},
            "task": "Lift", "demos": mix, "rollouts": mix,
            "labels": {"positive_share_by_behaviour": {"direct": {"chunks": 10, "positive_share": 0.9}},
                       "auc_advantage_in_sample_direct": 0.95, "auc_advantage_cross_fit_direct": None},
            "arms": {"base": base, "positive": dict(zip("01", positive)), "null": base,
                     "negative": dict(zip("01", negative))}}


def test_the_table_pools_seeds_and_pairs_conditions_on_states():
    direct, slow, failed = [1, 30, "direct"], [1, 70, "detour"], [0, 120, "hasty"]
    entries = {"oracle@s0": _entry(0, [direct, direct], [slow, failed]),
               "oracle@s1": _entry(1, [direct, slow], [failed, failed])}
    lines = choices.behaviour_table(entries).splitlines()
    assert lines[2] == "| oracle (dev, 1) | 0, 1 | demonstrations (by strategy) | — | 75.0 | — | 50.0 | 0.0 | 50.0 | 0.0 | |"
    # positive: 4 episodes, all successful, 3 direct (30 steps) and 1 detour (70): mean 40 steps
    assert "| | | round 1, positive | 4 | 100.0 | 40.0 | 75.0 | 25.0 | 0.0 | 0.0 | 100.0, 100.0 / 100.0, 50.0 |" in lines
    assert "| | | round 1, negative | 4 | 25.0 | 70.0 | 0.0 | 25.0 | 75.0 | 0.0 | 50.0, 0.0 / 0.0, 0.0 |" in lines
    # success differences by (seed, state): 0, 1 | 1, 1 -> +75; direct: 1, 1 | 1, 0 -> +75; clustered by seed
    difference = next(line for line in lines if line.startswith("| | | positive − negative"))
    assert difference.startswith("| | | positive − negative (s.e. clustered by seed) | 4 | +75.0 ± ")
    assert " | — | +75.0 ± " in difference
    # s0's labels carry the opening chunks' figures; s1's, snapshotted before them, show none
    entries["oracle@s0"]["labels"] |= {"opening_positive_share_by_behaviour": {"hasty": {"chunks": 4, "positive_share": 0.25}},
                                       "auc_opening_advantage_cross_fit_direct": 0.8125,
                                       "auc_opening_advantage_cross_fit_hasty": 0.1}
    labels = choices.labels_table(entries).splitlines()
    assert labels[2] == ("| oracle@s0 | 0 | oracle_strategy | mode | 50.0 (100.0; -30.0) / — / 50.0 (50.0; —) / — "
                         "| 90.0% of 10 / — / — / — | 0.950 / — | — / — / 25.0% of 4 / — | 0.812 / 0.100 | — |")
    assert labels[3].endswith("| 90.0% of 10 / — / — / — | 0.950 / — | — / — / — / — | — / — | — |")
    entries["oracle@s0"]["labels"] |= {"demo_positive_share_by_behaviour": {"direct": {"chunks": 8, "positive_share": 0.75}},
                                       "demo_opening_positive_share_by_behaviour": {"direct": {"chunks": 2, "positive_share": 0.5}}}
    assert choices.labels_table(entries).splitlines()[2].endswith(
        "| 75.0% of 8 / — / — / —; 50.0% of 2 / — / — / — |")


def test_the_mix_gives_each_behaviour_its_mean_return_under_the_paper_s_reward(tmp_path):
    import polars as pl
    manifest = tmp_path / "manifest.parquet"
    pl.DataFrame({"behaviour": ["direct", "direct", "detour"], "outcome": ["success", "failure", "success"],
                  "length": [41, 120, 71]}).write_parquet(manifest)
    mix = choices._mix(manifest, "behaviour", horizon=120)
    # a success of L steps returns -(L - 1); a failure -(L - 1) - 120: (-40 - 239) / 2 for direct
    assert mix == {"detour": {"share": 0.3333, "success": 1.0, "return": -70.0},
                   "direct": {"share": 0.6667, "success": 0.5, "return": -139.5}}


def test_two_runs_compare_on_shared_states_and_steps_where_both_succeed():
    direct, slow, failed = [1, 30, "direct"], [1, 70, "detour"], [0, 120, "hasty"]
    entries = {"pave@s0": _entry(0, [direct, direct], [failed, failed]),
               "bc@s0": _entry(0, [slow, failed], [failed, failed])}
    rows = choices.comparison_table(entries, [("pave:positive", "bc:positive")]).splitlines()
    # success 1-1, 1-0 -> +50; direct 1-0, 1-0 -> +100; steps on state 0 only: 30 - 70
    assert rows[2].startswith("| pave:positive − bc:positive (dev) | 2 | +50.0 ± ")
    assert "| +100.0 ± " in rows[2] and rows[2].endswith("| 1, -40.0 ± — |")
    # one seed: the states-paired error, sqrt(sum (d - mean)^2 / (n (n - 1))) of (0, 100) -> 50
    assert rows[2].startswith("| pave:positive − bc:positive (dev) | 2 | +50.0 ± 50.0 |")


def test_a_run_without_the_base_actor_s_evaluation_has_no_base_rows():
    # a workspace that re-ran only round 1's evaluation at another guidance keeps no base arm
    direct = [1, 30, "direct"]
    entry = _entry(0, [direct, direct], [direct, direct])
    entry["arms"] = {"positive": entry["arms"]["positive"]}
    lines = choices.behaviour_table({"oracle-w3@s0": entry}).splitlines()
    assert any(line.startswith("| | | round 1, positive | 2 | 100.0 |") for line in lines)
    assert not any("base actor |" in line or "− base actor" in line for line in lines)


def test_first_grasps_by_group_show_shared_demonstrations_once():
    demos = {"direct success": [[1.0, -4.0], [1.0, -4.0]]}
    entries = {f"oracle@s{seed}": {**_entry(seed, [], []), "grasps": {
        "demos": demos, "rollouts": {"direct failure": [[10.0, 2.0], [20.0, 4.0], [30.0 + seed, 6.0]]}}}
        for seed in (0, 1)}
    # a run that shares seed 0's base rollouts (the same stages before relabel@1) adds no rows
    entries["pave@s0"] = {**entries["oracle@s0"], "relabel": {"mode": "critic", "demo_label": None}}
    rows = choices.grasps_table(entries).splitlines()
    assert rows[2] == "| 0 (oracle@s0) | demonstrations (every seed's) | direct success | 2 | 1 (1) | -4 |"
    # median 20; 90th percentile by linear interpolation: 20 + 0.8 * 10 = 28
    assert rows[3] == "| 0 (oracle@s0) | base actor's round-1 rollouts | direct failure | 3 | 20 (28) | 4 |"
    assert rows[4].startswith("| 1 (oracle@s1) | base actor's round-1 rollouts |") and len(rows) == 5
