"""actor: train the actor on cached features (round 0 = the base actor on demonstrations)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pyarrow as pa

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.episodes.manifest import write_parquet
from pave_core.features import ENCODER_FILE, load_features
from pave_core.models.config import actor_config_from_params
from pave_core.train.actor import TrainingPart, build_training_set, train_actor
from stages.common import DATA_ROOT, StageError, existing_output, stage_params

READS = ("model", "actor")
TRAIN_LOG_FILE = "train_log.parquet"


def expert_demonstrations(frame: dict) -> str | None:
    """Round 0 trains on successful expert demonstrations, all labelled positive (sec. 3.3)."""
    return "positive" if frame["action_source"] == "expert" and frame["outcome"] == "success" else None


def run(round: int, params_file: Path, data_root: Path = DATA_ROOT) -> Path:
    if round != 0:
        raise StageError(f"actor --round {round}: only the base actor (round 0) exists in this version")
    params, chash = stage_params(params_file, READS)
    dest = data_root / f"r{round}" / "actor"
    if existing_output(dest, chash) is not None:
        return dest
    features = open_artifact(data_root / f"r{round}" / "features", kind="features")
    config = actor_config_from_params(
        params.model.preset, encoder_path=params.model.encoder_path, backbone_path=params.model.backbone_path,
        local_offset=features.meta["local_offset"], fractions=tuple(features.meta["fractions"]),
        lambda_local=params.actor.lambda_local, lambda_mh=params.actor.lambda_mh,
        use_vision=params.actor.use_vision)
    if config.encoder.model_dump() != features.meta["encoder"]:
        raise StageError(f"{features.path}: made with another encoder config than params.model gives")
    data = build_training_set([TrainingPart(load_features(features), expert_demonstrations)],
                              config.horizon_fractions, config.chunk_size)
    version = hashlib.sha256(f"{chash}:{features.hash}".encode()).hexdigest()[:12]
    hp = params.actor
    with ArtifactWriter(dest, kind="actor", stage="actor", round=round, config_hash=chash,
                        inputs=[features], policy_version=f"actor-r{round}-{version}") as tmp:
        log = train_actor(config, features.file(ENCODER_FILE), data, tmp, steps=hp.steps,
                          batch_size=hp.batch_size, lr=hp.lr, weight_decay=hp.weight_decay,
                          warmup_steps=hp.warmup_steps, label_dropout=hp.label_dropout, seed=hp.seed,
                          log_every=hp.log_every)
        write_parquet(pa.Table.from_pylist(log), tmp / TRAIN_LOG_FILE)
    return dest
