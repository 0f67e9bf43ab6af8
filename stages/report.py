"""report: data/report/report.md and its plots, from the artifacts of rounds 0..rounds (success,
robustness, test conditions, label diagnostics, condition use, critic calibration, labels, training
logs) and the blind control's evaluation, plus the last actor's online efficiency.

dvc.yaml gives it the last round's outputs as deps; earlier rounds are read through the same
layout, and each round's metrics.json must name the eval artifact beside it and agree with the
last round's success history (which every evaluation chains)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import polars as pl

from pave_core.artifacts import Artifact, ArtifactWriter, open_artifact
from pave_core.diagnostics import CONDITION_USE_FILE
from pave_core.efficiency import measure_online_efficiency
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.mcap_episode import read_episode
from pave_core.labels import LABELS_FILE
from pave_core.report import RoundResults, render_report, write_plots
from pave_core.sim.env import Observation
from pave_core.values import CALIBRATION_FILE
from pave_core.labels import DIAGNOSTICS_FILE
from stages.actor import TRAIN_LOG_FILE
from stages.common import DATA_ROOT, StageError, artifact_dir, stage_params
from stages.conditions import CONDITIONS_FILE
from stages.evaluate import METRICS_FILE, SUCCESS_FILE
from stages.robustness import ROBUSTNESS_FILE

READS = ("rounds", "sim", "evaluate", "report")
REPORT_FILE = "report.md"


def _json(path: Path) -> dict | list:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; run the pipeline up to this round first (`dvc repro`)")
    return json.loads(path.read_text())


def load_evaluation(round: int, data_root: Path, blind: bool = False) -> tuple[dict, Artifact]:
    """An evaluation's metrics.json and the eval artifact it must name."""
    path = artifact_dir(METRICS_FILE, round, data_root, blind)
    metrics = _json(path)
    evaluation = open_artifact(artifact_dir("eval", round, data_root, blind), kind="collection")
    if evaluation.hash != metrics["artifact"]:
        rerun = "--blind" if blind else f"--round {round}"
        raise StageError(f"{path}: written for another eval artifact than {evaluation.path} holds; "
                         f"rerun `pave-stage evaluate {rerun}`")
    return metrics, evaluation


def load_round(round: int, data_root: Path) -> tuple[RoundResults, list[Artifact]]:
    """The round's results, and its eval and actor artifacts (the report's recorded inputs)."""
    metrics, evaluation = load_evaluation(round, data_root)
    actor = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    media = open_artifact(artifact_dir("media", round, data_root), kind="media")
    results = RoundResults(
        round=round, metrics=metrics, robustness=_json(data_root / f"r{round}" / ROBUSTNESS_FILE),
        train_log=pl.read_parquet(actor.file(TRAIN_LOG_FILE)),
        hashes={"eval": evaluation.hash, "actor": actor.hash, "media": media.hash},
        media=sorted(str(Path("..") / f"r{round}" / "media" / name) for name in media.files if name.endswith(".gif")))
    if round >= 1:
        critic = open_artifact(artifact_dir("critic", round, data_root), kind="critic")
        labels = open_artifact(artifact_dir("labels", round, data_root), kind="labels")
        results.calibration = json.loads(critic.file(CALIBRATION_FILE).read_text())
        results.labels = pl.read_parquet(labels.file(LABELS_FILE))
        results.diagnostics = json.loads(labels.file(DIAGNOSTICS_FILE).read_text())
        results.conditions = _json(data_root / f"r{round}" / CONDITIONS_FILE)
        results.condition_use = _json(data_root / f"r{round}" / CONDITION_USE_FILE)
        if results.condition_use["actor"]["artifact"] != actor.hash:
            raise StageError(f"{data_root / f'r{round}' / CONDITION_USE_FILE}: measured on another actor than "
                             f"{actor.path} holds; rerun `pave-stage actor --round {round}`")
        results.hashes |= {"critic": critic.hash, "labels": labels.hash}
    return results, [evaluation, actor]


def first_observation(evaluation: Artifact) -> tuple[Observation, str]:
    """The first observation of an evaluation (held-out or dev), as the policy saw it."""
    row = read_manifest(evaluation, {"heldout", "dev"}).sort("episode_id").row(0, named=True)
    episode = read_episode(evaluation.path / row["file"])
    proprio = episode.proprio[0].astype(np.float64)
    observation = Observation(agentview=episode.images["global"][0], wrist=episode.images["wrist"][0],
                              eef_pos=proprio[:3], eef_quat=proprio[3:7], gripper_qpos=proprio[7:9],
                              object_pos=episode.object_pos[0].astype(np.float64))
    return observation, row["instruction"]


def run(params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = data_root / "report"
    loaded = [load_round(r, data_root) for r in range(params.rounds + 1)]
    rounds = [results for results, _ in loaded]
    blind_metrics, blind_eval = load_evaluation(0, data_root, blind=True)
    inputs = [artifact for _, artifacts in loaded for artifact in artifacts] + [blind_eval]
    history = _json(data_root / f"r{params.rounds}" / SUCCESS_FILE)
    if [h["mean"] for h in history] != [r.metrics["mean_success_rate"] for r in rounds]:
        raise StageError(f"{data_root / f'r{params.rounds}' / SUCCESS_FILE}: its success history does not match "
                         "the rounds' metrics.json; rerun `dvc repro`")
    last = rounds[-1]
    last_eval, last_actor = loaded[-1][1]
    observation, instruction = first_observation(last_eval)
    efficiency = measure_online_efficiency(last_actor.path, observation, instruction,
                                           calls=params.report.latency_calls, guidance=params.evaluate.guidance)
    if dest.exists():  # a report is a leaf nothing reads back: replace it (dvc repro removes it itself)
        shutil.rmtree(dest)
    with ArtifactWriter(dest, kind="report", stage="report", round=last.round, config_hash=chash,
                        inputs=inputs) as tmp:
        write_plots(rounds, list(params.sim.tasks), tmp, blind_metrics)
        (tmp / "efficiency.json").write_text(json.dumps(efficiency, indent=2, sort_keys=True) + "\n")
        (tmp / REPORT_FILE).write_text(render_report(
            rounds, list(params.sim.tasks), efficiency,
            {"params": f"`{chash[:12]}`", "condition": params.evaluate.condition, "split": params.evaluate.split,
             "execute_steps": params.evaluate.execute_steps}, blind_metrics))
    print(dest / REPORT_FILE)
    return dest
