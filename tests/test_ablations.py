"""The ablation queue's commands and the table built from a real `dvc exp show --json` (DVC 3.67)."""

import copy
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import pytest
import yaml

from pave_core.config import compose_params_yaml, parse_params

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
spec = importlib.util.spec_from_file_location("ablations", ROOT / "scripts" / "ablations.py")
ablations = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ablations)


def test_every_ablation_setting_composes_into_valid_params():
    for entry in ablations.load_ablations("all"):
        parse_params(yaml.safe_load(compose_params_yaml(ROOT / "conf", entry["set"])), entry["name"])


def test_queue_commands_name_the_experiment_and_seed_every_trained_part():
    entry = {"name": "fm-only", "set": ["actor.lambda_local=0"], "rows": {"base": "FM only"}}
    (command,) = ablations.queue_commands([entry], [2], ["evaluate_base"])
    assert command == ["dvc", "exp", "run", "--queue", "-n", "fm-only-s2", "-S", "actor.lambda_local=0",
                       "-S", "actor.seed=2", "-S", "critic.seed=2", "-S", "collect_rollouts.seed=2", "evaluate_base"]


def test_a_profile_is_composed_first_and_names_the_experiment():
    entry = {"name": "blind", "set": ["actor.use_vision=false"], "rows": {"base": "blind"}}
    (command,) = ablations.queue_commands([entry], [0], [], profile="lift")
    assert command[:10] == ["dvc", "exp", "run", "--queue", "-n", "lift-blind-s0", "-S", "profile=lift",
                            "-S", "actor.use_vision=false"]
    assert yaml.safe_load(compose_params_yaml(ROOT / "conf", ["profile=lift", *entry["set"]]))["sim"]["tasks"] == ["Lift"]


def _exp_show():
    return json.loads((ROOT / "tests" / "data" / "dvc_exp_show.json").read_text())


def _runs(shown):
    return ablations.experiments(shown)


def _revs(shown):
    return [rev for baseline in shown for group in baseline.get("experiments") or [] for rev in group["revs"]]


def _with_e_s2_at_round_3(shown):
    """As if e-s2 had run 3 rounds and only its last evaluation, r3, were left."""
    (data,) = [rev["data"] for rev in _revs(shown) if rev.get("name") == "e-s2"]
    data["params"]["params.yaml"]["data"]["rounds"] = 3
    data["metrics"]["data/r3/metrics.json"] = data["metrics"].pop("data/r1/metrics.json")
    return shown


def test_a_failed_run_or_an_older_one_of_the_same_name_is_never_read():
    shown = _exp_show()
    (finished,) = [rev for rev in _revs(shown) if rev.get("name") == "e-s2"]
    older, failed = copy.deepcopy(finished), copy.deepcopy(finished)
    older["rev"], older["data"]["timestamp"] = "older", "2000-01-01T00:00:00"
    failed["rev"], failed["error"] = "failed", {"msg": "Experiment run failed", "type": ""}
    failed["data"]["timestamp"] = "2100-01-01T00:00:00"
    # baselines come newest commit first: the re-queued run's, then an older commit's with both
    group = {"revs": [older, failed]}
    shown = [*shown, {"rev": "oldcommit", "experiments": [group]}]
    assert _runs(shown)["e-s2"]["rev"] == finished["rev"]
    assert "e-s2" not in _runs([{"rev": "c", "experiments": [{"revs": [failed]}]}])

