import json

import pytest

from pave_core.artifacts import ArtifactWriter, IntegrityError, open_artifact
from pave_core.pool import POOL_FILE, pool_members, write_pool


def _features(path, payload):
    with ArtifactWriter(path, kind="features", stage="encode", round=1, config_hash="c") as tmp:
        (tmp / "x").write_bytes(payload)
    return open_artifact(path)


def _pool(path, previous, new):
    with ArtifactWriter(path, kind="pool", stage="pool", round=1, config_hash="c") as tmp:
        write_pool(tmp, previous, new)
    return open_artifact(path)


def test_pool_chains_members_by_hash(tmp_path):
    one = _features(tmp_path / "r1", b"1")
    two = _features(tmp_path / "r2", b"2")
    pool1 = _pool(tmp_path / "p1", [], one)
    pool2 = _pool(tmp_path / "p2", pool_members(pool1), two)
    assert [m.hash for m in pool_members(pool2)] == [one.hash, two.hash]
    assert json.loads((tmp_path / "p2" / POOL_FILE).read_text())["members"][0]["path"] == str(tmp_path / "r1")


def test_a_member_that_changed_is_refused(tmp_path):
    one = _features(tmp_path / "r1", b"1")
    pool = _pool(tmp_path / "p1", [], one)
    record = tmp_path / "r1" / "ARTIFACT.json"
    record.write_text(record.read_text().replace('"round": 1', '"round": 7'))
    with pytest.raises(IntegrityError, match="r1: changed since pool"):
        pool_members(pool)


def test_labels_made_from_another_pool_are_refused(tmp_path):
    from stages.common import StageError, require_made_from

    one = _features(tmp_path / "r1", b"1")
    pool = _pool(tmp_path / "p1", [], one)
    other = _pool(tmp_path / "p2", [], _features(tmp_path / "r1b", b"2"))
    with ArtifactWriter(tmp_path / "labels", kind="labels", stage="relabel", round=1, config_hash="c",
                        inputs=[pool]) as tmp:
        (tmp / "labels.parquet").write_bytes(b"x")
    labels = open_artifact(tmp_path / "labels")
    require_made_from(labels, pool)
    with pytest.raises(StageError, match=r"labels: made from another pool than .*p2"):
        require_made_from(labels, other)
