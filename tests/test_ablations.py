"""The ablation queue's commands and the table built from a real `dvc exp show --json` (DVC 3.67)."""

import importlib.util
import json
from pathlib import Path

import pytest
import yaml

from pave_core.config import compose_params_yaml, parse_params

ROOT = Path(__file__).resolve().parents[1]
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


def _revs(shown):
    return [rev for baseline in shown for group in baseline.get("experiments") or [] for rev in group["revs"]]


def _with_e_s2_at_round_3(shown):
    """As if e-s2 had run 3 rounds and only its last evaluation, r3, were left."""
    (data,) = [rev["data"] for rev in _revs(shown) if rev.get("name") == "e-s2"]
    data["params"]["params.yaml"]["data"]["rounds"] = 3
    data["metrics"]["data/r3/metrics.json"] = data["metrics"].pop("data/r1/metrics.json")
    return shown


def test_tabulate_means_and_standard_deviations_over_seeds():
    shown = _exp_show()
    entry = {"name": "e", "set": [], "rows": {"base": "base row", "last": "last row"}}
    table = ablations.tabulate([entry, {"name": "missing", "set": [], "rows": {"base": "x"}}], shown, [1, 2])
    lines = table.splitlines()
    # experiments e-s1, e-s2: r0 mean 0.1 and 0.2, r1 (rounds = 1) 0.7 and 0.7
    assert lines[2] == "| base row | e (base) | 1, 2 | 15.0 ± 7.1 | 10.0 / 20.0 | 15.0 ± 7.1 |"
    assert lines[3] == "| last row | e (round 1) | 1, 2 | 70.0 ± 0.0 | 70.0 / 70.0 | 70.0 ± 0.0 |"
    assert lines[4].startswith("| x | missing (base) | — |")
    assert ablations.tabulate([entry], shown, [1, 2], kinds=("last",)).splitlines()[2:] == [lines[3]]


def test_tabulate_names_the_round_of_last_rows_and_shows_mixed_rounds():
    shown = _with_e_s2_at_round_3(_exp_show())
    entry = {"name": "e", "set": [], "rows": {"last": "last row"}}
    (row,) = ablations.tabulate([entry], shown, [1, 2]).splitlines()[2:]
    assert row.startswith("| last row | e (rounds 1, 3) | 1, 2 |")


def test_rounds_rows_read_every_round_and_show_the_seeds_that_reached_it():
    shown = _with_e_s2_at_round_3(_exp_show())  # round 1 has e-s1 alone, round 2 nobody
    entry = {"name": "e", "set": [], "rows": {"base": "base row", "last": "last row"}}
    lines = ablations.tabulate([entry], shown, [1, 2], kinds=("rounds",)).splitlines()[2:]
    assert lines == ["| base row | e (round 0) | 1, 2 | 15.0 ± 7.1 | 10.0 / 20.0 | 15.0 ± 7.1 |",
                     "| last row | e (round 1) | 1 | 70.0 | 70.0 | 70.0 |",
                     "| last row | e (round 2) | — | — | — | — |",
                     "| last row | e (round 3) | 2 | 70.0 | 70.0 | 70.0 |"]


def test_a_tag_names_the_queued_experiments_and_the_table_reads_those():
    entry = {"name": "full", "set": [], "rows": {"base": "base row"}}
    (command,) = ablations.queue_commands([entry], [1], ["evaluate@3"], common=["rounds=3"], tag="rounds3")
    assert command[4:8] == ["-n", "full-rounds3-s1", "-S", "rounds=3"]
    shown = _exp_show()
    (rev,) = [rev for rev in _revs(shown) if rev.get("name") == "e-s1"]
    rev["name"] = "e-t-s1"
    entry = {"name": "e", "set": [], "rows": {"base": "base row"}}
    assert ablations.tabulate([entry], shown, [1, 2], tag="t").splitlines()[2] == \
        "| base row | e (base) | 1 | 10.0 | 10.0 | 10.0 |"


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