def test_tabulate_means_and_standard_deviations_over_seeds():
    shown = _exp_show()
    entry = {"name": "e", "set": [], "rows": {"base": "base row", "last": "last row"}}
    table = ablations.tabulate([entry, {"name": "missing", "set": [], "rows": {"base": "x"}}], _runs(shown), [1, 2])
    lines = table.splitlines()
    # experiments e-s1, e-s2: r0 mean 0.1 and 0.2, r1 (rounds = 1) 0.7 and 0.7, 50 Lift episodes each;
    # pooled 15 of 100 -> Wilson [9.3, 23.4], 70 of 100 -> [60.4, 78.1]
    assert lines[2] == "| base row | e (base) | 1, 2 | 15.0 ± 7.1 | 10.0 / 20.0 | 15.0 [9, 23] |"
    assert lines[3] == "| last row | e (round 1) | 1, 2 | 70.0 ± 0.0 | 70.0 / 70.0 | 70.0 [60, 78] |"
    assert lines[4].startswith("| x | missing (base) | — |")
    assert ablations.tabulate([entry], _runs(shown), [1, 2], kinds=("last",)).splitlines()[2:] == [lines[3]]


def test_tabulate_names_the_round_of_last_rows_and_shows_mixed_rounds():
    shown = _with_e_s2_at_round_3(_exp_show())
    entry = {"name": "e", "set": [], "rows": {"last": "last row"}}
    (row,) = ablations.tabulate([entry], _runs(shown), [1, 2]).splitlines()[2:]
    assert row.startswith("| last row | e (rounds 1, 3) | 1, 2 |")


def test_rounds_rows_read_every_round_and_show_the_seeds_that_reached_it():
    shown = _with_e_s2_at_round_3(_exp_show())  # round 1 has e-s1 alone, round 2 nobody
    entry = {"name": "e", "set": [], "rows": {"base": "base row", "last": "last row"}}
    lines = ablations.tabulate([entry], _runs(shown), [1, 2], kinds=("rounds",)).splitlines()[2:]
    assert lines == ["| base row | e (round 0) | 1, 2 | 15.0 ± 7.1 | 10.0 / 20.0 | 15.0 [9, 23] |",
                     "| last row | e (round 1) | 1 | 70.0 | 70.0 | 70.0 [56, 81] |",
                     "| last row | e (round 2) | — | — | — | — |",
                     "| last row | e (round 3) | 2 | 70.0 | 70.0 | 70.0 [56, 81] |"]


def test_a_tag_names_the_queued_experiments_and_the_table_reads_those():
    entry = {"name": "full", "set": [], "rows": {"base": "base row"}}
    (command,) = ablations.queue_commands([entry], [1], ["evaluate@3"], common=["rounds=3"], tag="rounds3")
    assert command[4:8] == ["-n", "full-rounds3-s1", "-S", "rounds=3"]
    shown = _exp_show()
    (rev,) = [rev for rev in _revs(shown) if rev.get("name") == "e-s1"]
    rev["name"] = "e-t-s1"
    entry = {"name": "e", "set": [], "rows": {"base": "base row"}}
    assert ablations.tabulate([entry], _runs(shown), [1, 2], tags=["t"]).splitlines()[2] == \
        "| base row | e-t (base) | 1 | 10.0 | 10.0 | 10.0 [4, 21] |"
    # several tags: one row each, the untagged e-s2 under None
    rows = ablations.tabulate([entry], _runs(shown), [1, 2], tags=["t", None]).splitlines()[2:]
    assert [row.split(" | ")[1] for row in rows] == ["e-t (base)", "e (base)"]


def test_unknown_set_is_refused():
    with pytest.raises(SystemExit, match="no ablation set 'nope'"):
        ablations.load_ablations("nope")


def test_only_picks_named_ablations_and_refuses_unknown_names():
    assert [e["name"] for e in ablations.load_ablations("all", ["unlabelled-bc", "full"])] == ["full", "unlabelled-bc"]
    with pytest.raises(SystemExit, match="set 'core' has no ablation named unlabelled-bc"):
        ablations.load_ablations("core", ["full", "unlabelled-bc"])


def test_common_settings_come_before_the_ablation_own():
    entry = {"name": "full", "set": ["actor.lambda_mh=0"], "rows": {"last": "x"}}
    (command,) = ablations.queue_commands([entry], [0], ["evaluate@1"], common=["rounds=1"])
    assert command[6:10] == ["-S", "rounds=1", "-S", "actor.lambda_mh=0"] and command[-1] == "evaluate@1"


