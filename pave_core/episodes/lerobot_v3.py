"""LeRobotDataset v3 <-> our collections (MCAP episodes + manifest); the mapping is docs/lerobot.md.

LIBERO's demonstrations reach users as LeRobotDataset v3 (openpi's conversion), and LeRobot's tools
read nothing else, so a collection goes both ways:

* :func:`export_collection` writes a collection as a v3 dataset (``meta/info.json``,
  ``meta/tasks.parquet``, ``meta/episodes/``, ``meta/stats.json``, ``data/`` and, with video, ``videos/``),
  itself an artifact (kind ``lerobot-v3``) whose ARTIFACT.json names the collection and each episode;
* :func:`import_dataset` reads a v3 folder into a collection artifact of ``demo`` episodes with fresh
  init-state ids; its ARTIFACT.json names the sha256 of every source file it read and each episode's
  source ``episode_index``.

An episode of ours has L actions and L + 1 observations; a v3 episode has N frames, each an
observation and an action. Export writes L + 1 frames, the last carrying a copy of the last action;
import reads N frames as N - 1 steps (the last frame's action has no observation after it), so a
round trip returns the same steps. Every inconsistency of a source dataset is refused with one
:class:`LeRobotFormatError` naming the file and the key.
"""

from __future__ import annotations

import io
import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from PIL import Image

from pave_core.artifacts import ARTIFACT_FILE, ArtifactError, ArtifactWriter, open_artifact, sha256_file, sha256_json
from pave_core.episodes.manifest import MANIFEST_FILE, episode_file, manifest_row, read_manifest, write_manifest
from pave_core.episodes.mcap_episode import (CONTROL_PERIOD_NS, Episode, EpisodeMeta, EpisodeWriter,
                                             read_episode)
from pave_core.episodes.splits import SPLITS, init_state_ids
from pave_core.sim.env import Observation
from pave_core.sim.tasks import TASKS

CODEBASE_VERSION = "v3.0"
INFO_FILE = "meta/info.json"
TASKS_FILE = "meta/tasks.parquet"
STATS_FILE = "meta/stats.json"
EPISODES_DIR = "meta/episodes"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = f"{EPISODES_DIR}/{CHUNK_FILE}.parquet"
DATA_PATH = f"data/{CHUNK_FILE}.parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
EXPORT_KIND = "lerobot-v3"
SOURCE_KIND = "lerobot_v3"  # an import's record of its source in ARTIFACT.json
# Each exported episode's split, a column of meta/episodes: it travels with the episode table when
# the dataset is copied or rewritten without our ARTIFACT.json, and the import refuses non-demo rows.
SPLIT_COLUMN = "pave/split"
# LeRobot's own default: a data timestamp must be this close to a decoded video frame's.
TIMESTAMP_TOLERANCE_S = 1e-4
# Imported demonstrations take ids from the middle of the demo block, clear of the ids collect
# gives its scripted demos (the block's start), so both can sit in one pool.
DEFAULT_ID_OFFSET = 500_000
EXPORT_FPS = round(1e9 / CONTROL_PERIOD_NS)
DEFAULT_VCODEC = "libsvtav1"  # LeRobot's default encoder; its loaders decode it
# LeRobot's encoder settings (a keyframe every 2 frames, for random access); SVT-AV1's fastest preset
_VIDEO_OPTIONS = {"libsvtav1": {"g": "2", "crf": "30", "preset": "11"}, "libx264": {"g": "2", "crf": "23"}}

PAVE_STATE_NAMES = ["eef_pos_x", "eef_pos_y", "eef_pos_z", "eef_quat_x", "eef_quat_y", "eef_quat_z",
                    "eef_quat_w", "gripper_qpos_0", "gripper_qpos_1"]
ACTION_NAMES = ["dx", "dy", "dz", "dax", "day", "daz", "gripper"]
EXPORT_IMAGE_KEYS = {"global": "observation.images.agentview", "wrist": "observation.images.wrist"}
# A source's proprio layouts we can turn into ours (eef pos 3, quat xyzw 4, gripper qpos 2):
# ours as is, or openpi's LIBERO state (eef pos 3, robosuite's axis-angle of the quat 3, gripper 2).
STATE_LAYOUTS = {"pave9": 9, "libero8": 8}
_INDEX_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
                   "index": "int64", "task_index": "int64"}


class LeRobotFormatError(ArtifactError):
    """A LeRobot dataset that is not the v3 layout this reads, or a collection that cannot be one
    (an ArtifactError, so the stages' CLI reports it in one line like any other bad input)."""


@dataclass(frozen=True)
class KeyMap:
    """Which source features are our two cameras, proprio and action, the proprio's layout, and
    whether the source's images are ours mirrored left-right.

    ``mirror``: openpi's LIBERO images are LIBERO's renders turned 180 degrees (its training
    preprocessing), and LIBERO's renders are upside down (OpenGL's bottom row first), so they are
    our upright renders of the same scene mirrored left-right (docs/libero.md, "Cameras"); the
    import mirrors them back so that imported and collected LIBERO episodes look alike.
    """

    agentview: str
    wrist: str
    state: str
    action: str
    state_layout: str
    mirror: bool


PRESETS = {
    "libero": KeyMap("image", "wrist_image", "state", "actions", "libero8", mirror=True),  # openpi's conversion
    "pave": KeyMap(EXPORT_IMAGE_KEYS["global"], EXPORT_IMAGE_KEYS["wrist"], "observation.state", "action", "pave9",
                   mirror=False),
}


