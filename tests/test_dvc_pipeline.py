"""dvc.yaml agrees with the code: params = the sections each stage hashes; deps = the code it runs."""

import ast
import hashlib
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest
import yaml

from pave_core.config import ConfigError, compose_params_yaml, parse_params

ROOT = Path(__file__).resolve().parents[1]
DVC_YAML = yaml.safe_load((ROOT / "dvc.yaml").read_text())
# dvc.yaml stage -> (stage module, the attribute naming the params sections its run() hashes)
STAGES = {
    "collect_demo": ("stages.collect", "READS"), "weights": ("stages.weights", "READS"),
    "encode_demo": ("stages.encode", "READS"),
    "base_actor": ("stages.actor", "READS"), "pool_base": ("stages.pool", "READS"),
    "evaluate_base": ("stages.evaluate", "READS"), "blind_actor": ("stages.actor", "READS"),
    "evaluate_blind": ("stages.evaluate", "READS"), "collect": ("stages.rollouts", "READS"),
    "encode": ("stages.encode", "READS"), "pool": ("stages.pool", "READS"),
    "critic": ("stages.critic", "READS"), "advantages": ("stages.advantages", "READS"),
    "relabel": ("stages.relabel", "READS"), "actor": ("stages.evolve", "READS"),
    "evaluate": ("stages.evaluate", "READS"), "robustness_base": ("stages.robustness", "READS"),
    "robustness": ("stages.robustness", "READS"), "conditions": ("stages.conditions", "READS"),
    "report": ("stages.report", "READS"),
}
STAGE_MODULES = {name: module for name, (module, _) in STAGES.items()}


def _definition(stage):
    definition = DVC_YAML["stages"][stage]
    return definition.get("do", definition)


def test_every_stage_is_known_here():
    assert set(DVC_YAML["stages"]) == set(STAGES)


