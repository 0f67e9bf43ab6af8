"""Appendix A: held-out episodes reach only the stages that report. Training reads demo and
evolution episodes; tuning (dev) never reads held-out ones; the split is in every id."""

import ast
from pathlib import Path

import pytest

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