def axisangle_to_quat(axisangle: np.ndarray) -> np.ndarray:
    """(n, 3) axis-angle -> (n, 4) quaternions xyzw; the inverse of robosuite's quat2axisangle,
    which openpi's LIBERO state holds (w = cos(angle / 2), so the quaternion's sign comes back too)."""
    axisangle = np.asarray(axisangle, np.float64)
    angle = np.linalg.norm(axisangle, axis=1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    xyz = np.where(angle > 1e-12, axisangle / safe * np.sin(angle / 2), 0.0)
    return np.concatenate([xyz, np.cos(angle / 2)], axis=1)


def state_to_proprio(state: np.ndarray, layout: str) -> np.ndarray:
    """A source's (n, d) state as our (n, 9) proprio."""
    if layout == "pave9":
        return np.asarray(state, np.float32)
    if layout == "libero8":
        quat = axisangle_to_quat(state[:, 3:6])
        return np.concatenate([state[:, :3], quat, state[:, 6:8]], axis=1).astype(np.float32)
    raise LeRobotFormatError(f"unknown state layout {layout!r} (known: {', '.join(STATE_LAYOUTS)})")


# The suites of openpi's LIBERO dataset, whose 40 instructions are distinct; libero_90 repeats some
# of them in other scenes, so its tasks are named by --task only.
_NAMED_BY_INSTRUCTION = {spec.instruction.lower(): name for name, spec in TASKS.items()
                         if spec.family == "robosuite" or spec.suite in ("libero_spatial", "libero_object",
                                                                        "libero_goal", "libero_10")}


def registered_task(instruction: str) -> str | None:
    """The registered task (pave_core/sim/tasks.py) given ``instruction``, e.g. ``libero_object.0``
    for "pick up the alphabet soup and place it in the basket", so imported LIBERO demos carry the
    task name our env's episodes of that task have; None for an instruction of no registered task."""
    return _NAMED_BY_INSTRUCTION.get(" ".join(instruction.lower().split()))


def task_slug(instruction: str) -> str:
    """A task name from a source's task string, fit for episode file names."""
    return re.sub(r"[^a-z0-9]+", "_", instruction.lower()).strip("_") or "task"


# ---------------------------------------------------------------- writing v3 (export)


def _png(image: np.ndarray) -> bytes:
    """PNG bytes (lossless, what LeRobot embeds for image features), fixed settings for fixed bytes."""
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", compress_level=6)
    return buffer.getvalue()


def _vector_type(size: int) -> pa.DataType:
    return pa.list_(pa.float32(), size)  # fixed-size list: what datasets' Sequence(length) stores


def _image_struct() -> pa.DataType:
    return pa.struct([("bytes", pa.binary()), ("path", pa.string())])  # datasets' Image()


def _export_features(image_size: int, video: bool, video_info: dict[str, dict]) -> dict:
    """info.json's features of an export (docs/lerobot.md has the table)."""
    image = {"shape": [image_size, image_size, 3], "names": ["height", "width", "channels"]}
    features = {key: {"dtype": "video" if video else "image", **image, **({"info": video_info[key]} if video else {})}
                for key in EXPORT_IMAGE_KEYS.values()}
    features["observation.state"] = {"dtype": "float32", "shape": [9], "names": PAVE_STATE_NAMES}
    features["action"] = {"dtype": "float32", "shape": [7], "names": ACTION_NAMES}
    features["next.reward"] = {"dtype": "float32", "shape": [1], "names": None}
    features["next.success"] = {"dtype": "bool", "shape": [1], "names": None}
    features["next.done"] = {"dtype": "bool", "shape": [1], "names": None}
    for name, dtype in _INDEX_FEATURES.items():
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _data_schema(video: bool) -> pa.Schema:
    """The data Parquet's columns, typed as LeRobot's features become Arrow types."""
    images = [] if video else [(key, _image_struct()) for key in EXPORT_IMAGE_KEYS.values()]
    return pa.schema(images + [
        ("observation.state", _vector_type(9)), ("action", _vector_type(7)), ("next.reward", pa.float32()),
        ("next.success", pa.bool_()), ("next.done", pa.bool_()), ("timestamp", pa.float32()),
        ("frame_index", pa.int64()), ("episode_index", pa.int64()), ("index", pa.int64()),
        ("task_index", pa.int64())])


def _frame_steps(episode: Episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Actions, rewards and success of an episode's L + 1 frames: step t's for frame t, and for the
    last frame (whose observation no action followed) copies of the last step's (zeros without one)."""
    def pad(values: np.ndarray, width: tuple[int, ...], dtype) -> np.ndarray:
        tail = values[-1:] if len(values) else np.zeros((1, *width), dtype)
        return np.concatenate([values, tail]).astype(dtype)

    return (pad(episode.actions, (7,), np.float32), pad(episode.rewards, (), np.float32),
            pad(episode.success, (), bool))


def _episode_frames(episode: Episode, episode_index: int, first_index: int, task_index: int,
                    video: bool) -> pa.Table:
    """One episode as v3 data rows: observation t with action t (see :func:`_frame_steps`)."""
    frames = episode.meta.length + 1
    actions, rewards, success = _frame_steps(episode)
    columns = {} if video else {key: [{"bytes": _png(image), "path": None} for image in episode.images[view]]
                                for view, key in EXPORT_IMAGE_KEYS.items()}
    columns.update({
        "observation.state": list(episode.proprio), "action": list(actions), "next.reward": rewards,
        "next.success": success, "next.done": np.arange(frames) == frames - 1,
        "timestamp": (np.arange(frames) / EXPORT_FPS).astype(np.float32),
        "frame_index": np.arange(frames), "episode_index": np.full(frames, episode_index),
        "index": first_index + np.arange(frames), "task_index": np.full(frames, task_index)})
    return pa.Table.from_pydict(columns, schema=_data_schema(video))


class _VideoWriter:
    """One camera's frames of every episode, in order, into one MP4 (LeRobot concatenates the
    episodes of a file the same way and finds each by its from_timestamp)."""

    def __init__(self, path: Path, size: int, vcodec: str) -> None:
        import av  # only video needs PyAV; every pave-stage command would pay its import otherwise

        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its whole config per file; errors only
        self._av = av
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.frames = path, 0
        self._container = av.open(str(path), "w", format="mp4")
        try:
            self._stream = self._container.add_stream(vcodec, rate=EXPORT_FPS, options=_VIDEO_OPTIONS.get(vcodec, {}))
        except ValueError as err:  # PyAV's unknown codec, an FFmpeg refusal
            self._container.close()
            raise LeRobotFormatError(f"--vcodec {vcodec}: PyAV cannot encode with it ({err})") from None
        self._stream.width = self._stream.height = size
        self._stream.pix_fmt = "yuv420p"

    def add(self, images: np.ndarray) -> None:
        for image in images:
            frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = self.frames
            self._container.mux(self._stream.encode(frame))
            self.frames += 1

    def close(self) -> dict:
        """Finish the file; returns the feature's ``info`` as LeRobot records it."""
        self._container.mux(self._stream.encode())
        self._container.close()
        return {"video.height": self._stream.height, "video.width": self._stream.width,
                "video.codec": self._stream.codec_context.codec.canonical_name, "video.pix_fmt": "yuv420p",
                "video.fps": EXPORT_FPS, "video.channels": 3, "is_depth_map": False, "has_audio": False}


# The statistics LeRobot's stats writer (lerobot.datasets.compute_stats) keeps of every feature but
# strings, in its order: LeRobot estimates the quantiles from per-episode histograms; these are exact.
QUANTILES = (1, 10, 50, 90, 99)


def _stats(values: np.ndarray) -> dict:
    """LeRobot's statistics of a feature over frames (axis 0) of (n, d) values (bools as 0 / 1)."""
    values = np.asarray(values, np.float64)
    stats = {"min": values.min(0), "max": values.max(0), "mean": values.mean(0), "std": values.std(0),
             "count": np.array([len(values)])}
    for q in QUANTILES:
        stats[f"q{q:02d}"] = np.quantile(values, q / 100, axis=0)
    return {key: value.tolist() for key, value in stats.items()}


def _quantile_of_counts(counts: np.ndarray, q: float) -> float:
    """np.quantile's (linear) q-quantile of values 0..len(counts) - 1 that occur counts[v] times each:
    exact, without holding every pixel of a dataset in memory."""
    cumulative = np.cumsum(counts)
    position = q * (cumulative[-1] - 1)
    # the k-th smallest value (from 0) is the first whose cumulative count exceeds k
    below, above = np.searchsorted(cumulative, [np.floor(position), np.ceil(position)], side="right")
    return below + (position - np.floor(position)) * (above - below)


class _ImageStats:
    """Per-channel statistics of images scaled to [0, 1], shaped (3, 1, 1) as LeRobot's are, from
    the count of each channel's 256 values."""

    def __init__(self) -> None:
        self.images, self.counts = 0, np.zeros((3, 256), np.int64)

    def add(self, images: np.ndarray) -> None:
        self.images += len(images)
        for channel in range(3):
            self.counts[channel] += np.bincount(images[..., channel].ravel(), minlength=256)

    def result(self) -> dict:
        levels = np.arange(256) / 255.0
        pixels = self.counts.sum(1)
        mean = self.counts @ levels / pixels
        std = np.sqrt(np.maximum(self.counts @ levels ** 2 / pixels - mean ** 2, 0.0))
        seen = self.counts > 0
        stats = {"min": levels[seen.argmax(1)], "max": levels[255 - seen[:, ::-1].argmax(1)], "mean": mean,
                 "std": std, "count": [self.images]}
        for q in QUANTILES:
            stats[f"q{q:02d}"] = np.array([_quantile_of_counts(channel, q / 100) for channel in self.counts]) / 255.0
        return {key: value if key == "count" else value.reshape(3, 1, 1).tolist() for key, value in stats.items()}


def _tasks_table(tasks: list[str]) -> pa.Table:
    """meta/tasks.parquet as LeRobot writes it with pandas: task_index, indexed by the task string
    (the pandas metadata is what makes LeRobot's ``pd.read_parquet`` index it by task)."""
    columns = [{"name": name, "field_name": name, "pandas_type": kind, "numpy_type": numpy, "metadata": None}
               for name, kind, numpy in (("task_index", "int64", "int64"), ("task", "unicode", "object"))]
    pandas = {"index_columns": ["task"], "column_indexes": [], "columns": columns,
              "creator": {"library": "pyarrow", "version": pa.__version__}}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    return table.replace_schema_metadata({"pandas": json.dumps(pandas)})


def _json_bytes(value) -> bytes:
    """JSON as LeRobot writes its meta files (indented, insertion order), ending in a newline."""
    return (json.dumps(value, indent=4, sort_keys=False) + "\n").encode()


class _DatasetWriter:
    """A v3 dataset being written into ``root``: episodes appended one at a time (one data file,
    one row group per episode as LeRobot writes them; with ``vcodec``, one MP4 per camera), the
    meta files written by :meth:`finish`."""

    def __init__(self, root: Path, tasks: list[str], vcodec: str | None) -> None:
        self.root, self.tasks, self.vcodec = root, tasks, vcodec
        self.frames, self.image_size, self.episodes = 0, None, []
        path = root / DATA_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True)
        self._data = pq.ParquetWriter(path, _data_schema(vcodec is not None), compression="snappy")
        self._videos: dict[str, _VideoWriter] = {}
        self._image_stats = {key: _ImageStats() for key in EXPORT_IMAGE_KEYS.values()}
        self._columns: dict[str, list[np.ndarray]] = {}  # every other feature's values, episode by episode

    def add(self, episode: Episode, path: Path) -> None:
        size = episode.meta.image_size
        if self.image_size not in (None, size):
            raise LeRobotFormatError(f"{path}: image_size {size}, but earlier episodes have {self.image_size}")
        self.image_size = size
        index, length = len(self.episodes), episode.meta.length + 1
        frames = _episode_frames(episode, index, self.frames, self.tasks.index(episode.meta.instruction),
                                 self.vcodec is not None)
        self._data.write_table(frames)
        for key in frames.column_names:
            if key not in self._image_stats:
                self._columns.setdefault(key, []).append(np.asarray(frames.column(key).to_pylist()).reshape(length, -1))
        row = {"episode_index": index, "tasks": [episode.meta.instruction], "length": length, "data/chunk_index": 0,
               "data/file_index": 0, "dataset_from_index": self.frames, "dataset_to_index": self.frames + length,
               SPLIT_COLUMN: episode.meta.split}
        for view, key in EXPORT_IMAGE_KEYS.items():
            self._image_stats[key].add(episode.images[view])
            if self.vcodec is not None:
                row.update(self._add_video(key, episode.images[view]))
        self.episodes.append({**row, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        self.frames += length

    def _add_video(self, key: str, images: np.ndarray) -> dict:
        """Append one episode's frames to the camera's MP4; its meta/episodes columns."""
        if key not in self._videos:
            path = self.root / VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            self._videos[key] = _VideoWriter(path, self.image_size, self.vcodec)
        video = self._videos[key]
        start = video.frames / EXPORT_FPS
        video.add(images)
        return {f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                f"videos/{key}/from_timestamp": start, f"videos/{key}/to_timestamp": video.frames / EXPORT_FPS}

    def close(self) -> dict[str, dict]:
        """Close the data and video files (also after an error); the video features' info."""
        self._data.close()
        return {key: video.close() for key, video in self._videos.items()}

    def finish(self, video_info: dict[str, dict]) -> None:
        """meta/: episodes, tasks, stats and info.json."""
        episodes_path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), episodes_path)
        pq.write_table(_tasks_table(self.tasks), self.root / TASKS_FILE)
        features = _export_features(self.image_size, self.vcodec is not None, video_info)
        stats = {key: self._image_stats[key].result() if key in self._image_stats else
                 _stats(np.concatenate(self._columns[key])) for key in features}  # info.json's order
        (self.root / STATS_FILE).write_bytes(_json_bytes(stats))
        count = len(self.episodes)
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": "panda", "total_episodes": count,
                "total_frames": self.frames, "total_tasks": len(self.tasks), "chunks_size": 1000,
                "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": EXPORT_FPS,
                "splits": {"train": f"0:{count}"}, "data_path": DATA_PATH,
                "video_path": VIDEO_PATH if self.vcodec is not None else None, "features": features}
        (self.root / INFO_FILE).write_bytes(_json_bytes(info))