def test_dev_tuning_runs_evaluate_on_dev_and_say_so_in_their_names():
    entry = {"name": "full", "set": [], "rows": {"last": "x"}}
    (command,) = ablations.queue_commands([entry], [1], [], tag="t", split="dev")
    assert command[5] == "full-dev-t-s1" and "evaluate.split=dev" in command
    (held_out,) = ablations.queue_commands([entry], [1], [])
    assert not any("evaluate.split" in arg for arg in held_out)


def _outcomes(successes: list[int]) -> dict:
    return {"Lift": {str(3_000_000 + i): v for i, v in enumerate(successes)}}


def _run(rounds_outcomes: list[list[int]]) -> dict:
    metrics = {f"data/r{r}/metrics.json": {"mean_success_rate": sum(o) / len(o), "success_rate": {"Lift": sum(o) / len(o)},
                                           "episodes": {"Lift": len(o)}} for r, o in enumerate(rounds_outcomes)}
    return {"params": {"rounds": len(rounds_outcomes) - 1}, "metrics": metrics,
            "outcomes": {f"data/r{r}/outcomes.json": _outcomes(o) for r, o in enumerate(rounds_outcomes)}}


def test_against_a_control_pairs_the_same_episodes_and_clusters_by_seed():
    runs = {"pave-s0": _run([[0, 0, 1, 1], [1, 1, 1, 1]]), "pave-s1": _run([[0, 0, 0, 1], [1, 0, 1, 1]]),
            "bc-s0": _run([[0, 0, 1, 1], [1, 0, 1, 1]]), "bc-s1": _run([[0, 0, 0, 1], [1, 0, 1, 1]])}
    pave = {"name": "pave", "set": [], "rows": {"last": "PAVE"}}
    (row,) = ablations.tabulate([pave], runs, [0, 1], kinds=("last",), against="bc").splitlines()[2:]
    # seed 0: d = 0, 1, 0, 0; seed 1: d = 0, 0, 0, 0: mean 1/8; cluster sums of d - 1/8: 0.5, -0.5 ->
    # se = sqrt(2 / 1 * (0.25 + 0.25) / 8^2) = 0.125
    assert row.endswith("| +12.5 ± 12.5 (1.0 SE) |")
    (row,) = ablations.tabulate([pave], runs, [0, 1], kinds=("last",), against="base").splitlines()[2:]
    # against its own base: seed 0 d = 1, 1, 0, 0; seed 1 d = 1, 0, 1, 0: mean 0.5, cluster sums 0, 0,
    # so the states-paired error: sqrt(8 x 0.25 / (8 x 7)) = 0.189
    assert row.endswith("| +50.0 ± 18.9 (2.6 SE) |")
    # against itself queued without the tag: the bc runs stand in as pave's untagged ones
    tagged = {"pave-x8-s0": runs["pave-s0"], "pave-x8-s1": runs["pave-s1"],
              "pave-s0": runs["bc-s0"], "pave-s1": runs["bc-s1"]}
    (row,) = ablations.tabulate([pave], tagged, [0, 1], kinds=("last",), tags=["x8"],
                                against="untagged").splitlines()[2:]
    assert row.startswith("| PAVE | pave-x8 (round 1) |") and row.endswith("| +12.5 ± 12.5 (1.0 SE) |")
    # --against-tag k1: the same ablation under another tag is the control
    other = {"pave-x8-s0": runs["pave-s0"], "pave-x8-s1": runs["pave-s1"],
             "pave-k1-s0": runs["bc-s0"], "pave-k1-s1": runs["bc-s1"]}
    header, _, row = ablations.tabulate([pave], other, [0, 1], kinds=("last",), tags=["x8"], against="untagged",
                                        untagged="k1").splitlines()
    assert header.endswith("| vs the same as k1: points ± s.e. (seed-clustered) |")
    assert row.endswith("| +12.5 ± 12.5 (1.0 SE) |")
    # `--tag '' x8` on held out: the '' row is the untagged control itself
    tags = [ablations.split_tag("heldout", tag) for tag in ("", "x8")]
    untagged_row, _ = ablations.tabulate([pave], tagged, [0, 1], kinds=("last",), tags=tags, against="untagged",
                                         untagged=ablations.split_tag("heldout", None)).splitlines()[2:]
    assert untagged_row.startswith("| PAVE | pave (round 1) |") and untagged_row.endswith("| reference |")
    # the control's own row says so, not +0.0 ± 0.0
    bc = {"name": "bc", "set": [], "rows": {"last": "BC"}}
    (row,) = ablations.tabulate([bc], runs, [0, 1], kinds=("last",), against="bc").splitlines()[2:]
    assert row.endswith("| reference |")


