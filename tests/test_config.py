import pytest
import yaml

from pave_core.config import ConfigError, config_hash, load_params, parse_params
from pave_core.episodes.splits import init_state_ids


def _error(raw):
    with pytest.raises(ConfigError) as info:
        parse_params(raw, "params.yaml")
    return str(info.value)


def test_repo_params_validate():
    load_params("params.yaml")


def test_unknown_key_is_named():
    assert _error({"collect_demo": {"episodes_per_tsk": 3}}) == \
        "params.yaml: collect_demo.episodes_per_tsk: unknown key"
    assert _error({"colect_demo": {}}).startswith("params.yaml: colect_demo: unknown key")


def test_wrong_type_and_out_of_range_are_named():
    assert _error({"sim": {"image_size": "big"}}).startswith("params.yaml: sim.image_size:")
    message = _error({"collect_demo": {"workers": 0}})
    assert message.startswith("params.yaml: collect_demo.workers:") and "0" in message


def test_unknown_task_is_named():
    message = _error({"sim": {"tasks": ["Lift", "Lfit"]}})
    assert message.startswith("params.yaml: sim.tasks: unknown task 'Lfit'") and "PickPlaceCan" in message
    assert "Lfit" in _error({"sim": {"horizon": {"Lfit": 10}}})


def test_curriculum_needs_both_settings_known_trained_tasks_and_a_second_phase():
    assert parse_params({"actor": {"curriculum_tasks": ["Stack"], "curriculum_steps": 10}}).actor.curriculum_steps == 10
    assert parse_params({"actor": {"curriculum_tasks": [], "curriculum_steps": 0}}).actor.curriculum_tasks == []
    assert "go together" in _error({"actor": {"curriculum_tasks": []}})
    assert "go together" in _error({"actor": {"curriculum_steps": 0}})
    assert "must be below steps" in _error({"actor": {"curriculum_steps": 10000}})
    assert "unknown task 'Lfit'" in _error({"actor": {"curriculum_tasks": ["Lfit"], "curriculum_steps": 10}})
    message = _error({"sim": {"tasks": ["Lift"]}, "actor": {"curriculum_tasks": ["Stack"], "curriculum_steps": 10}})
    assert "['Stack'] are not in sim.tasks" in message
    # the default curriculum puts Lift first: a task list without Lift says how to turn it off
    assert "actor.curriculum_tasks=[]" in _error({"sim": {"tasks": ["Stack"]}})


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="params file not found"):
        load_params(tmp_path / "none.yaml")
    (tmp_path / "p.yaml").write_text("sim: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_params(tmp_path / "p.yaml")


def test_hash_covers_exactly_the_sections_read(tmp_path):
    base = parse_params({})
    more_demos = parse_params({"collect_demo": {"episodes_per_task": 7}})
    assert config_hash(base, ["sim"]) == config_hash(more_demos, ["sim"])
    assert config_hash(base, ["sim", "collect_demo"]) != config_hash(more_demos, ["sim", "collect_demo"])
    # defaults written out or left implicit hash the same
    explicit = parse_params(yaml.safe_load("sim: {image_size: 64}"))
    assert config_hash(base, ["sim"]) == config_hash(explicit, ["sim"])


def test_the_paper_execution_horizon_and_n_tied_to_h():
    params = parse_params({})
    assert params.evaluate.execute_steps == params.collect_rollouts.execute_steps == params.advantages.n_step == 20
    message = _error({"advantages": {"n_step": 8}})
    assert "advantages.n_step (8) differs from the action chunk H (20)" in message and "untie_n_from_h" in message
    assert parse_params({"advantages": {"n_step": 8, "untie_n_from_h": True}}).advantages.n_step == 8
    # executing fewer actions than the chunk is an ablation of the execution horizon, not of N
    assert parse_params({"evaluate": {"execute_steps": 8}, "collect_rollouts": {"execute_steps": 8}})


def test_the_chunk_the_config_ties_n_to_is_the_models():
    from pave_core.config import ACTION_CHUNK
    from pave_core.models.config import ActorConfig

    assert ActorConfig.tiny().chunk_size == ActorConfig.paper().chunk_size == ACTION_CHUNK


def test_evaluation_split_is_dev_or_heldout():
    assert parse_params({"evaluate": {"split": "dev"}}).evaluate.split == "dev"
    assert _error({"evaluate": {"split": "evolution"}}).startswith("params.yaml: evaluate.split:")


def test_libero_tasks_and_their_fifty_held_out_states():
    libero = {"sim": {"tasks": ["libero_object.0", "libero_object.3"], "horizon": {"libero_object.0": 300}},
              "actor": {"curriculum_tasks": [], "curriculum_steps": 0}, "robustness": {"dimensions": ["camera"]}}
    params = parse_params(libero)
    assert params.sim.task_horizon("libero_object.0") == 300 and params.sim.task_horizon("libero_object.3") == 280
    message = _error({**libero, "evaluate": {"episodes_per_task": 51}})
    assert "50 fixed held-out init states" in message and "evaluate.episodes_per_task" in message
    assert parse_params({**libero, "evaluate": {"episodes_per_task": 51, "split": "dev"}}).evaluate.split == "dev"
    assert "unknown task 'libero_object.10'" in _error({"sim": {"tasks": ["libero_object.10"]}})


def test_liberopro_dimensions_need_each_tasks_variant():
    from typing import get_args

    from pave_core.config import PerturbationDimension
    from pave_core.sim.perturbations import DIMENSIONS
    from pave_core.sim.tasks import LIBERO_PRO_DIMENSIONS

    assert set(get_args(PerturbationDimension)) == set(DIMENSIONS) | set(LIBERO_PRO_DIMENSIONS)
    libero = {"sim": {"tasks": ["libero_object.0", "libero_object.3"]},
              "actor": {"curriculum_tasks": [], "curriculum_steps": 0}}
    dims = ["camera", "liberopro_swap", "liberopro_lan", "liberopro_task"]
    assert parse_params({**libero, "robustness": {"dimensions": dims}}).robustness.dimensions == dims
    # Lift has no variant (nor do libero_spatial_task.3, .7 and libero_10_task.2, whose upstream bddl is malformed)
    message = _error({**libero, "sim": {"tasks": ["Lift", "libero_object.0"]}, "robustness": {"dimensions": ["liberopro_task"]}})
    assert "no LIBERO-PRO variant of Lift (liberopro_task)" in message and "libero_object.0" not in message
    assert "Lift (liberopro_swap)" in _error({"robustness": {"dimensions": ["liberopro_swap"]}})
    message = _error({**libero, "sim": {"tasks": ["libero_object_swap.0"]}})
    assert "'libero_object_swap.0' is LIBERO-PRO's variant of 'libero_object.0', an evaluation condition" in message


def test_simulated_corrections_need_a_shaped_reward():
    libero = {"sim": {"tasks": ["libero_object.0"]}, "actor": {"curriculum_tasks": [], "curriculum_steps": 0},
              "robustness": {"dimensions": []}}
    assert parse_params(libero).collect_rollouts.correct_after == 0
    assert "collect_rollouts.correct_after: LIBERO tasks ['libero_object.0'] have no shaped reward" in _error(
        {**libero, "collect_rollouts": {"correct_after": 40}})


def test_attempts_per_state_must_divide_the_rollouts():
    from stages.rollouts import rollout_jobs
    params = parse_params({"collect_rollouts": {"episodes_per_task": 8, "attempts_per_state": 4}}, "params.yaml")
    jobs = rollout_jobs(["Lift"], 2, params.collect_rollouts)
    states = init_state_ids("evolution", 2, 2)  # round 2 takes the second block of 2 states
    assert [(j.init_state_id, j.attempt) for j in jobs] == [(s, a) for s in states for a in range(4)]
    default = parse_params({}, "params.yaml").collect_rollouts
    assert [(j.init_state_id, j.attempt) for j in rollout_jobs(["Lift"], 1, default)] == \
        [(s, 0) for s in init_state_ids("evolution", 16)]
    assert "params.yaml: collect_rollouts: episodes_per_task (6) must be a multiple of attempts_per_state (4)" in \
        _error({"collect_rollouts": {"episodes_per_task": 6, "attempts_per_state": 4}})