def export_collection(collection_dir: Path | str, out: Path | str, *, video: bool = False,
                      vcodec: str = DEFAULT_VCODEC) -> Path:
    """Write collection ``collection_dir`` as a LeRobotDataset v3 at ``out`` (never overwritten):
    images as PNG structs in the data Parquet, or with ``video`` as one MP4 per camera. Censored
    episodes without a step (lost workers) are left out; an episode missing images is refused."""
    collection = open_artifact(collection_dir, "collection")
    rows = [row for row in read_manifest(collection, set(SPLITS)).sort("episode_id").to_dicts()
            if row["length"] > 0 or row["outcome"] != "censored"]
    if not rows:
        raise LeRobotFormatError(f"{collection.path}: no episode with a step to export")
    options = {"video": video, "vcodec": vcodec if video else None}
    artifact = ArtifactWriter(out, kind=EXPORT_KIND, stage="export-lerobot", round=max(r["round"] for r in rows),
                              config_hash=sha256_json(options), inputs=[collection], extra={"export": options})
    with artifact as tmp:
        writer = _DatasetWriter(tmp, sorted({row["instruction"] for row in rows}), options["vcodec"])
        try:
            for row in rows:
                path = episode_file(collection, row)
                episode = read_episode(path)
                episode.require_every_image(path)
                writer.add(episode, path)
        finally:
            video_info = writer.close()
        writer.finish(video_info)
        # which episode each episode_index is: lineage, and what import checks (split, task names)
        artifact.meta["episodes"] = [{"episode_index": index, **{k: row[k] for k in (
            "episode_id", "task", "split", "init_state_id", "outcome", "sha256")}} for index, row in enumerate(rows)]
    return Path(out)


