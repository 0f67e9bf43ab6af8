"""relabel: advantage text labels of the pool's chunks and of the expert demonstrations
(data/r<R>/labels/labels.parquet, lineage also in the Parquet key-value metadata), and the round's
label diagnostics per task (data/r<R>/diagnostics.json for DVC: the advantages artifact's, plus
labels by outcome and the positive label's AUC against success)."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq

from pave_core.artifacts import ArtifactWriter, lineage_metadata, open_artifact, write_bytes_atomic
from pave_core.diagnostics import label_diagnostics
from pave_core.episodes.manifest import write_parquet
from pave_core.features import FRAMES_FILE, training_demonstrations
from pave_core.labels import ADVANTAGES_FILE, DEMO_ADVANTAGES_FILE, DIAGNOSTICS_FILE, LABELS_FILE, label_table
from stages.common import DATA_ROOT, StageError, artifact_dir, existing_output, require_made_from, stage_params

READS = ("relabel",)


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("labels", round, data_root)
    pool = open_artifact(artifact_dir("pool", round, data_root), kind="pool")
    advantages = open_artifact(artifact_dir("advantages", round, data_root), kind="advantages")
    demos = open_artifact(artifact_dir("features", 0, data_root), kind="features")
    finished = existing_output(dest, chash, [pool, advantages, demos])
    if finished is not None:
        write_bytes_atomic(data_root / f"r{round}" / DIAGNOSTICS_FILE, finished.file(DIAGNOSTICS_FILE).read_bytes())
        return dest
    require_made_from(advantages, pool)
    table = pq.read_table(advantages.file(ADVANTAGES_FILE))
    demo_frames = pq.read_table(demos.file(FRAMES_FILE))
    experts = training_demonstrations(demo_frames)
    hp = params.relabel
    demo_advantages = None
    if hp.demo_label == "critic":
        if not (advantages.path / DEMO_ADVANTAGES_FILE).is_file():
            raise StageError(f"relabel.demo_label=critic: {advantages.path} has no {DEMO_ADVANTAGES_FILE} "
                             "(its critic did not score the demonstrations: set critic.score_demonstrations=true)")
        demo_advantages = pq.read_table(advantages.file(DEMO_ADVANTAGES_FILE))
    labels, warnings = label_table(table, hp.top_fraction, experts, mode=hp.mode,
                                   rank_without_variance=hp.label_without_outcome_variance, demo_label=hp.demo_label,
                                   demo_advantages=demo_advantages)
    for warning in warnings:
        print(f"warning: {warning}")
    outcomes = dict(zip(table["episode_id"].to_pylist(), table["outcome"].to_pylist()))
    behaviours = dict(zip(table["episode_id"].to_pylist(), table["behaviour"].to_pylist()))
    by_label = label_diagnostics(pl.from_arrow(labels), outcomes, behaviours)
    if hp.demo_label == "critic" and "strategy" in experts.column_names:
        # which of the demonstrated strategies the critic's ranking shows as positive (its ranked chunks)
        strategies = dict(zip(experts["episode_id"].to_pylist(), experts["strategy"].to_pylist()))
        ranked = pl.from_arrow(demo_advantages).filter(pl.col("eligible")).select("episode_id", "t")
        by_strategy = label_diagnostics(pl.from_arrow(labels).join(ranked, on=["episode_id", "t"]),
                                        dict.fromkeys(strategies, "success"), strategies, source="expert")
        for task, d in by_strategy.items():
            by_label.setdefault(task, {}).update({f"demo_{key}": d[key] for key in (
                "positive_share_by_behaviour", "opening_positive_share_by_behaviour") if key in d})
    diagnostics = {"mode": hp.mode, "scoring": advantages.meta.get("scoring"), "warnings": warnings, "tasks": {
        task: {**d, **by_label.get(task, {})}
        for task, d in json.loads(advantages.file(DIAGNOSTICS_FILE).read_text()).items()}}
    with ArtifactWriter(dest, kind="labels", stage="relabel", round=round, config_hash=chash,
                        inputs=[pool, advantages, demos], extra={"warnings": warnings}) as tmp:
        write_parquet(labels, tmp / LABELS_FILE, {
            **lineage_metadata(pool=pool, advantages=advantages, demos=demos),
            "pave.critic_hash": advantages.meta["inputs"][1]["hash"],
            "pave.config_hash": chash, "pave.warnings": "; ".join(warnings)})
        (tmp / DIAGNOSTICS_FILE).write_text(json.dumps(diagnostics, indent=2, sort_keys=True) + "\n")
    write_bytes_atomic(data_root / f"r{round}" / DIAGNOSTICS_FILE, (dest / DIAGNOSTICS_FILE).read_bytes())
    return dest
