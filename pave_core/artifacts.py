"""Write-once artifact directories with lineage (the paper's data-isolation protocol, Appendix A).

Every stage output is a directory holding its files and an ``ARTIFACT.json``: the artifact kind,
round, producing stage, the stage's config hash, the sha256 of every file, the hashes of the input
artifacts it was derived from, the policy version that produced its data and the package version.

A stage writes into a hidden temporary sibling directory and only a complete, hashed, fsynced
directory is renamed into place, so a stage killed at any point leaves nothing a reader accepts:
readers require ``ARTIFACT.json`` and verify each file's hash before use.

No creation time is recorded on purpose: the same params and seeds must give the same bytes so
that DVC's cache holds; lineage is carried by hashes instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

ARTIFACT_FILE = "ARTIFACT.json"
_HASH_CHUNK = 1 << 20


class ArtifactError(Exception):
    """Base class: an artifact is missing, incomplete, tampered with or of the wrong kind."""


class MissingArtifactError(ArtifactError):
    pass


class IntegrityError(ArtifactError):
    pass


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pave")
    except PackageNotFoundError:
        return "0+unknown"


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(_HASH_CHUNK):
            digest.update(block)
    return digest.hexdigest()


def canonical_json(value: Any) -> bytes:
    """The one serialisation used for hashing: sorted keys, no whitespace, UTF-8."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()


def sha256_json(value: Any) -> str:
    return hashlib.sha256(canonical_json(value)).hexdigest()


def fsync_file(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write a file so that it either exists complete or not at all (temp file, fsync, rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


@dataclass(frozen=True)
class Artifact:
    """A finished artifact directory, as read back from its ``ARTIFACT.json``."""

    path: Path
    meta: dict[str, Any]
    hash: str  # sha256 of ARTIFACT.json: the artifact's identity in lineage records

    @property
    def kind(self) -> str:
        return self.meta["kind"]

    @property
    def round(self) -> int:
        return self.meta["round"]

    @property
    def config_hash(self) -> str:
        return self.meta["config_hash"]

    @property
    def files(self) -> dict[str, str]:
        return self.meta["files"]

    def file(self, name: str) -> Path:
        """Path of one of the artifact's files, after checking its sha256 against the record."""
        if name not in self.files:
            raise MissingArtifactError(f"{self.path / name}: not a file of artifact {self.path}")
        path = self.path / name
        if not path.is_file():
            raise IntegrityError(f"{path}: listed in {ARTIFACT_FILE} but missing")
        actual = sha256_file(path)
        if actual != self.files[name]:
            raise IntegrityError(
                f"{path}: sha256 mismatch (recorded {self.files[name][:12]}, found {actual[:12]})"
            )
        return path

    def verify(self) -> None:
        """Re-hash every file and check that no file was added or removed."""
        for name in self.files:
            self.file(name)
        on_disk = {p.relative_to(self.path).as_posix() for p in self.path.rglob("*") if p.is_file()}
        extra = sorted(on_disk - set(self.files) - {ARTIFACT_FILE})
        if extra:
            raise IntegrityError(f"{self.path / extra[0]}: file not recorded in {ARTIFACT_FILE}")


def find_artifact_root(path: Path) -> Path:
    """The artifact directory holding ``path`` (the path itself or its nearest ancestor)."""
    path = Path(path).absolute()
    for candidate in (path, *path.parents):
        if (candidate / ARTIFACT_FILE).is_file():
            return candidate
    raise MissingArtifactError(f"{path}: not inside an artifact (no {ARTIFACT_FILE} found)")


def open_artifact(path: Path | str, kind: str | None = None) -> Artifact:
    """Open a finished artifact; refuse a missing one, an unfinished one, or one of another kind."""
    path = Path(path)
    record = path / ARTIFACT_FILE
    if not path.exists():
        raise MissingArtifactError(f"{path}: input artifact does not exist (run its stage first)")
    if not record.is_file():
        raise MissingArtifactError(f"{path}: no {ARTIFACT_FILE}: not a finished artifact")
    raw = record.read_bytes()
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as err:
        raise IntegrityError(f"{record}: not valid JSON ({err})") from None
    if kind is not None and meta.get("kind") != kind:
        raise ArtifactError(f"{path}: artifact kind is {meta.get('kind')!r}, expected {kind!r}")
    return Artifact(path=path, meta=meta, hash=hashlib.sha256(raw).hexdigest())


def lineage_record(artifact: Artifact) -> dict[str, str]:
    """How an output names one of its inputs."""
    return {"path": artifact.path.as_posix(), "kind": artifact.kind, "hash": artifact.hash}


def lineage_metadata(**artifacts: Artifact) -> dict[str, str]:
    """Parquet key-value metadata naming the artifacts a sidecar was derived from."""
    return {f"pave.{name}_hash": artifact.hash for name, artifact in artifacts.items()}


class ArtifactWriter:
    """Context manager that stages an artifact in a temp dir and renames it into place on success.

    ``dest`` must not exist: finished artifacts are never overwritten (DVC removes a stage's
    outputs itself before rerunning it). On an exception the temp dir is deleted; on a kill it is
    left as a hidden ``.<name>.tmp-*`` directory without ``ARTIFACT.json``, which readers refuse.
    """

    def __init__(
        self,
        dest: Path | str,
        *,
        kind: str,
        stage: str,
        round: int,
        config_hash: str,
        inputs: Sequence[Artifact] = (),
        policy_version: str | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        self.dest = Path(dest)
        self.meta: dict[str, Any] = {
            "kind": kind,
            "stage": stage,
            "round": round,
            "config_hash": config_hash,
            "inputs": [lineage_record(a) for a in inputs],
            "policy_version": policy_version,
            "package_version": package_version(),
            **(extra or {}),
        }
        self.dir: Path | None = None

    def __enter__(self) -> Path:
        if self.dest.exists():
            raise ArtifactError(f"{self.dest}: already exists; artifacts are never overwritten")
        self.dest.parent.mkdir(parents=True, exist_ok=True)
        self.dir = Path(tempfile.mkdtemp(prefix=f".{self.dest.name}.tmp-", dir=self.dest.parent))
        return self.dir

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.dir is not None
        if exc_type is not None:
            shutil.rmtree(self.dir, ignore_errors=True)
            return
        files = {}
        for path in sorted(p for p in self.dir.rglob("*") if p.is_file()):
            fsync_file(path)
            files[path.relative_to(self.dir).as_posix()] = sha256_file(path)
        record = json.dumps({**self.meta, "files": files}, indent=2, sort_keys=True) + "\n"
        write_bytes_atomic(self.dir / ARTIFACT_FILE, record.encode())
        os.chmod(self.dir, 0o755)  # mkdtemp makes it 0700
        os.rename(self.dir, self.dest)
        _fsync_dir(self.dest.parent)
