"""actor (round r >= 1): re-initialised from the base actor every round and trained on the
demonstrations plus the labelled pool D_<=r, sampled demo_share : 1 - demo_share (paper 3:1,
eq. 19), each labelled condition dropped to null with probability label_dropout (data/r<r>/actor).
A pooled anchor labelled no_action (its chunk ineligible, or filtered out by a control) still trains
the predictive losses on its valid pairs; only its actions are masked.

Then data/r<r>/condition_use.json: does the new actor read its condition? On every labelled chunk
it trained on, its flow-matching loss under the chunk's own label, the flipped one and null (the
same noise and flow time under all three), per stratum (demo or pool, task) and label, with the
base actor, which never saw a rollout label, measured on the same chunks as the reference. A flip
gain near zero means no test-time condition can move the policy (Table 8's gap closes)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pave_core.artifacts import Artifact, open_artifact, write_bytes_atomic
from pave_core.diagnostics import CONDITION_USE_FILE, at_most_per_group, condition_use, label_reader_flip_gain
from pave_core.distributed import current_world
from pave_core.features import load_features
from pave_core.labels import LABELS_FILE, NO_ACTION, anchor_labels
from pave_core.episodes.splits import episode_start
from pave_core.models.actor import CONFIG_FILE, load_actor
from pave_core.models.config import ActorConfig
from pave_core.models.tokenizer import load_tokenizer
from pave_core.normalizer import NORMALIZER_FILE, Normalizer
from pave_core.pool import pool_members
from pave_core.train.actor import PREDICTIVE_ONLY, TrainingPart, build_training_set, condition_losses
from stages.actor import actor_config, train_into
from stages.common import (DATA_ROOT, ENCODER_READS, StageError, artifact_dir, existing_output, require_made_from,
                           run_in_ranks, stage_params, stage_runtime)

READS = (*ENCODER_READS, "actor", "evolve", "runtime")
CONDITION_USE_DRAWS = 2  # (noise, tau) draws averaged per chunk: ~1 min per round on the evolve profile
# labelled chunks measured per stratum and label at most: all 35,102 of the default's round 1 took
# about 15 min after its actor's 27 min of training on 2 cores, 1000 each 3.6 min, flip gains within their SEs
CONDITION_USE_CHUNKS = 1000
# and in all: the default's 9 strata and labels stay at 1000 each; LIBERO-Object's 30 at 1000 took
# over 7 min after 27 min of training, at 400 each they take what the default's do
CONDITION_USE_TOTAL = 12_000


def round_inputs(round: int, data_root: Path) -> tuple[Artifact, Artifact, Artifact, Artifact]:
    """The artifacts round ``round``'s actor trains from: demo features, base actor, labels, pool."""
    return (open_artifact(artifact_dir("features", 0, data_root), kind="features"),
            open_artifact(artifact_dir("actor", 0, data_root), kind="actor"),
            open_artifact(artifact_dir("labels", round, data_root), kind="labels"),
            open_artifact(artifact_dir("pool", round, data_root), kind="pool"))


def training_parts(demos: Artifact, labels_artifact: Artifact, pool: Artifact, demo_share: float) -> list[TrainingPart]:
    """The demonstrations and every pooled features artifact, each anchor under its label."""
    require_made_from(labels_artifact, pool)
    labels_file = labels_artifact.file(LABELS_FILE)
    try:
        label_of = anchor_labels(pq.read_table(labels_file))
    except ValueError as err:
        raise StageError(f"{labels_file}: {err}; rerun relabel") from None

    def condition(label: str | None) -> str | None:
        return PREDICTIVE_ONLY if label == NO_ACTION else label

    def demo_condition(frame: dict) -> str | None:  # a demonstration without a label is not trained on
        return condition(label_of.get((frame["episode_id"], frame["t"])))

    def pool_condition(frame: dict) -> str:
        return condition(label_of.get((frame["episode_id"], frame["t"]), NO_ACTION))

    parts = [TrainingPart(load_features(demos), demo_condition, demo_share, group="demo")]
    return parts + [TrainingPart(load_features(m), pool_condition, 1 - demo_share, group="pool")
                    for m in pool_members(pool)]


