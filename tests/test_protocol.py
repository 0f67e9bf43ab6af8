"""Appendix A: held-out episodes reach only the stages that report. Training reads demo and
evolution episodes; tuning (dev) never reads held-out ones; the split is in every id."""

import ast
import json
from pathlib import Path

import pytest

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.collect import CollectSettings, EpisodeJob, collect_to_artifact
from pave_core.episodes.splits import SplitIsolationError, init_state_ids
from stages import encode
from stages.evaluate import evaluation_jobs
from tests.fakes import FakeControllerSpec, FakeEnvSpec

ROOT = Path(__file__).resolve().parents[1]
# every module that trains, labels or collects training data, and what it may read
TRAINING_CODE = ["stages/collect.py", "stages/rollouts.py", "stages/encode.py", "stages/pool.py", "stages/critic.py",
                 "stages/advantages.py", "stages/relabel.py", "stages/actor.py", "stages/evolve.py",
                 "pave_core/train/actor.py", "pave_core/train/critic.py", "pave_core/features.py", "pave_core/pool.py",
                 "pave_core/labels.py", "pave_core/values.py", "pave_core/diagnostics.py", "pave_core/collect.py"]


def _string_constants(path: Path) -> set[str]:
    return {node.value for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)}


@pytest.mark.parametrize("module", TRAINING_CODE)
def test_training_code_names_no_evaluation_split(module):
    """Split names are the only way to ask for a split's episodes (init_state_ids, read_manifest);
    no training module names dev or heldout."""
    assert not _string_constants(ROOT / module) & {"dev", "heldout"}, module


def test_training_stages_refuse_held_out_episodes(tmp_path):
    """A collection of held-out episodes placed where a round's rollouts belong is refused by the
    encode stage, the only door from episodes to training features."""
    jobs = [EpisodeJob("Lift", state, "heldout", 1) for state in init_state_ids("heldout", 2)]
    settings = CollectSettings(env=FakeEnvSpec(image_size=64), horizons={"Lift": 5}, config_hash="c" * 64)
    collect_to_artifact(tmp_path / "data/r1/rollouts", jobs, FakeControllerSpec(), settings, workers=1,
                        stage="collect", round=1)
    (tmp_path / "params.yaml").write_text("{}\n")
    with pytest.raises(SplitIsolationError, match="is from split 'heldout'; this stage reads only"):
        encode.run(1, tmp_path / "params.yaml", data_root=tmp_path / "data")


def test_dev_evaluation_never_touches_held_out_states():
    dev = evaluation_jobs(["Lift", "Stack"], 50, 1, "dev")
    held_out = evaluation_jobs(["Lift", "Stack"], 50, 1, "heldout")
    assert {j.split for j in dev} == {"dev"} and not {j.init_state_id for j in dev} & {j.init_state_id for j in held_out}


def test_evaluate_split_dev_writes_beside_the_dvc_outputs(tmp_path, monkeypatch):
    """`pave-stage evaluate --split dev`: dev states only, into eval-dev/ with metrics-dev.json and
    outcomes-dev.json that say so; the DVC outputs (eval/, metrics.json) are not written."""
    from stages import evaluate

    with ArtifactWriter(tmp_path / "data/r0/actor", kind="actor", stage="t", round=0, config_hash="a",
                        policy_version="p") as out:
        (out / "weights").write_text("x")

    def rollouts(dest, round, actor, params, chash, jobs, **_):  # the fake simulator, not the actor
        settings = CollectSettings(env=FakeEnvSpec(), horizons={t: 5 for t in params.sim.tasks}, config_hash=chash)
        collect_to_artifact(dest, jobs, FakeControllerSpec(), settings, workers=1, stage="evaluate", round=round)
        return open_artifact(dest)

    monkeypatch.setattr(evaluate, "evaluation_rollouts", rollouts)
    (tmp_path / "params.yaml").write_text("sim: {tasks: [Lift], horizon: {}}\nactor: {curriculum_tasks: [], "
                                          "curriculum_steps: 0}\nevaluate: {episodes_per_task: 3}\n")
    evaluate.run(0, tmp_path / "params.yaml", data_root=tmp_path / "data", split="dev")
    metrics = json.loads((tmp_path / "data/r0/metrics-dev.json").read_text())
    outcomes = json.loads((tmp_path / "data/r0/outcomes-dev.json").read_text())
    assert metrics["split"] == "dev" and metrics["episodes"] == {"Lift": 3}
    assert sorted(outcomes["Lift"]) == [str(s) for s in init_state_ids("dev", 3)]
    assert not (tmp_path / "data/r0/metrics.json").exists() and not (tmp_path / "data/r0/eval").exists()


def test_a_libero_task_is_evaluated_on_its_fifty_fixed_states_only_whichever_way_the_states_are_named(tmp_path):
    """A user's manifest and `--split heldout` go through the same check as evaluate.episodes_per_task."""
    import yaml

    from pave_core.config import ConfigError, compose_params_yaml
    from stages import evaluate
    from stages.common import StageError

    heldout = init_state_ids("heldout", 51)
    (tmp_path / "mine.csv").write_text(f"task,init_state_id\nlibero_object.0,{heldout[49]}\nlibero_object.0,{heldout[50]}\n")
    with pytest.raises(StageError, match=f"init_state_id {heldout[50]} of libero_object.0 is held-out state 50, but a "
                                         "LIBERO task has 50"):
        evaluate.manifest_jobs(tmp_path / "mine.csv", 1, ["libero_object.0"], "heldout")
    params = yaml.safe_load(compose_params_yaml(ROOT / "conf", ["profile=libero", "evaluate.split=dev",
                                                                "evaluate.episodes_per_task=60"]))
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    with pytest.raises(ConfigError, match="with --split heldout.*50 fixed held-out init states"):
        evaluate.run(1, tmp_path / "params.yaml", tmp_path / "data", split="heldout")
    assert not (tmp_path / "data").exists()
