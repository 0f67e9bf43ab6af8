"""The shared artifact store: a DVC remote (here a local folder, as a shared file system or an
S3/SSH remote would be) round trip: repro, push, a fresh clone, pull, and nothing left to run."""

import os
import shutil
import subprocess
import sys

import pytest

DVC = shutil.which("dvc") or os.path.join(os.path.dirname(sys.executable), "dvc")
STAGE = "python -c \"import pathlib; pathlib.Path('out').mkdir(); pathlib.Path('out/x.txt').write_text('artifact')\""


def _run(*command, cwd):
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
           "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    done = subprocess.run(list(command), cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{command}: {done.stdout}{done.stderr}"
    return done.stdout


@pytest.mark.skipif(not os.path.exists(DVC), reason="dvc is not installed")
def test_push_clone_pull_and_nothing_to_run(tmp_path):
    origin, store, clone = tmp_path / "origin", tmp_path / "store", tmp_path / "clone"
    origin.mkdir()
    _run("git", "init", "-q", cwd=origin)
    _run(DVC, "init", "-q", cwd=origin)
    _run(DVC, "remote", "add", "-d", "store", str(store), cwd=origin)
    _run(DVC, "stage", "add", "-q", "-n", "make", "-o", "out", STAGE, cwd=origin)
    _run(DVC, "repro", "-q", cwd=origin)
    _run("git", "add", "-A", cwd=origin)
    _run("git", "commit", "-qm", "pipeline", cwd=origin)
    _run(DVC, "push", "-q", cwd=origin)
    _run("git", "clone", "-q", str(origin), str(clone), cwd=tmp_path)
    _run(DVC, "pull", "-q", cwd=clone)
    assert (clone / "out/x.txt").read_text() == "artifact"
    assert "up to date" in _run(DVC, "status", cwd=clone)
