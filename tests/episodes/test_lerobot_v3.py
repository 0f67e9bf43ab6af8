"""LeRobotDataset v3 import and export: round trips, openpi's LIBERO layout, malformed datasets refused."""

import dataclasses
import io
import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image
from typer.testing import CliRunner

from pave_core.artifacts import ArtifactWriter, open_artifact, sha256_file
from pave_core.episodes.lerobot_v3 import (PRESETS, LeRobotFormatError, axisangle_to_quat, export_collection,
                                           import_dataset)
from pave_core.episodes.manifest import MANIFEST_FILE, manifest_row, read_manifest, write_manifest
from pave_core.episodes.mcap_episode import EpisodeMeta, EpisodeWriter, MissingImagesError, read_episode
from pave_core.episodes.splits import init_state_ids, split_of
from pave_core.sim.env import Observation
from pave_core.summary import describe
from stages.cli import app

SIZE = 16


def _image(t: int, shift: int) -> np.ndarray:
    """A smooth picture (gradients and a moving square), what a video codec keeps closely."""
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    image = np.stack([x * 12 + shift, y * 12, np.full_like(x, 20 + 30 * t)], axis=-1)
    image[2 + t % 8:6 + t % 8, 4:8] = 230
    return np.clip(image, 0, 255).astype(np.uint8)


def _collection(path, lengths=(5, 3), split="demo", instructions=("lift the cube", "stack the cubes")):
    """A collection artifact of episodes with random proprio and actions and smooth images."""
    rng = np.random.default_rng(0)
    rows = []
    with ArtifactWriter(path, kind="collection", stage="test", round=0, config_hash="c" * 64) as tmp:
        for number, (length, state) in enumerate(zip(lengths, init_state_ids(split, len(lengths)))):
            task = ["Lift", "Stack"][number % 2]
            name = f"episodes/r0-{task}-{state:07d}.mcap"
            writer = EpisodeWriter(tmp / name)
            for t in range(length + 1):
                quat = rng.normal(size=4)
                writer.add_observation(Observation(_image(t, 0), _image(t, 60), rng.normal(size=3),
                                                   quat / np.linalg.norm(quat), rng.normal(size=2), rng.normal(size=3)))
                if t < length:
                    writer.add_step(rng.uniform(-1, 1, 7).astype(np.float32), float(t == length - 1),
                                    t == length - 1, "expert", "expert")
            meta = EpisodeMeta(f"r0-{task}-{state:07d}", task, instructions[number % 2], state, split, 0, "expert",
                               "expert", "success", length, "c" * 64, SIZE)
            writer.finish(meta)
            rows.append(manifest_row(meta, name, sha256_file(tmp / name)))
        write_manifest(rows, tmp / MANIFEST_FILE)
    return path


def _episodes(collection_dir):
    collection = open_artifact(collection_dir, "collection")
    frame = read_manifest(collection, {"demo", "evolution", "dev", "heldout"}).sort("episode_id")
    return [read_episode(collection.file(row["file"])) for row in frame.to_dicts()]


def _assert_same_steps(ours, back, image_tolerance=0.0):
    assert len(ours) == len(back)
    for a, b in zip(sorted(ours, key=lambda e: e.meta.instruction), sorted(back, key=lambda e: e.meta.instruction)):
        np.testing.assert_array_equal(b.actions, a.actions)
        np.testing.assert_array_equal(b.proprio, a.proprio)
        np.testing.assert_array_equal(b.success, a.success)
        np.testing.assert_array_equal(b.rewards, a.rewards)
        assert (b.meta.task, b.meta.instruction, b.meta.outcome, b.meta.length) == \
            (a.meta.task, a.meta.instruction, a.meta.outcome, a.meta.length)
        for view in ("global", "wrist"):
            error = np.abs(b.images[view].astype(int) - a.images[view].astype(int))
            assert error.mean() <= image_tolerance, (view, error.mean())


