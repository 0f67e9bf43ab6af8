import os
import signal
import subprocess
import sys

import pytest

from pave_core.artifacts import (ARTIFACT_FILE, ArtifactError, ArtifactWriter, IntegrityError,
                                 MissingArtifactError, open_artifact, sha256_file)


def _write(dest, files, **kw):
    with ArtifactWriter(dest, kind="test", stage="unit", round=kw.pop("round", 0),
                        config_hash="c" * 64, **kw) as tmp:
        for name, data in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_bytes(data)
    return open_artifact(dest)


def test_record_holds_sha256_of_every_file_and_lineage(tmp_path):
    parent = _write(tmp_path / "a", {"x.bin": b"hello"})
    child = _write(tmp_path / "b", {"sub/y.bin": b"world"}, inputs=[parent], policy_version="actor-r0")
    assert parent.files == {"x.bin": sha256_file(tmp_path / "a" / "x.bin")}
    assert child.meta["inputs"] == [{"path": str(tmp_path / "a"), "kind": "test", "hash": parent.hash}]
    assert child.meta["policy_version"] == "actor-r0" and child.meta["package_version"]
    child.verify()


def test_same_content_gives_same_bytes(tmp_path):
    one = _write(tmp_path / "one", {"x": b"1"})
    two = _write(tmp_path / "two", {"x": b"1"})
    assert (one.path / ARTIFACT_FILE).read_bytes() == (two.path / ARTIFACT_FILE).read_bytes()


def test_tampered_file_is_refused_naming_it(tmp_path):
    artifact = _write(tmp_path / "a", {"x.bin": b"hello"})
    (tmp_path / "a" / "x.bin").write_bytes(b"hellO")
    with pytest.raises(IntegrityError, match=r"x\.bin: sha256 mismatch"):
        artifact.file("x.bin")
    with pytest.raises(IntegrityError, match=r"x\.bin"):
        artifact.verify()


def test_added_and_removed_files_are_refused(tmp_path):
    artifact = _write(tmp_path / "a", {"x": b"1", "y": b"2"})
    (tmp_path / "a" / "z").write_bytes(b"3")
    with pytest.raises(IntegrityError, match="z: file not recorded"):
        artifact.verify()
    (tmp_path / "a" / "z").unlink()
    (tmp_path / "a" / "y").unlink()
    with pytest.raises(IntegrityError, match="y: listed in ARTIFACT.json but missing"):
        artifact.verify()


def test_failed_stage_leaves_nothing_and_existing_is_never_overwritten(tmp_path):
    with pytest.raises(RuntimeError):
        with ArtifactWriter(tmp_path / "a", kind="t", stage="s", round=0, config_hash="c") as tmp:
            (tmp / "x").write_bytes(b"partial")
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
    _write(tmp_path / "a", {"x": b"1"})
    with pytest.raises(ArtifactError, match="already exists"):
        _write(tmp_path / "a", {"x": b"2"})
    assert (tmp_path / "a" / "x").read_bytes() == b"1"


def test_missing_and_unfinished_artifacts_are_refused(tmp_path):
    with pytest.raises(MissingArtifactError, match="does not exist"):
        open_artifact(tmp_path / "nope")
    (tmp_path / "half").mkdir()
    with pytest.raises(MissingArtifactError, match="not a finished artifact"):
        open_artifact(tmp_path / "half")
    _write(tmp_path / "a", {"x": b"1"})
    with pytest.raises(ArtifactError, match="kind is 'test', expected 'collection'"):
        open_artifact(tmp_path / "a", kind="collection")


KILLED_WRITER = """
import sys, time
from pathlib import Path
from pave_core.artifacts import ArtifactWriter
with ArtifactWriter(Path(sys.argv[1]), kind="t", stage="s", round=0, config_hash="c") as tmp:
    (tmp / "x").write_bytes(b"partial")
    print("writing", flush=True)
    time.sleep(60)
"""


def test_killed_stage_leaves_no_readable_artifact(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(tmp_path / "a")],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "a").exists()
    leftovers = [p for p in tmp_path.iterdir()]
    assert all(p.name.startswith(".a.tmp-") and not (p / ARTIFACT_FILE).exists() for p in leftovers)
