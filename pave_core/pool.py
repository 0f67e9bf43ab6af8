"""The cumulative experience pool D_<=r (eq. 18), chained round by round: pool_r names the
features artifacts of rounds 1..r by path and hash, so no earlier artifact is ever rewritten and a
reader refuses a member that changed since the pool was made."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch

from pave_core.artifacts import Artifact, IntegrityError, open_artifact
from pave_core.features import FRAMES_FILE, load_features

POOL_FILE = "pool.json"


def pool_members(pool: Artifact) -> list[Artifact]:
    """The member features artifacts, each checked against the hash the pool recorded."""
    members = []
    for record in json.loads(pool.file(POOL_FILE).read_text())["members"]:
        member = open_artifact(record["path"], kind="features")
        if member.hash != record["hash"]:
            raise IntegrityError(f"{member.path}: changed since pool {pool.path} was made "
                                 f"(recorded {record['hash'][:12]}, found {member.hash[:12]})")
        members.append(member)
    return members


def write_pool(out_dir: Path, previous: list[Artifact], new: Artifact | None) -> None:
    members = previous + ([new] if new is not None else [])
    records = [{"path": m.path.as_posix(), "hash": m.hash, "round": m.round} for m in members]
    (out_dir / POOL_FILE).write_text(json.dumps({"members": records}, indent=2) + "\n")


def pool_frames(members: list[Artifact]) -> pa.Table:
    """The frames of every pooled anchor, members in round order (no tokens are loaded)."""
    return pa.concat_tables([pq.read_table(member.file(FRAMES_FILE)) for member in members])


def pool_anchors(members: list[Artifact]) -> tuple[pa.Table, torch.Tensor]:
    """(frames of every pooled anchor, their cached current tokens), members in round order."""
    loaded = [load_features(member) for member in members]
    frames = pa.concat_tables([f.frames for f in loaded])
    current = torch.cat([f.current[torch.tensor(f.frames["feature_row"].to_numpy())] for f in loaded])
    return frames, current
