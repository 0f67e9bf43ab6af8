"""The Parquet manifest of a collection: one row per episode (a public contract read with Polars)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pave_core.artifacts import Artifact, IntegrityError
from pave_core.episodes.splits import check_split

MANIFEST_FILE = "manifest.parquet"

MANIFEST_SCHEMA = pa.schema([
    ("episode_id", pa.string()),
    ("task", pa.string()),
    ("instruction", pa.string()),
    ("init_state_id", pa.int64()),
    ("split", pa.string()),
    ("round", pa.int32()),
    ("policy_version", pa.string()),
    ("action_source", pa.string()),
    ("outcome", pa.string()),
    ("length", pa.int32()),
    ("strategy", pa.string()),  # the scripted expert's strategy; null for a policy's episode
    ("behaviour", pa.string()),  # the strategy its trajectory followed (pave_core/sim/behaviour.py)
    ("file", pa.string()),  # path inside the collection artifact
    ("sha256", pa.string()),
])


def write_parquet(table: pa.Table, path: Path, metadata: dict[str, str] | None = None) -> None:
    """Deterministic Parquet: fixed compression, no statistics that vary, optional lineage metadata."""
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
    pq.write_table(table, path, compression="zstd", write_statistics=True)


def manifest_row(meta, file: str, sha256: str) -> dict:
    """The manifest row of one episode (an :class:`~pave_core.episodes.mcap_episode.EpisodeMeta`)
    stored at ``file`` inside its collection."""
    return {**{name: getattr(meta, name) for name in MANIFEST_SCHEMA.names[:-2]}, "file": file, "sha256": sha256}


def write_manifest(rows: Iterable[dict], path: Path) -> None:
    ordered = sorted(rows, key=lambda row: row["episode_id"])
    write_parquet(pa.Table.from_pylist(ordered, schema=MANIFEST_SCHEMA), path)


def read_manifest(collection: Artifact, splits: str | set[str]) -> pl.DataFrame:
    """The verified manifest of a collection artifact, refusing episodes of splits not allowed."""
    path = collection.file(MANIFEST_FILE)
    table = pq.read_table(path)
    if not table.schema.equals(MANIFEST_SCHEMA, check_metadata=False):
        raise IntegrityError(f"{path}: manifest schema differs from the contract")
    frame = pl.from_arrow(table)
    check_split(frame.iter_rows(named=True), splits, str(path))
    return frame


def episode_file(collection: Artifact, row: dict) -> Path:
    """Path of one manifest row's episode, after checking it against both hash records."""
    path = collection.file(row["file"])
    if collection.files[row["file"]] != row["sha256"]:
        raise IntegrityError(f"{path}: manifest sha256 disagrees with {collection.path}/ARTIFACT.json")
    return path