def measure_condition_use(round: int, data_root: Path, draws: int = CONDITION_USE_DRAWS, seed: int = 0,
                          device: str = "cpu", chunks: int = CONDITION_USE_CHUNKS) -> dict:
    """Round ``round``'s actor and the base actor on the labelled chunks of the round's training
    set, at most ``chunks`` per stratum and label and CONDITION_USE_TOTAL in all (drawn with
    ``seed``): loss under own / flipped / null condition per stratum and label (condition_use)."""
    demos, base, labels, pool = round_inputs(round, data_root)
    actor_artifact = open_artifact(artifact_dir("actor", round, data_root), kind="actor")
    if labels.hash not in {record["hash"] for record in actor_artifact.meta["inputs"]}:
        raise StageError(f"{actor_artifact.path}: trained on other labels than {labels.path} holds now")
    config = ActorConfig.model_validate_json(actor_artifact.file(CONFIG_FILE).read_text())
    # the sampling shares (evolve.demo_share) weight batches, not a chunk's loss: any value serves
    data = build_training_set(training_parts(demos, labels, pool, demo_share=0.5), config.horizon_fractions,
                              config.chunk_size, Normalizer.load(base.file(NORMALIZER_FILE)))
    conditions = np.asarray(data.conditions)
    labelled = np.flatnonzero(np.isin(conditions, ["positive", "negative"]))
    strata = np.char.add(np.char.add(data.groups[labelled].astype(str), "/"), data.tasks[labelled].astype(str))
    kept = at_most_per_group(np.char.add(np.char.add(strata, "/"), conditions[labelled]), chunks, seed,
                             CONDITION_USE_TOTAL)
    rows, strata = labelled[kept], strata[kept]
    starts = np.array([episode_start(e) for e in data.episodes[rows]])  # attempts of one start: one cluster
    result = {"round": round, "labels": labels.hash, "draws": draws, "seed": seed, "device": str(device),
              "chunks_per_stratum_and_label": chunks, "chunks_in_all_at_most": CONDITION_USE_TOTAL}
    chunks, masks = data.chunks[rows].numpy(), data.chunk_mask[rows].numpy()
    reader = {stratum: label_reader_flip_gain(chunks[strata == stratum], masks[strata == stratum],
                                              conditions[rows][strata == stratum]) for stratum in set(strata.tolist())}
    for key, artifact in (("actor", actor_artifact), ("base", base)):  # one model on the device at a time
        losses = condition_losses(load_actor(artifact.path), data, load_tokenizer(artifact.path), rows, draws, seed,
                                  device=device)
        result[key] = {"artifact": artifact.hash,
                       "strata": condition_use(losses, conditions[rows], strata, starts, reader)}
    return result


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    params, chash = stage_params(params_file, READS)
    dest = artifact_dir("actor", round, data_root)
    demos, base, labels_artifact, pool = round_inputs(round, data_root)
    if existing_output(dest, chash, [demos, base, labels_artifact, pool], reads=pool_members(pool)) is None and \
            not run_in_ranks(params.actor.processes, "actor.processes", dest, "stages.evolve", round, params_file,
                             data_root):
        base.verify()  # its weights are loaded by path as the starting point
        parts = training_parts(demos, labels_artifact, pool, params.evolve.demo_share)
        train_into(dest, round, params, chash, actor_config(params, demos), parts,
                   [demos, base, labels_artifact, pool], Normalizer.load(base.file(NORMALIZER_FILE)), init_from=base)
    if current_world().rank != 0:  # rank 0 measures, once, after the world has trained
        return dest
    use_file = data_root / f"r{round}" / CONDITION_USE_FILE
    actor_hash = open_artifact(dest, kind="actor").hash
    if not use_file.is_file() or json.loads(use_file.read_text()).get("actor", {}).get("artifact") != actor_hash:
        print(f"condition use of actor@{round} on its labelled training chunks ...", flush=True)
        measured = measure_condition_use(round, data_root, device=stage_runtime(params).device)
        write_bytes_atomic(use_file, (json.dumps(measured, indent=1, sort_keys=True) + "\n").encode())
    return dest
