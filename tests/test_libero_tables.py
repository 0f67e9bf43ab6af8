"""scripts/libero.py: LIBERO's tables in the paper's layout, from hand-made entries."""

import importlib.util
import json
import sys
from pathlib import Path

import polars as pl

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.config import compose_params_yaml
from stages import evaluate, robustness
from stages.common import stage_params

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
spec = importlib.util.spec_from_file_location("libero_results", ROOT / "scripts" / "libero.py")
libero = importlib.util.module_from_spec(spec)
spec.loader.exec_module(libero)


def _entry(seed: int, base: dict, round1: dict, robustness: dict | None = None) -> dict:
    return {"seed": seed, "split": "heldout", "condition": "positive", "guidance": 1.0,
            "arms": {"base": base, "round1": round1}, "robustness": robustness or {}}


def _states(*won: int) -> dict[str, int]:
    return {str(3_000_000 + k): w for k, w in enumerate(won)}


def test_suites_average_their_episodes_and_cluster_by_seed():
    entries = {
        "pave@s0": _entry(0, {"libero_object.0": _states(1, 1), "libero_spatial.0": _states(0, 0)},
                          {"libero_object.0": _states(1, 1), "libero_spatial.0": _states(1, 0)}),
        "pave@s1": _entry(1, {"libero_object.0": _states(1, 0), "libero_spatial.0": _states(0, 0)},
                          {"libero_object.0": _states(1, 1), "libero_spatial.0": _states(1, 1)}),
    }
    lines = libero.suite_table(entries).splitlines()
    assert lines[0] == "| run, arm (split) | seeds | Spatial % | Object % | Avg. % | episodes |"
    # base: Spatial 0 of 4; Object 3 of 4; all 3 of 8. Object's error clustered by seed (CR1):
    # the seeds' sums of deviations from 0.75 are +0.5 and -0.5 -> sqrt(2 * 0.5 / 16) = 0.25
    assert lines[2].startswith("| pave, base (heldout) | 0, 1 | 0.0 ± 0.0 | 75.0 ± 25.0 | 37.5 ± ")
    assert lines[2].endswith("| 8 |")
    assert lines[3].startswith("| pave, round1 (heldout) | 0, 1 | 75.0 ± ")


def test_tasks_carry_wilson_intervals_and_runs_pair_on_states():
    entries = {"pave@s0": _entry(0, {"libero_object.1": _states(1, 0, 0, 0), "libero_object.0": _states(1, 1, 1, 1)},
                                 {"libero_object.1": _states(1, 1, 1, 0), "libero_object.0": _states(1, 1, 1, 1)}),
               "bc@s0": _entry(0, {"libero_object.0": _states(0, 0, 0, 0)}, {"libero_object.0": _states(1, 1, 0, 0)})}
    tasks = libero.task_table(entries).splitlines()
    assert tasks[0] == "| task | bc, base (heldout) | bc, round1 (heldout) | pave, base (heldout) | pave, round1 (heldout) |"
    # tasks in their number's order; 4 of 4 -> Wilson [51, 100]; 1 of 4 -> [5, 70]
    assert tasks[2] == "| libero_object.0 | 0.0 [0, 49] of 4 | 50.0 [15, 85] of 4 | 100.0 [51, 100] of 4 | 100.0 [51, 100] of 4 |"
    assert tasks[3] == "| libero_object.1 | — | — | 25.0 [5, 70] of 4 | 75.0 [30, 95] of 4 |"
    rows = libero.comparison_table(entries, [("pave:round1", "bc:round1")]).splitlines()
    # only libero_object.0's four states are shared: 1-1, 1-1, 1-0, 1-0 -> +50, paired s.e. 28.9
    assert rows[2] == "| pave:round1 − bc:round1 (heldout) | 4 | +50.0 ± 28.9 |"


