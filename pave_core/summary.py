"""Human-readable lineage and content summaries of artifacts and the files inside them."""

from __future__ import annotations

import os
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq

from pave_core.artifacts import ARTIFACT_FILE, Artifact, ArtifactError, find_artifact_root, open_artifact
from pave_core.episodes.mcap_episode import read_episode


def _source(meta: dict) -> str:
    """Where the weights of a weights artifact (pave_core/weights.py), or the episodes of an
    imported collection (pave_core/episodes/lerobot_v3.py), came from, in one phrase."""
    (kind, record), = meta["source"].items()
    if kind == "lerobot_v3":
        return f"LeRobotDataset v3 {record['path']} ({len(record['files'])} files hashed, fps {record['fps']})"
    if kind == "random_init":
        return f"random init (init_seed {record['init_seed']})"
    if kind == "local":
        return f"local folder {record['path']}"
    return f"{record['package']} {record['version']} {record['file']} sha256={record['sha256'][:12]}"


def _input_path(artifact: Artifact, recorded: str) -> Path:
    """Where an input of ``artifact`` recorded as ``recorded`` is, relative to here: a stage records
    its inputs' paths relative to the directory it ran in, the workspace above ``artifact``, so the
    nearest ancestor of ``artifact`` holding that path (wherever ``show`` is run from)."""
    if Path(recorded).is_absolute():
        return Path(recorded)
    for base in Path(artifact.path).absolute().parents:
        if (base / recorded / ARTIFACT_FILE).is_file():
            return Path(os.path.relpath(base / recorded))
    return Path(recorded)  # not found: open_artifact says so


def lineage_lines(artifact: Artifact, depth: int = 0, seen: set[str] | None = None) -> list[str]:
    """The artifact and, indented below it, the artifacts it was derived from, recursively."""
    seen = set() if seen is None else seen
    meta = artifact.meta
    pad = "  " * depth
    lines = [f"{pad}{artifact.path}  kind={meta['kind']} stage={meta['stage']} round={meta['round']} "
             f"hash={artifact.hash[:12]} config={meta['config_hash'][:12]} "
             f"policy={meta['policy_version']} pave={meta['package_version']}"
             + (f" source={_source(meta)}" if "source" in meta else "")]
    for record in meta["inputs"]:
        if record["hash"] in seen:
            continue
        seen.add(record["hash"])
        try:
            parent = open_artifact(_input_path(artifact, record["path"]))
        except ArtifactError as err:
            lines.append(f"{pad}  {record['path']}  (unavailable: {err})")
            continue
        flag = "" if parent.hash == record["hash"] else "  [CHANGED since this artifact was made]"
        lines += [line + flag if i == 0 else line
                  for i, line in enumerate(lineage_lines(parent, depth + 1, seen))]
    return lines


def _parquet_summary(path: Path, head: int) -> list[str]:
    file = pq.ParquetFile(path)
    kv = {k.decode(): v.decode() for k, v in (file.schema_arrow.metadata or {}).items()
          if not k.startswith(b"ARROW")}
    lines = [f"rows: {file.metadata.num_rows}", "schema:"]
    lines += [f"  {field.name}: {field.type}" for field in file.schema_arrow]
    if kv:
        lines += ["key-value metadata:"] + [f"  {k}: {v}" for k, v in sorted(kv.items())]
    # wide enough that polars never wraps ids across lines; long strings are cut at 40 characters
    with pl.Config(tbl_cols=-1, tbl_width_chars=1000, fmt_str_lengths=40, tbl_hide_dataframe_shape=True):
        lines += ["head:", str(pl.read_parquet(path, n_rows=head))]
    return lines


def _episode_summary(path: Path) -> list[str]:
    episode = read_episode(path)
    lines = [f"{key}: {value}" for key, value in episode.meta.to_strings().items()]
    frames, kept = len(episode.proprio), len(episode.image_steps)
    views = ", ".join(f"{view} {tuple(images.shape[1:])}" for view, images in episode.images.items())
    lines.append(f"frames: {frames} x {views}" if kept == frames else
                 f"frames: {frames}, {kept} of them with images (those the policy read): {views}")
    lines.append(f"successful steps: {int(episode.success.sum())}; action range "
                 f"[{episode.actions.min():.2f}, {episode.actions.max():.2f}]" if len(episode.actions) else
                 "no steps")
    return lines


def describe(path: Path | str, head: int = 5) -> str:
    """Lineage of the artifact holding ``path``, then a summary of ``path`` itself."""
    path = Path(path)
    if not path.exists():
        raise ArtifactError(f"{path}: does not exist")
    root = find_artifact_root(path)  # absolute, as path.absolute() spells it: relative_to below holds
    artifact = open_artifact(os.path.relpath(root))
    lines = ["lineage:"] + ["  " + line for line in lineage_lines(artifact)]
    if path.is_dir():
        lines.append(f"files: {len(artifact.files)}")
        lines += [f"  {name}  {digest[:12]}" for name, digest in list(artifact.files.items())[:10]]
        if len(artifact.files) > 10:
            lines.append(f"  ... and {len(artifact.files) - 10} more")
        return "\n".join(lines)
    name = path.absolute().relative_to(root).as_posix()
    if name != ARTIFACT_FILE:
        artifact.file(name)  # refuses a tampered file before summarising it
    lines.append(f"file: {name}")
    if path.suffix == ".parquet":
        lines += _parquet_summary(path, head)
    elif path.suffix == ".mcap":
        lines += _episode_summary(path)
    return "\n".join(lines)


def find_artifacts(root: Path | str) -> list[Path]:
    root = Path(root)
    if (root / ARTIFACT_FILE).is_file():
        return [root]
    return sorted(p.parent for p in root.rglob(ARTIFACT_FILE) if ".staging" not in p.parts)