# ---------------------------------------------------------------- reading v3 (import)


@dataclass(frozen=True)
class _SourceEpisode:
    """One row of meta/episodes: where its frames and video segments are."""

    index: int
    length: int
    first: int  # dataset_from_index
    data_file: str
    video_files: dict[str, tuple[str, float]]  # key -> (file, from_timestamp)


class _Source:
    """A v3 folder being read: its checked info.json and the sha256 of every file read so far."""

    def __init__(self, root: Path, keys: KeyMap) -> None:
        self.root, self.keys, self.files = root, keys, {}
        self.info = self._read_info()
        self.fps = self.info["fps"]
        self.image_size = self._check_features()

    def path(self, name: str) -> Path:
        """A file of the dataset, its sha256 recorded for lineage; a missing one is refused."""
        path = self.root / name
        if not path.is_file():
            raise LeRobotFormatError(f"{path}: missing")
        if name not in self.files:
            self.files[name] = sha256_file(path)
        return path

    def fail(self, name: str, message: str) -> LeRobotFormatError:
        return LeRobotFormatError(f"{self.root / name}: {message}")

    def _read_info(self) -> dict:
        if not (self.root / INFO_FILE).is_file():
            raise self.fail(INFO_FILE, "missing: not a LeRobotDataset folder")
        try:
            info = json.loads(self.path(INFO_FILE).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise self.fail(INFO_FILE, f"not valid JSON ({err})") from None
        if not isinstance(info, dict):
            raise self.fail(INFO_FILE, "not a JSON object")
        if info.get("codebase_version") != CODEBASE_VERSION:
            raise self.fail(INFO_FILE, f"codebase_version {info.get('codebase_version')!r}; this reads "
                                       f"{CODEBASE_VERSION!r} (LeRobot converts older datasets)")
        for key, kind in (("fps", (int, float)), ("features", dict), ("data_path", str), ("total_episodes", int),
                          ("total_frames", int)):
            if not isinstance(info.get(key), kind) or isinstance(info.get(key), bool):
                raise self.fail(INFO_FILE, f"key {key!r} missing or not a {kind}")
        if info["fps"] <= 0:
            raise self.fail(INFO_FILE, f"fps {info['fps']} is not positive")
        return info

    def feature(self, key: str, role: str) -> dict:
        feature = self.info["features"].get(key)
        if not isinstance(feature, dict):
            raise self.fail(INFO_FILE, f"features has no {key!r} (the {role}; name another with --{role}-key); "
                                       f"it has {sorted(self.info['features'])}")
        return feature

    def _check_features(self) -> int:
        """The cameras' common square size, after checking every mapped feature's dtype and shape."""
        sizes = set()
        for role, key in (("agentview", self.keys.agentview), ("wrist", self.keys.wrist)):
            feature = self.feature(key, role)
            shape = list(feature.get("shape") or [])
            if feature.get("dtype") not in ("image", "video"):
                raise self.fail(INFO_FILE, f"features.{key}.dtype is {feature.get('dtype')!r}, expected image or video")
            if feature["dtype"] == "video" and not isinstance(self.info.get("video_path"), str):
                raise self.fail(INFO_FILE, f"features.{key} is a video but key 'video_path' is missing")
            if len(shape) != 3 or shape[2] != 3 or shape[0] != shape[1]:
                raise self.fail(INFO_FILE, f"features.{key}.shape is {shape}; this reads square RGB images "
                                           "[size, size, 3] (our episodes have one image_size)")
            sizes.add(shape[0])
        if len(sizes) != 1:
            raise self.fail(INFO_FILE, f"features {self.keys.agentview!r} and {self.keys.wrist!r} differ in size "
                                       f"({sorted(sizes)}); our episodes have one image_size")
        if self.keys.state_layout not in STATE_LAYOUTS:
            raise LeRobotFormatError(f"unknown state layout {self.keys.state_layout!r} (known: {', '.join(STATE_LAYOUTS)})")
        for role, key, size in (("state", self.keys.state, STATE_LAYOUTS[self.keys.state_layout]),
                                ("action", self.keys.action, 7)):
            shape = list(self.feature(key, role).get("shape") or [])
            if shape != [size]:
                raise self.fail(INFO_FILE, f"features.{key}.shape is {shape}, expected [{size}]"
                                + (f" (state layout {self.keys.state_layout})" if role == "state" else ""))
        return sizes.pop()

    def is_video(self, key: str) -> bool:
        return self.info["features"][key]["dtype"] == "video"

    def _columns(self, name: str, columns: list[str], optional: tuple[str, ...] = ()) -> pa.Table:
        """Those columns of one Parquet file of the dataset, and those of ``optional`` it has; a
        missing one of ``columns`` is refused by name."""
        path = self.path(name)
        try:
            present = set(pq.read_schema(path).names)
            missing = [c for c in columns if c not in present]
            if missing:
                raise self.fail(name, f"no column {missing[0]!r}")
            return pq.read_table(path, columns=columns + [c for c in optional if c in present])
        except (pa.ArrowException, OSError) as err:
            raise self.fail(name, f"unreadable Parquet ({type(err).__name__}: {err})") from None

    def tasks(self) -> dict[int, str]:
        """task_index -> task string. LeRobot writes the table with pandas, the strings as its index:
        a column named ``task``, or (an unnamed index, as LeRobot 0.4 writes it) the column the
        pandas metadata names."""
        path = self.path(TASKS_FILE)
        try:
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError) as err:
            raise self.fail(TASKS_FILE, f"unreadable Parquet ({type(err).__name__}: {err})") from None
        column = "task"
        if column not in schema.names and b"pandas" in (schema.metadata or {}):
            index = json.loads(schema.metadata[b"pandas"]).get("index_columns") or [None]
            column = index[0] if isinstance(index[0], str) else column
        table = self._columns(TASKS_FILE, ["task_index", column])
        return dict(zip(table.column("task_index").to_pylist(), table.column(column).to_pylist()))

    def episodes(self) -> list[_SourceEpisode]:
        """meta/episodes, checked: indices 0..N-1, contiguous frame ranges of the stated lengths."""
        names = sorted(p.relative_to(self.root).as_posix() for p in (self.root / EPISODES_DIR).glob("*/*.parquet"))
        if not names:
            raise self.fail(EPISODES_DIR, "no chunk-*/file-*.parquet")
        video_keys = [k for k in (self.keys.agentview, self.keys.wrist) if self.is_video(k)]
        columns = ["episode_index", "length", "dataset_from_index", "dataset_to_index", "data/chunk_index",
                   "data/file_index"] + [f"videos/{k}/{c}" for k in video_keys
                                         for c in ("chunk_index", "file_index", "from_timestamp")]
        rows = [(name, row) for name in names for row in self._columns(name, columns, (SPLIT_COLUMN,)).to_pylist()]
        rows.sort(key=lambda item: item[1]["episode_index"])
        if len(rows) != self.info["total_episodes"]:
            raise self.fail(INFO_FILE, f"total_episodes is {self.info['total_episodes']} but {EPISODES_DIR} "
                                       f"lists {len(rows)}")
        episodes, frames = [], 0
        for expected, (name, row) in enumerate(rows):
            if row["episode_index"] != expected:
                raise self.fail(name, f"episode_index {row['episode_index']} where {expected} was expected "
                                      "(indices must run 0..total_episodes-1)")
            if row["dataset_from_index"] != frames:
                raise self.fail(name, f"episode {expected}: dataset_from_index {row['dataset_from_index']}, "
                                      f"but the episodes before it end at {frames}")
            if row["length"] < 1 or row["dataset_to_index"] - row["dataset_from_index"] != row["length"]:
                raise self.fail(name, f"episode {expected}: length {row['length']} but dataset_to_index - "
                                      f"dataset_from_index is {row['dataset_to_index'] - row['dataset_from_index']}")
            if row.get(SPLIT_COLUMN, "demo") != "demo":
                raise self.fail(name, f"episode {expected}: {SPLIT_COLUMN} is {row[SPLIT_COLUMN]!r}; imports become "
                                      "demonstrations, so only demo episodes may come back")
            frames = row["dataset_to_index"]
            location = {"chunk_index": row["data/chunk_index"], "file_index": row["data/file_index"]}
            episodes.append(_SourceEpisode(
                index=expected, length=row["length"], first=row["dataset_from_index"],
                data_file=self.info["data_path"].format(**location),
                video_files={k: (self.info["video_path"].format(
                    video_key=k, chunk_index=row[f"videos/{k}/chunk_index"], file_index=row[f"videos/{k}/file_index"]),
                    row[f"videos/{k}/from_timestamp"]) for k in video_keys}))
        if frames != self.info["total_frames"]:
            raise self.fail(INFO_FILE, f"total_frames is {self.info['total_frames']} but the episodes hold {frames}")
        return episodes

    def data_columns(self) -> list[str]:
        images = [k for k in (self.keys.agentview, self.keys.wrist) if not self.is_video(k)]
        optional = [k for k in ("next.success", "next.reward") if k in self.info["features"]]
        return images + [self.keys.state, self.keys.action, *optional, *_INDEX_FEATURES]

    def frames(self, episodes: list[_SourceEpisode]) -> Iterator[tuple[_SourceEpisode, pa.Table]]:
        """Each episode's data rows, one data file in memory at a time, checked against meta/episodes."""
        table, loaded = None, None
        for episode in episodes:
            if episode.data_file != loaded:
                table, loaded = self._columns(episode.data_file, self.data_columns()), episode.data_file
            index = table.column("index").to_numpy()
            rows = table.filter(pa.array((index >= episode.first) & (index < episode.first + episode.length)))
            self._check_rows(episode, rows)
            yield episode, rows

    def _check_rows(self, episode: _SourceEpisode, rows: pa.Table) -> None:
        name, e = episode.data_file, episode.index
        if rows.num_rows != episode.length:
            raise self.fail(name, f"episode {e}: {rows.num_rows} rows with index in [{episode.first}, "
                                  f"{episode.first + episode.length}), meta/episodes says length {episode.length}")
        column = lambda key: rows.column(key).to_numpy()  # noqa: E731
        if not np.array_equal(column("index"), episode.first + np.arange(episode.length)):
            raise self.fail(name, f"episode {e}: column 'index' is not in order")
        if not np.all(column("episode_index") == e):
            raise self.fail(name, f"episode {e}: column 'episode_index' holds other episodes in its index range")
        if not np.array_equal(column("frame_index"), np.arange(episode.length)):
            raise self.fail(name, f"episode {e}: column 'frame_index' is not 0..{episode.length - 1}")
        if len(set(column("task_index").tolist())) != 1:
            raise self.fail(name, f"episode {e}: column 'task_index' changes within the episode; "
                                  "an episode of ours has one instruction")
        steps = np.diff(column("timestamp").astype(np.float64))
        if np.any(np.abs(steps - 1 / self.fps) > TIMESTAMP_TOLERANCE_S):
            raise self.fail(name, f"episode {e}: column 'timestamp' does not advance by 1/fps = {1 / self.fps:.6g} s")

    def vectors(self, rows: pa.Table, key: str, size: int, episode: _SourceEpisode) -> np.ndarray:
        """A vector (or scalar, size 1) column as (n, size) float64, refused unless finite and of that size."""
        array = rows.column(key).combine_chunks()
        if array.null_count:
            raise self.fail(episode.data_file, f"episode {episode.index}: column {key!r} has nulls")
        if pa.types.is_list(array.type) or pa.types.is_fixed_size_list(array.type) or pa.types.is_large_list(array.type):
            lengths = set(pc.list_value_length(array).to_pylist())
            if lengths != {size}:
                raise self.fail(episode.data_file, f"column {key!r} holds lists of length {sorted(lengths)}, "
                                                   f"{INFO_FILE} says [{size}]")
            array = array.flatten()
        elif size != 1:
            raise self.fail(episode.data_file, f"column {key!r} is not a list column ({array.type})")
        values = array.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, size)
        if not np.all(np.isfinite(values)):
            raise self.fail(episode.data_file, f"episode {episode.index}: column {key!r} holds a non-finite value")
        return values

    def images(self, rows: pa.Table, key: str, episode: _SourceEpisode) -> np.ndarray:
        """One camera's frames of an episode: PNG/JPEG structs of the data file, or the MP4's frames
        at from_timestamp + timestamp."""
        if self.is_video(key):
            name, start = episode.video_files[key]
            times = start + rows.column("timestamp").to_numpy().astype(np.float64)
            frames = self._decode_video(name, times, key, episode)
        else:
            structs = rows.column(key).combine_chunks()
            if not pa.types.is_struct(structs.type) or structs.type.get_field_index("bytes") < 0:
                raise self.fail(episode.data_file, f"column {key!r} is {structs.type}, not an image struct {{bytes, path}}")
            frames = []
            for data in structs.field("bytes").to_pylist():
                if data is None:
                    raise self.fail(episode.data_file, f"episode {episode.index}: column {key!r} has an image "
                                                       "without bytes (external image files are not read)")
                try:
                    frames.append(np.asarray(Image.open(io.BytesIO(data)).convert("RGB")))
                except OSError as err:
                    raise self.fail(episode.data_file, f"episode {episode.index}: column {key!r}: "
                                                       f"undecodable image ({err})") from None
            frames = np.stack(frames)
        if frames.shape[1:] != (self.image_size, self.image_size, 3):
            where = episode.video_files[key][0] if self.is_video(key) else episode.data_file
            raise self.fail(where, f"episode {episode.index}: {key!r} images are {list(frames.shape[1:])}, "
                                   f"{INFO_FILE} says {[self.image_size, self.image_size, 3]}")
        return frames

    def _decode_video(self, name: str, times: np.ndarray, key: str, episode: _SourceEpisode) -> np.ndarray:
        """The frames nearest ``times`` (seconds), each within LeRobot's tolerance of one decoded."""
        import av  # see _VideoWriter

        path = self.path(name)
        decoded: list[tuple[float, np.ndarray]] = []
        try:
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                container.seek(max(int(times[0] / stream.time_base) - 1, 0), backward=True, any_frame=False,
                               stream=stream)
                for frame in container.decode(stream):
                    if frame.pts is None:
                        continue
                    time = float(frame.pts * stream.time_base)
                    if time >= times[0] - TIMESTAMP_TOLERANCE_S:
                        decoded.append((time, frame.to_ndarray(format="rgb24")))
                    if time >= times[-1] - TIMESTAMP_TOLERANCE_S:
                        break
        except (av.FFmpegError, IndexError) as err:
            raise self.fail(name, f"unreadable video ({type(err).__name__}: {err})") from None
        if not decoded:
            raise self.fail(name, f"episode {episode.index}: no frame from {times[0]:.4f} s "
                                  f"(videos/{key}/from_timestamp)")
        stamps = np.array([t for t, _ in decoded])
        nearest = np.abs(times[:, None] - stamps[None, :]).argmin(1)
        off = np.abs(stamps[nearest] - times)
        if np.any(off > TIMESTAMP_TOLERANCE_S):
            at = times[np.argmax(off > TIMESTAMP_TOLERANCE_S)]  # the first frame missing
            raise self.fail(name, f"episode {episode.index}: no frame at {at:.4f} s (videos/{key}/from_timestamp "
                                  "+ timestamp)")
        return np.stack([decoded[i][1] for i in nearest])