def test_perturbations_in_the_papers_order_with_liberopros_beside():
    robustness = {"base": {"liberopro_swap": {"libero_object.0": _states(0, 0)},
                           "camera": {"libero_object.0": _states(1, 0)},
                           "robot_init": {"libero_object.0": _states(1, 1)}}}
    entries = {"pave@s0": _entry(0, {"libero_object.0": _states(1, 1)}, {"libero_object.0": _states(1, 1)}, robustness)}
    lines = libero.robustness_table(entries).splitlines()
    assert lines[0] == "| run, arm (split) | camera % | robot_init % | LIBERO-Plus avg. % | liberopro_swap % |"
    # the average pools the LIBERO-Plus dimensions' episodes (3 of 4), not LIBERO-PRO's
    assert lines[2] == "| pave, base (heldout) | 50.0 ± 50.0 | 100.0 ± 0.0 | 75.0 ± 25.0 | 0.0 ± 0.0 |"


def test_published_figures_keep_their_sources():
    published = json.loads(libero.PUBLISHED.read_text())
    lines = libero.published_table(published).splitlines()
    assert lines[0] == "| method | Spatial % | Object % | Goal % | Long % | Avg. % | source |"
    assert all(row.rstrip(" |").split(" | ")[-1] for row in lines[2:])
    assert len(lines) == 2 + len(published["rows"])


def _artifact(path: Path, kind: str, config_hash: str, inputs=(), manifest: pl.DataFrame | None = None):
    with ArtifactWriter(path, kind=kind, stage=kind, round=0, config_hash=config_hash, inputs=inputs) as tmp:
        if manifest is not None:
            manifest.write_parquet(tmp / "manifest.parquet")
        else:
            (tmp / "weights.bin").write_bytes(kind.encode())
    return open_artifact(path)


def test_a_snapshot_takes_the_evaluations_this_workspace_made(tmp_path):
    (tmp_path / "params.yaml").write_text(compose_params_yaml(ROOT / "conf", ["profile=libero_object", "actor.seed=2"]))
    evaluated = stage_params(tmp_path / "params.yaml", evaluate.READS)[1]
    perturbed = stage_params(tmp_path / "params.yaml", robustness.READS)[1]
    frame = pl.DataFrame({"task": ["libero_object.0", "libero_object.0"], "init_state_id": [3_000_001, 3_000_000],
                          "outcome": ["failure", "success"]})
    data = tmp_path / "data"
    base = _artifact(data / "r0" / "actor", "actor", "a0")
    _artifact(data / "r0" / "eval", "collection", evaluated, [base], frame)
    _artifact(data / "r0" / "robustness" / "camera", "collection", perturbed, [base], frame)
    # round 1 as a copied workspace keeps it: its actor retrained, the evaluation still the original's
    original = _artifact(tmp_path / "original-actor", "actor", "a1")
    _artifact(data / "r1" / "actor", "actor", "a1-control")
    _artifact(data / "r1" / "eval", "collection", evaluated, [original], frame)
    # and a robustness collection of other params (another strength) is not this workspace's either
    _artifact(data / "r0" / "robustness" / "lighting", "collection", "other", [base], frame)
    entry = libero.snapshot(tmp_path)
    assert entry["seed"] == 2 and list(entry["arms"]) == ["base"]
    assert entry["arms"]["base"] == {"libero_object.0": {"3000000": 1, "3000001": 0}}
    assert entry["robustness"] == {"base": {"camera": {"libero_object.0": {"3000000": 1, "3000001": 0}}}}


def test_without_liberopros_dimensions_the_average_is_the_last_column():
    robustness = {"base": {"camera": {"libero_object.0": _states(1, 0)}}}
    entries = {"pave@s0": _entry(0, {"libero_object.0": _states(1, 1)}, {"libero_object.0": _states(1, 1)}, robustness)}
    lines = libero.robustness_table(entries).splitlines()
    assert lines[0] == "| run, arm (split) | camera % | LIBERO-Plus avg. % |"
    assert lines[1] == "|---|---|---|"
    assert lines[2] == "| pave, base (heldout) | 50.0 ± 50.0 | 50.0 ± 50.0 |"