def test_png_export_is_v3_and_imports_back_identical(tmp_path):
    collection = _collection(tmp_path / "demo")
    dataset = export_collection(collection, tmp_path / "v3")
    info = json.loads((dataset / "meta/info.json").read_text())
    assert (info["codebase_version"], info["fps"], info["total_episodes"], info["total_frames"]) == ("v3.0", 20, 2, 10)
    assert info["features"]["observation.images.agentview"] == {
        "dtype": "image", "shape": [SIZE, SIZE, 3], "names": ["height", "width", "channels"]}
    data = pq.read_table(dataset / "data/chunk-000/file-000.parquet")
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), 9)
    assert data.schema.field("observation.images.wrist").type == pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    assert data.column("index").to_pylist() == list(range(10))
    assert data.column("next.done").to_pylist() == [False] * 5 + [True] + [False] * 3 + [True]
    episodes = pq.read_table(dataset / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["episode_index"], e["dataset_from_index"], e["dataset_to_index"], e["tasks"]) for e in episodes] == \
        [(0, 0, 6, ["lift the cube"]), (1, 6, 10, ["stack the cubes"])]
    tasks = pq.read_table(dataset / "meta/tasks.parquet")
    assert tasks.column("task").to_pylist() == ["lift the cube", "stack the cubes"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats = json.loads((dataset / "meta/stats.json").read_text())
    assert stats["action"]["count"] == [10] and np.array(stats["observation.images.agentview"]["mean"]).shape == (3, 1, 1)
    open_artifact(dataset, "lerobot-v3").verify()

    back = import_dataset(dataset, tmp_path / "back", PRESETS["pave"])
    _assert_same_steps(_episodes(collection), _episodes(back))
    artifact = open_artifact(back, "collection")
    source = artifact.meta["source"]["lerobot_v3"]
    assert source["files"]["meta/info.json"] == sha256_file(dataset / "meta/info.json")
    assert set(source["files"]) == {"meta/info.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                                    "data/chunk-000/file-000.parquet"}
    assert [r["source_episode_index"] for r in artifact.meta["episodes"]] == [0, 1]
    assert f"source=LeRobotDataset v3 {dataset} (4 files hashed, fps 20)" in describe(back)  # pave-stage show
    for row in read_manifest(artifact, "demo").to_dicts():
        assert split_of(row["init_state_id"]) == "demo" and row["init_state_id"] >= 500_000


LEROBOT_STATS = ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"]


def _expected_stats(values: np.ndarray, count: int) -> dict:
    """What LeRobot's stats writer estimates, computed exactly: per column of (n, d) values."""
    stats = {"min": values.min(0), "max": values.max(0), "mean": values.mean(0), "std": values.std(0)}
    stats |= {f"q{q:02d}": np.quantile(values, q / 100, axis=0) for q in (1, 10, 50, 90, 99)}
    return {**stats, "count": [count]}


def test_the_exports_stats_are_lerobots_for_every_feature(tmp_path):
    dataset = export_collection(_collection(tmp_path / "demo"), tmp_path / "v3")
    features = json.loads((dataset / "meta/info.json").read_text())["features"]
    stats = json.loads((dataset / "meta/stats.json").read_text())
    assert list(stats) == list(features)  # next.done, next.reward, next.success and the indices too
    assert all(list(feature) == LEROBOT_STATS for feature in stats.values())
    data = pq.read_table(dataset / "data/chunk-000/file-000.parquet")
    for key, feature in features.items():
        if feature["dtype"] == "image":  # per channel over every pixel, in [0, 1], shaped (3, 1, 1) as LeRobot's
            pixels = np.concatenate([np.asarray(Image.open(io.BytesIO(image["bytes"]))).reshape(-1, 3)
                                     for image in data.column(key).to_pylist()]) / 255.0
            expected = {k: v if k == "count" else np.asarray(v).reshape(3, 1, 1)
                        for k, v in _expected_stats(pixels, data.num_rows).items()}
        else:
            expected = _expected_stats(np.asarray(data.column(key).to_pylist(), np.float64).reshape(data.num_rows, -1),
                                       data.num_rows)
        for name, value in expected.items():
            np.testing.assert_allclose(stats[key][name], value, rtol=1e-12, atol=1e-12, err_msg=f"{key} {name}")
    assert stats["next.done"]["mean"] == [0.2]  # 2 of 10 frames end an episode
    assert features["observation.state"]["names"] == [  # the end-effector pose, not joint positions
        "eef_pos_x", "eef_pos_y", "eef_pos_z", "eef_quat_x", "eef_quat_y", "eef_quat_z", "eef_quat_w",
        "gripper_qpos_0", "gripper_qpos_1"]


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_export_and_import_are_deterministic(tmp_path):
    collection = _collection(tmp_path / "demo")
    first, second = (export_collection(collection, tmp_path / name) for name in ("a", "b"))
    assert _files(first) == _files(second)
    one, two = (import_dataset(first, tmp_path / name, PRESETS["pave"]) for name in ("one", "two"))
    assert _files(one) == _files(two)


def test_an_episode_without_every_image_is_refused(tmp_path):
    collection = _collection(tmp_path / "demo")
    path = next((collection / "episodes").glob("*.mcap"))
    episode = read_episode(path)
    writer = EpisodeWriter(tmp_path / "partial.mcap")
    for t in range(episode.meta.length + 1):
        images = (episode.images["global"][t], episode.images["wrist"][t]) if t == 0 else (None, None)
        writer.add_observation(Observation(*images, *np.split(episode.proprio[t], [3, 7]), np.zeros(0)))
        if t < episode.meta.length:
            writer.add_step(episode.actions[t], 0.0, False, "policy", "p")
    writer.finish(episode.meta)
    with ArtifactWriter(tmp_path / "eval", kind="collection", stage="test", round=0, config_hash="c" * 64) as tmp:
        (tmp / "episodes").mkdir()
        shutil.copy(tmp_path / "partial.mcap", tmp / "episodes/e.mcap")
        write_manifest([manifest_row(episode.meta, "episodes/e.mcap", sha256_file(tmp / "episodes/e.mcap"))],
                       tmp / MANIFEST_FILE)
    with pytest.raises(MissingImagesError, match="episodes/e.mcap: has images of 1 of its"):
        export_collection(tmp_path / "eval", tmp_path / "v3")
    assert not (tmp_path / "v3").exists()


def test_video_export_round_trips_within_the_codec_tolerance(tmp_path):
    collection = _collection(tmp_path / "demo")
    first = export_collection(collection, tmp_path / "v3a", video=True)
    second = export_collection(collection, tmp_path / "v3b", video=True)
    video = "videos/observation.images.wrist/chunk-000/file-000.mp4"
    assert (first / video).read_bytes() == (second / video).read_bytes()  # deterministic encoder settings
    info = json.loads((first / "meta/info.json").read_text())
    assert info["features"]["observation.images.wrist"]["dtype"] == "video"
    assert info["features"]["observation.images.wrist"]["info"]["video.codec"] == "av1"
    assert "observation.images.wrist" not in pq.read_schema(first / "data/chunk-000/file-000.parquet").names
    episodes = pq.read_table(first / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["videos/observation.images.wrist/from_timestamp"] for e in episodes] == [0.0, 0.3]
    back = import_dataset(first, tmp_path / "back", PRESETS["pave"])
    _assert_same_steps(_episodes(collection), _episodes(back), image_tolerance=6.0)


def _quat2axisangle(quat):
    """robosuite's quat2axisangle, which openpi applies to the eef quaternion (xyzw) for LIBERO's state."""
    w = np.clip(quat[3], -1.0, 1.0)
    den = np.sqrt(1.0 - w * w)
    return np.zeros(3) if np.isclose(den, 0.0) else quat[:3] * 2.0 * np.arccos(w) / den


def _png(image):
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()


def _write_video(path, frames):
    """An MP4 as LeRobot encodes one (PyAV, AV1, yuv420p, a keyframe every 2 frames), at 10 fps."""
    import av

    path.parent.mkdir(parents=True)
    with av.open(str(path), "w", format="mp4") as container:
        stream = container.add_stream("libsvtav1", rate=10, options={"g": "2", "crf": "30", "preset": "11"})
        stream.width = stream.height = SIZE
        stream.pix_fmt = "yuv420p"
        for pts, image in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(image, format="rgb24")
            frame.pts = pts
            container.mux(stream.encode(frame))
        container.mux(stream.encode())


def _libero_dataset(root, lengths=(4, 3), video=False, tasks=("put the bowl on the plate", "open the drawer")):
    """openpi's LIBERO conversion in miniature, written field by field in the v3 layout: image and
    wrist_image as PNG structs (or, with ``video``, in one MP4 per camera), state 8 (eef pos,
    axis-angle, gripper), actions 7, fps 10, two tasks; tasks.parquet as LeRobot 0.4 writes it
    (the task strings in pandas' unnamed index column)."""
    rng = np.random.default_rng(1)
    tasks = list(tasks)
    cameras = {"image": 0, "wrist_image": 60}  # key -> the shift of its pictures
    image = {"dtype": "video" if video else "image", "shape": [SIZE, SIZE, 3], "names": ["height", "width", "channel"]}
    info = {"codebase_version": "v3.0", "robot_type": "panda", "total_episodes": len(lengths),
            "total_frames": sum(lengths), "total_tasks": 2, "chunks_size": 1000, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500, "fps": 10, "splits": {"train": f"0:{len(lengths)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": {**{key: image for key in cameras},
                         "state": {"dtype": "float32", "shape": [8], "names": ["state"]},
                         "actions": {"dtype": "float32", "shape": [7], "names": ["actions"]},
                         **{k: {"dtype": d, "shape": [1], "names": None} for k, d in (
                             ("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                             ("index", "int64"), ("task_index", "int64"))}}}
    (root / "meta/episodes/chunk-000").mkdir(parents=True)
    (root / "data/chunk-000").mkdir(parents=True)
    (root / "meta/info.json").write_text(json.dumps(info, indent=4))
    pandas = {"index_columns": ["__index_level_0__"], "columns": [
        {"name": n, "field_name": f, "pandas_type": t, "numpy_type": t, "metadata": None}
        for n, f, t in (("task_index", "task_index", "int64"), (None, "__index_level_0__", "unicode"))]}
    pq.write_table(pa.table({"task_index": [0, 1], "__index_level_0__": tasks}).replace_schema_metadata(
        {"pandas": json.dumps(pandas)}), root / "meta/tasks.parquet")
    rows, episodes, quats, start = [], [], [], 0
    for e, length in enumerate(lengths):
        for t in range(length):
            quat = rng.normal(size=4)
            quats.append(quat / np.linalg.norm(quat))
            state = np.concatenate([rng.normal(size=3), _quat2axisangle(quats[-1]), rng.normal(size=2)])
            images = {} if video else {key: {"bytes": _png(_image(t, shift)), "path": None}
                                       for key, shift in cameras.items()}
            rows.append({**images, "state": state.astype(np.float32).tolist(),
                         "actions": rng.uniform(-1, 1, 7).astype(np.float32).tolist(),
                         "timestamp": t / 10, "frame_index": t, "episode_index": e, "index": start + t, "task_index": e % 2})
        videos = {f"videos/{key}/{name}": value for key in cameras for name, value in (
            ("chunk_index", 0), ("file_index", 0), ("from_timestamp", start / 10),
            ("to_timestamp", (start + length) / 10))} if video else {}
        episodes.append({"episode_index": e, "tasks": [tasks[e % 2]], "length": length, "data/chunk_index": 0,
                         "data/file_index": 0, "dataset_from_index": start, "dataset_to_index": start + length,
                         **videos, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        start += length
    if video:
        for key, shift in cameras.items():
            _write_video(root / f"videos/{key}/chunk-000/file-000.mp4",
                         [_image(t, shift) for length in lengths for t in range(length)])
    image_type = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    schema = pa.schema(([] if video else [(key, image_type) for key in cameras]) + [
        ("state", pa.list_(pa.float32(), 8)), ("actions", pa.list_(pa.float32(), 7)), ("timestamp", pa.float32()),
        ("frame_index", pa.int64()), ("episode_index", pa.int64()), ("index", pa.int64()), ("task_index", pa.int64())])
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), root / "data/chunk-000/file-000.parquet")
    pq.write_table(pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet")
    return rows, np.array(quats)


def test_a_libero_dataset_imports_as_demonstrations(tmp_path):
    rows, quats = _libero_dataset(tmp_path / "libero")
    out = import_dataset(tmp_path / "libero", tmp_path / "demo")
    artifact = open_artifact(out, "collection")
    manifest = read_manifest(artifact, "demo").sort("init_state_id").to_dicts()
    assert [(r["task"], r["instruction"], r["length"], r["outcome"], r["init_state_id"]) for r in manifest] == [
        ("libero_goal.8", "put the bowl on the plate", 3, "success", 500_000),  # a registered task's instruction
        ("open_the_drawer", "open the drawer", 2, "success", 500_001)]
    first = read_episode(artifact.file(manifest[0]["file"]))
    # N frames -> N - 1 steps: the last frame's action has no observation after it
    np.testing.assert_array_equal(first.actions, np.array([r["actions"] for r in rows[:3]], np.float32))
    np.testing.assert_allclose(first.proprio[:, 3:7], quats[:4], atol=1e-6)  # axis-angle back to the quaternion
    np.testing.assert_array_equal(first.proprio[:, 7:], np.array([r["state"][6:] for r in rows[:4]], np.float32))
    # openpi's LIBERO images are ours mirrored left-right: the import mirrors them back
    np.testing.assert_array_equal(first.images["wrist"][2], _image(2, 60)[:, ::-1])
    assert first.success.tolist() == [False, False, True] and first.object_pos.shape == (4, 0)
    assert artifact.meta["source"]["lerobot_v3"]["files"]["data/chunk-000/file-000.parquet"] == \
        sha256_file(tmp_path / "libero/data/chunk-000/file-000.parquet")
    assert artifact.meta["source"]["lerobot_v3"]["state_dim"] == 8 and artifact.meta["source"]["lerobot_v3"]["fps"] == 10


def test_an_instruction_of_a_registered_libero_task_imports_under_that_task(tmp_path):
    _libero_dataset(tmp_path / "libero", tasks=("pick up the alphabet soup and place it in the basket",
                                                "Turn on the  stove"))
    manifest = read_manifest(open_artifact(import_dataset(tmp_path / "libero", tmp_path / "demo"), "collection"),
                             "demo").sort("init_state_id")
    # libero_90.20 and .44 give the stove instruction too, in other scenes: the 4 standard suites decide
    assert manifest["task"].to_list() == ["libero_object.0", "libero_goal.7"]


def test_images_are_kept_as_they_are_without_mirror(tmp_path):
    _libero_dataset(tmp_path / "libero")
    keys = dataclasses.replace(PRESETS["libero"], mirror=False)
    artifact = open_artifact(import_dataset(tmp_path / "libero", tmp_path / "demo", keys), "collection")
    first = read_episode(artifact.file(read_manifest(artifact, "demo").sort("init_state_id")["file"][0]))
    np.testing.assert_array_equal(first.images["global"][1], _image(1, 0))


def test_a_libero_video_dataset_imports_within_the_codec_tolerance(tmp_path):
    rows, _ = _libero_dataset(tmp_path / "libero", video=True)
    artifact = open_artifact(import_dataset(tmp_path / "libero", tmp_path / "demo"), "collection")
    manifest = read_manifest(artifact, "demo").sort("init_state_id").to_dicts()
    second = read_episode(artifact.file(manifest[1]["file"]))  # frames 4..6 of the videos, from 0.4 s
    np.testing.assert_array_equal(second.actions, np.array([r["actions"] for r in rows[4:6]], np.float32))
    for view, shift in (("global", 0), ("wrist", 60)):
        error = np.abs(second.images[view].astype(int) - np.stack([_image(t, shift)[:, ::-1] for t in range(3)]))
        assert error.mean() <= 6.0, (view, error.mean())
    assert "videos/wrist_image/chunk-000/file-000.mp4" in artifact.meta["source"]["lerobot_v3"]["files"]
    _edit_parquet(tmp_path / "libero/meta/episodes/chunk-000/file-000.parquet",
                  lambda rows: rows[1].update({"videos/image/from_timestamp": 0.45}))  # between two frames
    with pytest.raises(LeRobotFormatError, match=f"{tmp_path}/libero/videos/image/chunk-000/file-000.mp4: "
                                                 "episode 1: no frame at 0.4500 s"):
        import_dataset(tmp_path / "libero", tmp_path / "again")


def test_libero_axis_angle_inverts_robosuites(tmp_path):
    quats = np.random.default_rng(2).normal(size=(50, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    np.testing.assert_allclose(axisangle_to_quat(np.stack([_quat2axisangle(q) for q in quats])), quats, atol=1e-9)


def _edit_json(path, change):
    info = json.loads(path.read_text())
    change(info)
    path.write_text(json.dumps(info))


def _edit_parquet(path, change):
    rows = pq.read_table(path).to_pylist()
    change(rows)
    pq.write_table(pa.Table.from_pylist(rows), path)


BAD_DATASETS = {
    "no info": (lambda root: (root / "meta/info.json").unlink(), "meta/info.json: missing"),
    "old version": (lambda root: _edit_json(root / "meta/info.json", lambda i: i.update(codebase_version="v2.1")),
                    "meta/info.json: codebase_version 'v2.1'"),
    "no wrist key": (lambda root: _edit_json(root / "meta/info.json", lambda i: i["features"].pop("wrist_image")),
                     "meta/info.json: features has no 'wrist_image'"),
    "state shape": (lambda root: _edit_json(root / "meta/info.json", lambda i: i["features"]["state"].update(shape=[9])),
                    r"meta/info.json: features.state.shape is \[9\], expected \[8\]"),
    "ranges": (lambda root: _edit_parquet(root / "meta/episodes/chunk-000/file-000.parquet",
                                          lambda rows: rows[1].update(dataset_from_index=5)),
               "meta/episodes/chunk-000/file-000.parquet: episode 1: dataset_from_index 5"),
    "no data file": (lambda root: _edit_parquet(root / "meta/episodes/chunk-000/file-000.parquet",
                                                lambda rows: rows[1].update({"data/file_index": 1})),
                     "data/chunk-000/file-001.parquet: missing"),
    "no column": (lambda root: pq.write_table(pq.read_table(root / "data/chunk-000/file-000.parquet").drop(["actions"]),
                                              root / "data/chunk-000/file-000.parquet"),
                  "data/chunk-000/file-000.parquet: no column 'actions'"),
    "list length": (lambda root: _edit_json(root / "meta/info.json", lambda i: i["features"]["actions"].update(shape=[7]))
                    or pq.write_table(pq.read_table(root / "data/chunk-000/file-000.parquet").set_column(
                        3, "actions", pa.array([[0.0] * 6] * 7, pa.list_(pa.float32()))),
                        root / "data/chunk-000/file-000.parquet"),
                    r"data/chunk-000/file-000.parquet: column 'actions' holds lists of length \[6\]"),
}


@pytest.mark.parametrize("case", sorted(BAD_DATASETS))
def test_a_malformed_dataset_is_refused_naming_file_and_key(tmp_path, case):
    break_it, message = BAD_DATASETS[case]
    _libero_dataset(tmp_path / "libero")
    break_it(tmp_path / "libero")
    with pytest.raises(LeRobotFormatError, match=f"{tmp_path}/libero/{message}"):
        import_dataset(tmp_path / "libero", tmp_path / "demo")
    assert not (tmp_path / "demo").exists() and not list(tmp_path.glob(".demo.tmp-*"))


def test_the_cli_refuses_in_one_line_and_never_overwrites(tmp_path):
    _libero_dataset(tmp_path / "libero")
    runner = CliRunner()
    assert runner.invoke(app, ["import-lerobot", str(tmp_path / "libero"), str(tmp_path / "demo")]).exit_code == 0
    again = runner.invoke(app, ["import-lerobot", str(tmp_path / "libero"), str(tmp_path / "demo")])
    assert again.exit_code == 2 and "already exists" in again.output
    (tmp_path / "libero/data/chunk-000/file-000.parquet").unlink()
    bad = runner.invoke(app, ["import-lerobot", str(tmp_path / "libero"), str(tmp_path / "other")])
    assert bad.exit_code == 2
    assert bad.output.strip().splitlines() == [f"error: {tmp_path}/libero/data/chunk-000/file-000.parquet: missing"]
    export = runner.invoke(app, ["export-lerobot", str(tmp_path / "demo"), str(tmp_path / "v3")])
    assert export.exit_code == 0 and (tmp_path / "v3/meta/info.json").is_file()


def test_held_out_episodes_never_come_back_as_demonstrations(tmp_path):
    dataset = export_collection(_collection(tmp_path / "eval", split="heldout"), tmp_path / "v3")
    with pytest.raises(LeRobotFormatError, match="'heldout'; imports become demonstrations"):
        import_dataset(dataset, tmp_path / "demo", PRESETS["pave"])
    assert not (tmp_path / "demo").exists()


def test_held_out_episodes_stay_refused_once_the_dataset_loses_our_artifact_record(tmp_path):
    """Copied or rewritten by other tools, a dataset keeps its meta/episodes table, and each row's split."""
    dataset = export_collection(_collection(tmp_path / "eval", split="heldout"), tmp_path / "v3")
    (dataset / "ARTIFACT.json").unlink()
    with pytest.raises(LeRobotFormatError, match=f"{dataset}/meta/episodes/chunk-000/file-000.parquet: episode 0: "
                                                 "pave/split is 'heldout'"):
        import_dataset(dataset, tmp_path / "demo", PRESETS["pave"])
    assert not (tmp_path / "demo").exists()


def test_a_task_name_that_cannot_name_an_episode_file_is_refused(tmp_path):
    _libero_dataset(tmp_path / "libero")
    with pytest.raises(LeRobotFormatError, match="^--task 'pick/place': not a registered task"):
        import_dataset(tmp_path / "libero", tmp_path / "demo", task="pick/place")
    assert not (tmp_path / "demo").exists()
    manifest = read_manifest(open_artifact(import_dataset(tmp_path / "libero", tmp_path / "demo",
                                                          task="libero_object.2"), "collection"), "demo")
    assert set(manifest["task"]) == {"libero_object.2"}
