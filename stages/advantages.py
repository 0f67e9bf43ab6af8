"""advantages: chunk-aligned N-step advantages of every pooled step, scored by this round's critic
(data/r<R>/advantages/advantages.parquet; conventions in pave_core/labels.py), and the per-task
diagnostics of how well they order successful above failed episodes (diagnostics.json); where the
critic scored the successful demonstrations (critic.score_demonstrations), theirs too
(demo_advantages.parquet)."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pave_core.artifacts import Artifact, ArtifactWriter, lineage_metadata, open_artifact
from pave_core.diagnostics import advantage_diagnostics
from pave_core.episodes.manifest import write_parquet
from pave_core.features import FRAMES_FILE, training_demonstrations
from pave_core.labels import ADVANTAGES_FILE, DEMO_ADVANTAGES_FILE, DIAGNOSTICS_FILE, advantage_table
from pave_core.models.config import CONFIG_FILE
from pave_core.pool import pool_frames, pool_members
from pave_core.values import DEMO_VALUES_FILE, VALUES_FILE
from stages.common import DATA_ROOT, StageError, artifact_dir, existing_output, require_made_from, stage_params

READS = ("sim", "advantages")


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("advantages", round, data_root)
    pool = open_artifact(artifact_dir("pool", round, data_root), kind="pool")
    critic = open_artifact(artifact_dir("critic", round, data_root), kind="critic")
    scored_demos = (critic.path / DEMO_VALUES_FILE).is_file()
    inputs = [pool, critic] + ([open_artifact(artifact_dir("features", 0, data_root), kind="features")]
                               if scored_demos else [])
    members = pool_members(pool)
    if existing_output(dest, chash, inputs, reads=members) is not None:
        return dest
    require_made_from(critic, pool)
    frames = pool_frames(members)
    values = _values_of(critic, VALUES_FILE, frames, "the pool's anchors")
    # eligibility needs the actor's whole chunk of H actions (the paper sets N = H = 20)
    chunk = json.loads(open_artifact(artifact_dir("actor", 0, data_root), kind="actor")
                       .file(CONFIG_FILE).read_text())["chunk_size"]
    if scored_demos:
        demo_frames = training_demonstrations(pq.read_table(inputs[2].file(FRAMES_FILE)))
        demo_values = _values_of(critic, DEMO_VALUES_FILE, demo_frames,
                                 f"the training demonstrations' anchors in {inputs[2].path}")
    tasks = set(frames["task"].to_pylist()) | (set(demo_frames["task"].to_pylist()) if scored_demos else set())
    horizon = {task: params.sim.task_horizon(task) for task in tasks}

    def advantages_of(anchors, scores):
        return advantage_table(anchors, {name: scores[f"value_{name}"].to_numpy() for name in ("in_sample", "cross_fit")},
                               horizon, params.advantages.n_step, chunk, critic.meta["scoring"])

    table = advantages_of(frames, values)
    diagnostics = advantage_diagnostics(pl.from_arrow(table).filter(pl.col("action_source") == "policy"))
    with ArtifactWriter(dest, kind="advantages", stage="advantages", round=round, config_hash=chash,
                        inputs=inputs) as tmp:
        write_parquet(table, tmp / ADVANTAGES_FILE,
                      {**lineage_metadata(pool=pool, critic=critic), "pave.config_hash": chash})
        if scored_demos:
            write_parquet(advantages_of(demo_frames, demo_values), tmp / DEMO_ADVANTAGES_FILE,
                          {**lineage_metadata(demos=inputs[2], critic=critic), "pave.config_hash": chash})
        (tmp / DIAGNOSTICS_FILE).write_text(json.dumps(diagnostics, indent=2, sort_keys=True) + "\n")
    for task, d in diagnostics.items():
        print(f"{task}: {d['successes']}/{d['episodes']} episodes succeeded; chunk-advantage AUC against success "
              f"{d['auc_advantage_in_sample']} in-sample, {d['auc_advantage_cross_fit']} cross-fitted")
    return dest


def _values_of(critic: Artifact, name: str, anchors: pa.Table, what: str) -> pa.Table:
    """The critic's values file ``name``, refused unless its rows are ``anchors``' (episode, t) in order."""
    values = pq.read_table(critic.file(name))
    if values["episode_id"].to_pylist() != anchors["episode_id"].to_pylist() or \
            values["t"].to_pylist() != anchors["t"].to_pylist():
        raise StageError(f"{critic.path}/{name}: rows do not match {what}")
    return values