def test_stages_run_the_code_of_the_workspace_they_run_in(tmp_path):
    """A queued experiment runs in a temp copy of the workspace: `python -m stages.cli` imports
    that copy's code, where the `pave-stage` entry point would import the editable install's
    checkout as it is when the stage starts."""
    assert all(_definition(stage)["cmd"].startswith("python -m stages.cli ") for stage in DVC_YAML["stages"])
    for package in ("stages", "pave_core"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    where = subprocess.run([sys.executable, "-c", "import stages.cli, pave_core.config as c; print(c.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where) == tmp_path / "pave_core/config.py"


def test_only_the_rounds_schedule_drives_the_round_stages():
    """The report alone reads `rounds` (which rounds to tabulate): lowering it reruns only the report."""
    for stage, definition in DVC_YAML["stages"].items():
        assert ("rounds" in definition.get("do", definition).get("params", [])) == (stage == "report"), stage
        if "foreach" in definition:
            assert definition["foreach"] == "${round_ids}", stage


def _uncached_outputs():
    for definition in DVC_YAML["stages"].values():
        definition = definition.get("do", definition)
        for kind in ("outs", "metrics", "plots"):
            for entry in definition.get(kind, []):
                if isinstance(entry, dict) and not next(iter(entry.values())).get("cache", True):
                    yield next(iter(entry))


def test_uncached_outputs_reach_git_and_cached_ones_do_not():
    """`dvc exp run` commits an experiment's `cache: false` files to git; git-ignored, they vanish
    and `dvc exp show` finds no metrics. Cached outputs must stay ignored (DVC tracks them)."""
    uncached = sorted({path.replace("${key}", "1") + ("/report.md" if path.endswith("report") else "")
                       for path in _uncached_outputs()})
    cached = ["data/demo/x.mcap", "data/r0/actor/model.safetensors", "data/r1/eval/x", "data/r2/media/x.gif",
              "data/blind/actor/model.safetensors", "data/blind/eval/x"]
    ignored = subprocess.run(["git", "check-ignore", "--no-index", *uncached, *cached], cwd=ROOT,
                             capture_output=True, text=True).stdout.split()
    assert uncached and not set(uncached) & set(ignored)
    assert sorted(ignored) == sorted(cached)


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_params_are_exactly_what_its_config_hash_reads(stage):
    module, attribute = STAGES[stage]
    reads = getattr(importlib.import_module(module), attribute)
    assert sorted(_definition(stage).get("params", [])) == sorted(reads)


PROJECT_PACKAGES = ("pave_core", "stages")


def _module_file(name: str) -> Path | None:
    path = ROOT.joinpath(*name.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _project_imports(path: Path, in_functions: bool) -> set[str]:
    """Project modules a file imports: the statements at module level (also inside top-level
    if/try blocks, not `if TYPE_CHECKING:`), which run when it is imported, and with
    ``in_functions`` those inside its functions and classes too, which run when they are called
    (the lazy imports of the simulator and of the encoder families wait there)."""
    names, todo = set(), list(ast.parse(path.read_text()).body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            todo += node.orelse
        elif isinstance(node, (ast.If, ast.Try)):
            todo += node.body + node.orelse + getattr(node, "finalbody", []) + \
                [n for handler in getattr(node, "handlers", []) for n in handler.body]
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and in_functions:
            todo += node.body
        elif isinstance(node, (ast.With, ast.For, ast.While)) and in_functions:
            todo += node.body + getattr(node, "orelse", [])
        elif isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{alias.name}" for alias in node.names}
    return {n for n in names if n.split(".")[0] in PROJECT_PACKAGES and _module_file(n)}


def imported_project_files(module: str, in_functions: bool = False) -> set[str]:
    """Every project file importing ``module`` executes (its imports' closure, parent packages
    included); with ``in_functions``, every one its functions can import when they run as well."""
    seen, todo = set(), [module]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            parent = ".".join(parts[:i])
            if parent not in seen and _module_file(parent):
                seen.add(parent)
                todo += sorted(_project_imports(_module_file(parent), in_functions))
    return {_module_file(n).relative_to(ROOT).as_posix() for n in seen}


def test_import_closure_matches_what_python_imports():
    """The static closure above is what a fresh interpreter imports (checked once, for the stage
    with the most project imports), so the deps test below can use it without 20 interpreters."""
    script = ("import importlib, sys; importlib.import_module(sys.argv[1]); "
              "print('\\n'.join(m.__file__ for n, m in sys.modules.items() "
              "if n.split('.')[0] in ('pave_core', 'stages') and getattr(m, '__file__', None)))")
    out = subprocess.run([sys.executable, "-c", script, "stages.report"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.split()
    assert {Path(f).resolve().relative_to(ROOT).as_posix() for f in out} == imported_project_files("stages.report")


@pytest.mark.parametrize("stage", sorted(STAGE_MODULES))
def test_stage_deps_name_every_project_file_it_imports(stage):
    """The import closure of the stage module, counting the imports inside functions (an encoder
    family's module, imported when an encoder is built), finds every project file it can run."""
    deps = _definition(stage)["deps"]
    for dep in deps:
        assert dep.startswith("data/") or (ROOT / dep).exists(), dep
    imported = {f for f in imported_project_files(STAGE_MODULES[stage], in_functions=True)
                if not f.endswith("__init__.py")}
    uncovered = [f for f in sorted(imported) if not any(f == d or f.startswith(d.rstrip("/") + "/") for d in deps)]
    assert not uncovered, f"{stage}: deps miss {uncovered}"


def test_params_yaml_is_the_composition_of_conf():
    assert compose_params_yaml(ROOT / "conf") == (ROOT / "params.yaml").read_text(), \
        "params.yaml is stale: run `pave-stage params`"
    parse_params(yaml.safe_load(compose_params_yaml(ROOT / "conf", ["profile=smoke"])))


@pytest.mark.parametrize("profile", sorted(p.stem for p in (ROOT / "conf" / "profile").glob("*.yaml")))
def test_every_profile_composes_into_params_the_config_accepts(profile):
    parse_params(yaml.safe_load(compose_params_yaml(ROOT / "conf", [f"profile={profile}"])), f"profile {profile}")


def test_round_schedule_follows_rounds():
    params = yaml.safe_load(compose_params_yaml(ROOT / "conf", ["rounds=2"]))
    assert params["round_ids"] == {"1": {"prev": "0"}, "2": {"prev": "1"}}
    with pytest.raises(ConfigError, match="^params.yaml: round_ids does not match rounds=3; regenerate"):
        parse_params({**params, "rounds": 3}, "params.yaml")


def _ran_stages(stdout: str) -> set[str]:
    return set(re.findall(r"Running stage '([^']+)'", stdout))


@pytest.mark.sim
@pytest.mark.slow
def test_smoke_repro_then_lowering_rounds_reruns_only_the_report_then_nothing(tmp_path):
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "MUJOCO_GL": "egl"}
    work = tmp_path / "smoke"

    def workspace(*overrides: str) -> subprocess.CompletedProcess:
        run = subprocess.run([str(ROOT / "scripts/workspace.sh"), "smoke", str(work), *overrides], cwd=ROOT,
                             env=env, capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stdout + run.stderr
        return run

    first = workspace("rounds=2")
    ran = _ran_stages(first.stdout)
    assert {"collect_demo", "blind_actor", "evaluate_blind", "robustness@2", "conditions@2", "report"} <= ran
    # the plan printed first named exactly the stages that then ran
    assert f"`dvc repro` will run {len(ran)} stages" in first.stdout
    assert not sorted((work / "data").rglob(".staging"))  # every collection cleared its staging
    report = (work / "data/report/report.md").read_text()
    assert "| 2 |" in report and "## Robustness suite" in report
    use = json.loads((work / "data/r2/condition_use.json").read_text())  # the round-2 actor stage wrote it
    assert use["actor"]["artifact"] == hashlib.sha256((work / "data/r2/actor/ARTIFACT.json").read_bytes()).hexdigest()
    assert use["actor"]["strata"] and f"| 2 | {next(iter(sorted(use['actor']['strata'])))} |" in report
    rows = [row for by_label in use["actor"]["strata"].values() for row in by_label.values()]
    assert all("label_reader_flip_gain_relative" in row for row in rows)  # each flip gain beside its reader's
    blind = json.loads((work / "data/blind/metrics.json").read_text())
    assert f"| blind control | " in report and f"`{blind['artifact'][:12]}` |" in report
    manifest = (work / "data/demo/manifest.parquet").read_bytes()
    lowered = workspace("rounds=1")
    assert _ran_stages(lowered.stdout) == {"report"} and "`dvc repro` will run 1 stages" in lowered.stdout
    assert "Rounds: 1." in (work / "data/report/report.md").read_text()
    again = workspace("rounds=1")
    assert not _ran_stages(again.stdout) and "didn't change, skipping" in again.stdout
    assert "Nothing to run" in again.stdout
    assert (work / "data/demo/manifest.parquet").read_bytes() == manifest
    for command in (["dvc", "metrics", "show"], ["dvc", "plots", "show", "--json"]):
        shown = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True, timeout=300)
        assert shown.returncode == 0, shown.stdout + shown.stderr
    metrics = subprocess.run(["dvc", "metrics", "show"], cwd=work, env=env, capture_output=True, text=True).stdout
    assert all(f"data/{d}/metrics.json" in metrics for d in ("r1", "blind")) and "data/r1/robustness.json" in metrics
    # the plan of another workspace: its dvc.yaml and params.yaml decide the stages and the estimates
    subprocess.run(["pave-stage", "params", "--profile", "smoke", "--out", str(work / "params.yaml"), "rounds=3"],
                   cwd=ROOT, env=env, capture_output=True, check=True)
    planned = subprocess.run([sys.executable, "-m", "stages.cli", "plan", "--workspace", str(work)], cwd=ROOT,
                             env=env, capture_output=True, text=True, timeout=300)
    assert "3 rounds" in planned.stdout and "actor@3" in planned.stdout, planned.stdout + planned.stderr
    assert "collect_demo" not in planned.stdout  # the base is up to date there


# the choices profile at the smoke's sizes: two states shown with every strategy, so the oracle-
# strategy labels have direct and other chunks; rollouts from the untrained actor read as "other"
CHOICES_AT_SMOKE_SIZE = ("collect_demo.episodes_per_task=2", "collect_demo.workers=1", "actor.steps=10",
                         "actor.batch_size=16", "actor.log_every=5", "evolve.steps=10", "collect_rollouts.episodes_per_task=3",
                         "collect_rollouts.workers=1", "critic.steps=5", "critic.batch_size=32", "critic.cross_fit_folds=2",
                         "critic.workers=1", "evaluate.episodes_per_task=1", "evaluate.workers=1", "evaluate.gifs_per_task=0",
                         "conditions.episodes_per_task=1", "relabel.mode=oracle_strategy", "evaluate.guidance=2.0")


@pytest.mark.sim
@pytest.mark.slow
def test_the_choices_profile_runs_at_the_smoke_size_and_reports_behaviour(tmp_path):
    work = tmp_path / "choices"
    subprocess.run(["pave-stage", "params", "--profile", "choices", "--out", str(work / "params.yaml"),
                    *CHOICES_AT_SMOKE_SIZE], cwd=ROOT, check=True, capture_output=True)
    params = parse_params(yaml.safe_load((work / "params.yaml").read_text()))
    assert params.collect_demo.strategies == ["direct", "detour", "hasty"] and params.sim.tasks == ["Lift"]
    # the regime's grasps need a fresh chunk over the cube (conf/profile/choices.yaml)
    assert params.evaluate.execute_steps == params.collect_rollouts.execute_steps == 8
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "MUJOCO_GL": "egl", "PYTHONPATH": str(work)}
    shutil.copy(ROOT / "dvc.yaml", work / "dvc.yaml")
    for package in ("pave_core", "stages"):  # as scripts/workspace.sh does: DVC hashes the code that runs
        shutil.copytree(ROOT / package, work / package, ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run(["dvc", "init", "-q", "--no-scm"], cwd=work, check=True, env=env)
    # conditions@1 and what it needs: demos, base actor, one round; no blind control, robustness or report
    run = subprocess.run(["dvc", "repro", "conditions@1"], cwd=work, env=env, capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    manifest = pl.read_parquet(work / "data/demo/manifest.parquet")
    assert sorted(manifest["strategy"].to_list()) == ["detour"] * 2 + ["direct"] * 2 + ["hasty"] * 2
    assert (manifest["behaviour"] == manifest["strategy"]).all()  # the classifier names the experts' episodes
    labels = pl.read_parquet(work / "data/r1/labels/labels.parquet")
    demo_labels = labels.filter(pl.col("source") == "expert").join(
        manifest.select("episode_id", "strategy"), on="episode_id")
    assert set(demo_labels.filter(pl.col("strategy") == "direct")["label"]) == {"positive"}
    assert set(demo_labels.filter(pl.col("strategy") != "direct")["label"]) == {"negative"}
    conditions = json.loads((work / "data/r1/conditions.json").read_text())
    assert conditions["guidance"] == 2.0
    for condition in ("positive", "null", "negative"):
        measured = conditions["conditions"][condition]
        assert sum(measured["behaviour_share"]["Lift"].values()) == pytest.approx(1.0)
        assert "Lift" in measured["mean_steps_to_success"]
    # the row "demonstrations labelled by the critic like rollouts": the same workspace, the
    # critic now scoring the demonstrations (ranking the untrained actor's rollouts, all failures, anyway)
    subprocess.run(["pave-stage", "params", "--profile", "choices", "--out", str(work / "params.yaml"),
                    *(o for o in CHOICES_AT_SMOKE_SIZE if not o.startswith("relabel.mode=")),
                    "relabel.mode=critic", "relabel.demo_label=critic",
                    "relabel.label_without_outcome_variance=true", "critic.score_demonstrations=true"],
                   cwd=ROOT, check=True, capture_output=True)
    run = subprocess.run(["dvc", "repro", "relabel@1"], cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Running stage 'critic@1'" in run.stdout and "Running stage 'collect@1'" not in run.stdout
    scored = pl.read_parquet(work / "data/r1/advantages/demo_advantages.parquet")
    successful = manifest.filter(pl.col("outcome") == "success")
    assert scored.select("episode_id", "t").unique().height == scored.height == successful["length"].sum()
    labels = pl.read_parquet(work / "data/r1/labels/labels.parquet")
    lowest_positive = labels.filter((pl.col("source") == "critic") & (pl.col("label") == "positive"))["advantage"].min()
    demo_labels = labels.filter(pl.col("source") == "expert").join(scored, on=["episode_id", "t"])
    expected = pl.when(pl.col("eligible") & (pl.col("advantage_right") < lowest_positive)).then(pl.lit("negative")) \
        .otherwise(pl.lit("positive"))
    assert demo_labels.height == scored.height
    assert (demo_labels["label"] == demo_labels.select(expected)["literal"]).all()
    shares = json.loads((work / "data/r1/diagnostics.json").read_text())["tasks"]["Lift"]["demo_positive_share_by_behaviour"]
    assert sum(v["chunks"] for v in shares.values()) == demo_labels.filter(pl.col("eligible")).height