def test_conditions_and_diagnostics_tables_from_their_metrics():
    conditions = {"conditions": {c: {"mean_success_rate": r} for c, r in (("positive", 0.75), ("null", 0.5),
                                                                             ("negative", 0.25))}}
    runs = {"e-s0": {"params": {"rounds": 1}, "metrics": {"data/r1/conditions.json": conditions, "data/r1/diagnostics.json": {
        "tasks": {"Lift": {"successes": 3, "episodes": 4, "auc_advantage_in_sample": 0.5, "auc_advantage_cross_fit": 0.9,
                           "auc_value_s0_cross_fit": None, "auc_positive_label": 0.75}}}},
        "outcomes": {"data/r1/condition_outcomes.json": {"positive": _outcomes([1, 1, 1, 0]), "null": _outcomes([1, 1, 0, 0]),
                                                         "negative": _outcomes([1, 0, 0, 0])}}}}
    entry = {"name": "e", "set": [], "rows": {"last": "x"}}
    (row,) = ablations.tabulate_conditions([entry], runs, [0]).splitlines()[2:]
    # one seed: the states-paired error; positive - null d = 0, 0, 1, 0: sqrt(0.75 / (4 x 3)) = 0.25;
    # positive - negative d = 0, 1, 1, 0: sqrt(1 / 12) = 0.289
    one_seed = "(1 seed: states paired, not clustered)"
    assert row == f"| e | 1 | 0 | 75.0 | 50.0 | 25.0 | +25.0 ± 25.0 {one_seed} | +50.0 ± 28.9 {one_seed} |"
    (row,) = ablations.tabulate_diagnostics([entry], runs, [0]).splitlines()[2:]
    assert row == "| e | 1 | Lift | 0 | 3/4 | — | 0.50 | 0.90 | — | — | 0.75 |"  # written before starts were counted
    runs["e-s0"]["metrics"]["data/r1/diagnostics.json"]["tasks"]["Lift"] |= {
        "starts": 2, "starts_with_both_outcomes": 1, "auc_advantage_cross_fit_within_start": 0.25}
    (row,) = ablations.tabulate_diagnostics([entry], runs, [0]).splitlines()[2:]
    assert row == "| e | 1 | Lift | 0 | 3/4 | 1/2 | 0.50 | 0.90 | 0.25 | — | 0.75 |"


def test_write_replaces_only_its_block_and_refuses_an_unknown_one(tmp_path):
    page = tmp_path / "results.md"
    page.write_text("# Results\n\n<!-- BEGIN generated:t -->\nold\n<!-- END generated:t -->\n\nprose\n")
    snapshot = tmp_path / "s.json"
    snapshot.write_text(json.dumps({"experiments": _runs(_exp_show())}))
    argv = ["tabulate", "--set", "core", "--only", "full", "--from", str(snapshot), "--write", str(page), "--block", "t"]
    ablations.main(argv)
    text = page.read_text()
    assert text.startswith("# Results\n\n<!-- BEGIN generated:t -->\n`python scripts/ablations.py tabulate")
    assert "| row | experiment |" in text and "old" not in text and text.endswith("\nprose\n")
    with pytest.raises(SystemExit, match="no block 'nope'"):
        ablations.main(argv[:-1] + ["nope"])


