"""critic: a fresh value critic on all states of the pool D_<=r and its K cross-fit siblings, their
predictions V(s_t) for every pooled anchor (values.parquet: ``value`` is the one critic.scoring
picks, ``value_in_sample`` and ``value_cross_fit`` both), and the calibration of the cross-fitted
values (data/r<R>/critic). With critic.score_demonstrations, the same for every anchor of the
successful demonstrations, on which no critic trained (demo_values.parquet)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import torch
from safetensors.torch import save_file

from pave_core.artifacts import Artifact, ArtifactWriter, open_artifact
from pave_core.distributed import current_world, process_group
from pave_core.episodes.manifest import write_parquet
from pave_core.models.actor import load_actor
from pave_core.models.critic import CriticConfig
from pave_core.models.tokenizer import load_tokenizer
from pave_core.features import load_features, training_demonstrations
from pave_core.pool import pool_anchors, pool_members
from pave_core.train.critic import (calibration_table, frozen_state_tokens, score_outside_pool, score_pool,
                                    value_targets)
from pave_core.values import CALIBRATION_FILE, DEMO_VALUES_FILE, VALUES_FILE
from stages.common import (DATA_ROOT, StageError, artifact_dir, existing_output, run_in_ranks, runtime_lineage,
                           stage_params, stage_runtime)

READS = ("sim", "critic", "runtime")


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("critic", round, data_root)
    pool = open_artifact(artifact_dir("pool", round, data_root), kind="pool")
    base = open_artifact(artifact_dir("actor", 0, data_root), kind="actor")
    inputs = [pool, base]
    if params.critic.score_demonstrations:
        inputs.append(open_artifact(artifact_dir("features", 0, data_root), kind="features"))
    members = pool_members(pool)
    if existing_output(dest, chash, inputs, reads=members) is not None or \
            run_in_ranks(params.critic.processes, "critic.processes", dest, "stages.critic", round, params_file,
                         data_root):
        return dest
    base.verify()
    frames, current = pool_anchors(members)
    if frames.num_rows == 0:
        raise StageError(f"{pool.path}: no pooled anchor to train a critic on (every rollout censored?)")
    torch.set_num_threads(1)  # same bytes on every machine: no thread-count-dependent reductions
    world = current_world()
    runtime = stage_runtime(params, world)
    actor = load_actor(base.path).to(runtime.device)
    tokenizer = load_tokenizer(base.path)
    states = frozen_state_tokens(actor, tokenizer, current, frames["instruction"].to_pylist(), runtime=runtime)
    hp = params.critic
    if hp.score_demonstrations:
        demo_frames, demo_current = _successful_demonstrations(inputs[2])
        demo_states = frozen_state_tokens(actor, tokenizer, demo_current, demo_frames["instruction"].to_pylist(),
                                          runtime=runtime)
    del actor  # the critics read the states only: free its memory (GBs for the paper preset) first
    horizon = {task: params.sim.task_horizon(task) for task in set(frames["task"].to_pylist())}
    y = value_targets(frames["episode_id"].to_pylist(), frames["t"].to_numpy(), frames["length"].to_numpy(),
                      np.array([o == "success" for o in frames["outcome"].to_pylist()]),
                      np.array([horizon[t] for t in frames["task"].to_pylist()]))
    cfg = CriticConfig(kind=hp.kind)
    with process_group(world, runtime.device):
        scores = score_pool(
            cfg, states, np.asarray(frames["proprio"].to_pylist(), np.float32), y, frames["episode_id"].to_pylist(),
            folds=hp.cross_fit_folds, steps=hp.steps, batch_size=hp.batch_size, lr=hp.lr, seed=hp.seed,
            workers=hp.workers, runtime=runtime, world=world)
    if not world.writes:
        return dest
    chosen = scores.in_sample if hp.scoring == "in_sample" else scores.cross_fit
    with ArtifactWriter(dest, kind="critic", stage="critic", round=round, config_hash=chash, inputs=inputs,
                        extra={"trainable_parameters": scores.critics[0].trainable_parameter_count(),
                               "critic": cfg.model_dump(), "scoring": hp.scoring,
                               **runtime_lineage(runtime, world)}) as tmp:
        write_parquet(pa.table({
            "episode_id": frames["episode_id"], "t": frames["t"], "value": pa.array(chosen, pa.float64()),
            "value_in_sample": pa.array(scores.in_sample, pa.float64()),
            "value_cross_fit": pa.array(scores.cross_fit, pa.float64()), "target": pa.array(y, pa.float64()),
            "fold": pa.array(scores.fold, pa.int32())}), tmp / VALUES_FILE)
        if hp.score_demonstrations:
            in_sample, cross_fit = score_outside_pool(
                scores, demo_states, np.asarray(demo_frames["proprio"].to_pylist(), np.float32), runtime=runtime)
            write_parquet(pa.table({
                "episode_id": demo_frames["episode_id"], "t": demo_frames["t"],
                "value": pa.array(in_sample if hp.scoring == "in_sample" else cross_fit, pa.float64()),
                "value_in_sample": pa.array(in_sample, pa.float64()),
                "value_cross_fit": pa.array(cross_fit, pa.float64())}), tmp / DEMO_VALUES_FILE)
        (tmp / CALIBRATION_FILE).write_text(
            json.dumps(calibration_table(scores.cross_fit, y, hp.calibration_bins), indent=2) + "\n")
        write_parquet(pa.Table.from_pylist(scores.log), tmp / "train_log.parquet")
        # critic_0 scored in-sample; critic_<k+1> is cross-fit fold k's
        for k, critic in enumerate(scores.critics):
            save_file({n: p.cpu().contiguous() for n, p in critic.state_dict().items()}, tmp / f"critic_{k}.safetensors")
    return dest


def _successful_demonstrations(demos: Artifact) -> tuple[pa.Table, torch.Tensor]:
    """The frames and cached current tokens of the demonstrations that train (successful ones)."""
    features = load_features(demos)
    frames = training_demonstrations(features.frames)
    return frames, features.current[torch.tensor(frames["feature_row"].to_numpy())]