def _our_export(root: Path) -> dict[int, dict]:
    """The episode records of a dataset this module exported (source episode_index -> record), after
    verifying its files; empty for any other dataset. Refuses one holding other splits than demo:
    imported episodes are demonstrations, and dev or held-out episodes must never become that."""
    if not (root / ARTIFACT_FILE).is_file():
        return {}
    artifact = open_artifact(root)
    if artifact.kind != EXPORT_KIND:
        return {}
    artifact.verify()
    records = {r["episode_index"]: r for r in artifact.meta.get("episodes", [])}
    for record in records.values():
        if record["split"] != "demo":
            raise LeRobotFormatError(f"{root / ARTIFACT_FILE}: episode {record['episode_index']} "
                                     f"({record['episode_id']}) is from split {record['split']!r}; imports become "
                                     "demonstrations, so only demo episodes may come back")
    return records


def _steps(source: _Source, rows: pa.Table, episode: _SourceEpisode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Actions, rewards and success of the N - 1 steps of an N-frame episode. Without next.success
    the episode is taken as a successful demonstration (success after its last step); the last
    frame's next.success, whose action is dropped, counts for the last step."""
    length = episode.length - 1
    actions = source.vectors(rows, source.keys.action, 7, episode)[:length].astype(np.float32)
    if "next.success" in source.info["features"]:
        flags = source.vectors(rows, "next.success", 1, episode)[:, 0] != 0
        success = flags[:length].copy()
        if length:
            success[-1] |= flags[-1]
    else:
        success = np.arange(length) == length - 1
    if "next.reward" in source.info["features"]:
        rewards = source.vectors(rows, "next.reward", 1, episode)[:length, 0].astype(np.float32)
    else:
        rewards = success.astype(np.float32)
    return actions, rewards, success


def import_dataset(src: Path | str, out: Path | str, keys: KeyMap = PRESETS["libero"], *, task: str | None = None,
                   id_offset: int = DEFAULT_ID_OFFSET) -> Path:
    """Import the LeRobotDataset v3 folder ``src`` as a collection artifact ``out`` (never overwritten)
    of ``demo`` episodes with fresh init-state ids from ``id_offset`` into the demo block. ``task``
    names every episode's task (a registered name, or one made of lower-case letters, digits and
    ``_``: it is part of episode file names); by default our export's names, else the registered
    task with the source's task string, else that string's slug."""
    if task is not None and task not in TASKS and task_slug(task) != task:
        raise LeRobotFormatError(f"--task {task!r}: not a registered task, nor a name of lower-case letters, digits "
                                 f"and '_' (it is part of episode file names; e.g. {task_slug(task)!r})")
    # here, not at the top: stages/cli imports this module (its defaults) for every command
    from pave_core.collect import EPISODES_DIR as OUR_EPISODES
    from pave_core.collect import EpisodeJob

    root = Path(src)
    source = _Source(root, keys)
    tasks = source.tasks()
    episodes = source.episodes()
    exported = _our_export(root)
    try:
        ids = init_state_ids("demo", len(episodes), id_offset)
    except ValueError as err:
        raise LeRobotFormatError(f"--id-offset {id_offset}: {err}") from None
    for episode in episodes:  # hash every file read before anything is written: the import's identity
        source.path(episode.data_file)
        for name, _ in episode.video_files.values():
            source.path(name)
    config_hash = sha256_json({"keys": asdict(keys), "task": task, "id_offset": id_offset, "files": source.files})
    policy_version = f"lerobot-v3:{source.files[INFO_FILE][:12]}"
    records, rows = [], []
    # ARTIFACT.json's "source" holds one record keyed by its kind, as the weights artifact's does
    extra = {"source": {SOURCE_KIND: {"path": root.as_posix(), "fps": source.fps, "keys": asdict(keys),
                                      "state_dim": STATE_LAYOUTS[keys.state_layout], "files": source.files}}}
    artifact = ArtifactWriter(out, kind="collection", stage="import-lerobot", round=0, config_hash=config_hash,
                              policy_version=policy_version, extra=extra)
    with artifact as tmp:
        for (episode, frames), init_state_id in zip(source.frames(episodes), ids):
            task_index = frames.column("task_index")[0].as_py()
            if task_index not in tasks:
                raise source.fail(episode.data_file, f"episode {episode.index}: task_index {task_index} is not in "
                                                     f"{TASKS_FILE}")
            instruction = tasks[task_index]
            name = (task or exported.get(episode.index, {}).get("task") or registered_task(instruction)
                    or task_slug(instruction))
            job = EpisodeJob(name, init_state_id, "demo", 0)
            proprio = state_to_proprio(source.vectors(frames, keys.state, STATE_LAYOUTS[keys.state_layout], episode),
                                       keys.state_layout)
            images = {view: source.images(frames, key, episode)
                      for view, key in (("global", keys.agentview), ("wrist", keys.wrist))}
            if keys.mirror:
                images = {view: np.ascontiguousarray(frames_[:, :, ::-1]) for view, frames_ in images.items()}
            actions, rewards, success = _steps(source, frames, episode)
            file = f"{OUR_EPISODES}/{job.episode_id}.mcap"
            writer = EpisodeWriter(tmp / file)
            for t in range(episode.length):
                writer.add_observation(Observation(images["global"][t], images["wrist"][t], proprio[t, :3],
                                                   proprio[t, 3:7], proprio[t, 7:9], np.zeros(0)))
                if t < len(actions):
                    writer.add_step(actions[t], rewards[t], success[t], "expert", policy_version)
            outcome = "censored" if not len(actions) else "success" if success.any() else "failure"
            meta = EpisodeMeta(episode_id=job.episode_id, task=name, instruction=instruction,
                               init_state_id=init_state_id, split="demo", round=0, policy_version=policy_version,
                               action_source="expert", outcome=outcome, length=len(actions),
                               config_hash=config_hash, image_size=source.image_size)
            writer.finish(meta)
            rows.append(manifest_row(meta, file, sha256_file(tmp / file)))
            records.append({"episode_id": job.episode_id, "source_episode_index": episode.index,
                            "source_frames": episode.length})
        write_manifest(rows, tmp / MANIFEST_FILE)
        artifact.meta["episodes"] = records  # ARTIFACT.json is written on exit
    return Path(out)