def test_tabulate_reads_several_snapshots_and_refuses_two_records_of_one_name(tmp_path):
    runs = _runs(_exp_show())
    (first, *rest) = sorted(runs)
    one, two = tmp_path / "one.json", tmp_path / "two.json"
    one.write_text(json.dumps({"experiments": {first: runs[first]}}))
    two.write_text(json.dumps({"experiments": {name: runs[name] for name in rest}}))
    assert ablations.merged_snapshots([one, two]) == runs
    two.write_text(json.dumps({"experiments": {first: {**runs[first], "metrics": {}}}}))
    with pytest.raises(SystemExit, match=f"{two}: experiment {first} differs"):
        ablations.merged_snapshots([one, two])


STATUS = """Task     Name                                  Created       Status
981add8  evolve-oracle-labels-dev-s1           11:22 PM      Running
90b8ed2  enc-fm-local-s1                       Sep 19, 2024  Queued
5f333a5                                        11:31 PM      Queued
8c6cc5b  evolve-full-dev-s0                    05:58 PM      Failed

Worker status: 0 active, 0 idle
"""


def test_queue_state_reads_names_by_the_header_columns():
    assert ablations.queue_state(STATUS) == {"Running": ["evolve-oracle-labels-dev-s1"],
                                             "Queued": ["enc-fm-local-s1", "5f333a5"],
                                             "Failed": ["evolve-full-dev-s0"]}
    assert ablations.queue_state("") == {}


def test_drain_restarts_workers_that_exit_with_tasks_queued_and_reports_a_failure():
    row = "{id:<9}{name:<14}11:22 PM  {status}"
    header = "Task     Name          Created   Status"

    def status_text(*rows):
        return "\n".join([header, *(row.format(id=f"t{i}", name=n, status=s) for i, (n, s) in enumerate(rows))])

    old_failure = ("old", "Failed")  # failed before drain began: not this drain's failure
    polls = iter([
        status_text(old_failure, ("a", "Queued"), ("b", "Queued"), ("c", "Queued")),  # start 2 workers
        status_text(old_failure, ("a", "Running"), ("b", "Running"), ("c", "Queued")),  # 2 running: no start
        status_text(old_failure, ("a", "Success"), ("b", "Success"), ("c", "Queued")),  # workers gone: start
        status_text(old_failure, ("a", "Success"), ("b", "Success"), ("c", "Failed")),
    ])
    starts, said = [], []
    code = ablations.drain(2, status=lambda: next(polls), start=starts.append, sleep=lambda s: None,
                           say=said.append)
    assert starts == [2, 2]
    assert code == 1 and said[-1].startswith("failed: c ")
    assert any("2 running (a, b), 1 queued" in line for line in said)


def test_drain_returns_zero_when_everything_it_ran_succeeded():
    done = "Task  Name  Created  Status\nt1    a     11:22 PM  Success\nt0    old   11:20 PM  Failed\n"
    assert ablations.drain(2, status=lambda: done, start=lambda n: pytest.fail("nothing to start"),
                           sleep=lambda s: None, say=lambda line: None) == 0


def test_starting_workers_does_not_wait_for_them(tmp_path, monkeypatch):
    # a `dvc` whose worker outlives it holding the stdout it inherited, as `dvc queue start` does
    fake = tmp_path / "dvc"
    fake.write_text("#!/bin/sh\nsleep 60 &\necho started\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}:{os.environ['PATH']}")
    began = time.monotonic()
    ablations._dvc_queue_start(2)
    assert time.monotonic() - began < 30
