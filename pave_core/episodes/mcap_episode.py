"""One episode = one MCAP file.

Channels (log time = step index x control period, so files are byte-identical across runs):
  /camera/global, /camera/wrist  foxglove.RawImage (protobuf, rgb8, upright), observations 0..L
                                 (or those listed in the ``images`` metadata record, see below)
  /proprio                       JSON: eef_pos, eef_quat (xyzw), gripper_qpos, observations 0..L
  /objects                       JSON: privileged object position(s), for probes; never a policy input
  /action                        JSON: 7-D action, action_source, policy_version, steps 0..L-1
  /reward                        JSON: reward, success after the step, steps 0..L-1
and one metadata record ``episode`` with the fields of :class:`EpisodeMeta` (all strings, as MCAP
metadata requires). Per-step ``action_source``/``policy_version`` let readers cut provenance
segments (a correction inside a policy rollout, say) without trusting the episode-level summary.
An episode that kept images of some observations only (an evaluation that rendered a policy's
decision steps) has a second record, ``images``, whose ``steps`` lists their indices; an episode
with every image has none, so its bytes are what they were before such episodes existed.
The file is written to a hidden temp name and renamed when complete: a killed writer leaves no
``.mcap`` behind.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from pave_core.artifacts import package_version

CONTROL_PERIOD_NS = 50_000_000  # 20 Hz control
OUTCOMES = ("success", "failure", "censored")
ACTION_SOURCES = ("expert", "policy", "correction")
CAMERA_TOPICS = {"global": "/camera/global", "wrist": "/camera/wrist"}


class CorruptEpisodeError(ValueError):
    """An episode file that cannot be read completely (truncated, corrupt, or not ours)."""


@dataclass(frozen=True)
class EpisodeMeta:
    episode_id: str
    task: str
    instruction: str
    init_state_id: int
    split: str
    round: int
    policy_version: str
    action_source: str
    outcome: str
    length: int  # number of actions; there are length + 1 observations
    config_hash: str
    image_size: int
    # The scripted expert's strategy (pave_core/sim/experts.py); None when a policy acted.
    strategy: str | None = None
    # The strategy the trajectory followed, as pave_core/sim/behaviour.py reads it; None where the
    # task has no strategies (LIBERO) or the episode was lost before it observed anything.
    behaviour: str | None = None

    def to_strings(self) -> dict[str, str]:
        """MCAP metadata values must be strings: None is written as the empty string."""
        return {key: "" if value is None else str(value) for key, value in asdict(self).items()}

    @classmethod
    def from_strings(cls, data: dict[str, str]) -> "EpisodeMeta":
        ints = {"init_state_id", "round", "length", "image_size"}
        optional = {"strategy", "behaviour"}  # absent from episodes written before they existed
        return cls(**{f.name: int(data[f.name]) if f.name in ints
                      else (data.get(f.name) or None) if f.name in optional else data[f.name] for f in fields(cls)})


class MissingImagesError(ValueError):
    """An episode that kept images of some observations only, read where every one is needed."""


@dataclass
class Episode:
    meta: EpisodeMeta
    images: dict[str, np.ndarray]  # view -> (n, H, W, 3) uint8, the observations of image_steps
    proprio: np.ndarray  # (L+1, 9) float32: eef_pos, eef_quat, gripper_qpos
    object_pos: np.ndarray  # (L+1, k) float32
    actions: np.ndarray  # (L, 7) float32
    action_source: list[str]  # (L,)
    policy_version: list[str]  # (L,)
    rewards: np.ndarray  # (L,) float32, the simulator's sparse reward
    success: np.ndarray  # (L,) bool, task success after each step
    image_steps: np.ndarray  # (n,) int64: which observations have images (0..L unless some were skipped)

    def require_every_image(self, path: Path) -> None:
        if len(self.image_steps) != self.meta.length + 1:
            raise MissingImagesError(f"{path}: has images of {len(self.image_steps)} of its {self.meta.length + 1} "
                                     "observations (collected with all_frames off); this needs every one")


def _json_schema(properties: dict[str, str]) -> bytes:
    types = {"vec": {"type": "array", "items": {"type": "number"}}, "num": {"type": "number"},
             "str": {"type": "string"}, "bool": {"type": "boolean"}}
    return json.dumps({"type": "object", "properties": {k: types[v] for k, v in properties.items()}},
                      sort_keys=True).encode()


_JSON_CHANNELS = {
    "/proprio": ("pave.Proprio", {"eef_pos": "vec", "eef_quat": "vec", "gripper_qpos": "vec"}),
    "/objects": ("pave.ObjectState", {"object_pos": "vec"}),
    "/action": ("pave.Action", {"action": "vec", "action_source": "str", "policy_version": "str"}),
    "/reward": ("pave.Reward", {"reward": "num", "success": "bool"}),
}


def _floats(values: np.ndarray) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


class EpisodeWriter:
    """Streams one episode into ``path`` (via a temp file); call :meth:`finish` to publish it."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        self._file = open(self._tmp, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"pave/{package_version()}")
        image_schema = register_schema(self._writer, RawImage)
        self._channels = {
            topic: self._writer.register_channel(topic, "protobuf", image_schema)
            for topic in CAMERA_TOPICS.values()
        }
        for topic, (name, props) in _JSON_CHANNELS.items():
            schema = self._writer.register_schema(name, "jsonschema", _json_schema(props))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema)
        self._observations = 0
        self._image_steps: list[int] = []
        self._steps = 0

    def _write_json(self, topic: str, index: int, payload: dict[str, Any]) -> None:
        time_ns = index * CONTROL_PERIOD_NS
        data = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
        self._writer.add_message(self._channels[topic], time_ns, data, time_ns, sequence=index)

    def add_observation(self, observation: Any) -> None:
        """``observation`` is a :class:`pave_core.sim.env.Observation` (duck-typed); one whose
        images are None (not rendered) is kept without them."""
        index = self._observations
        time_ns = index * CONTROL_PERIOD_NS
        views = {view: getattr(observation, "agentview" if view == "global" else "wrist") for view in CAMERA_TOPICS}
        if (views["global"] is None) != (views["wrist"] is None):
            raise ValueError(f"observation {index}: one camera view has an image and the other has none")
        if views["global"] is not None:
            self._image_steps.append(index)
        for view, topic in CAMERA_TOPICS.items():
            if views[view] is None:
                continue
            image = np.ascontiguousarray(views[view])
            message = RawImage(frame_id=view, width=image.shape[1], height=image.shape[0],
                               encoding="rgb8", step=image.shape[1] * 3, data=image.tobytes())
            message.timestamp.FromNanoseconds(time_ns)
            self._writer.add_message(self._channels[topic], time_ns, message.SerializeToString(),
                                     time_ns, sequence=index)
        self._write_json("/proprio", index, {
            "eef_pos": _floats(observation.eef_pos), "eef_quat": _floats(observation.eef_quat),
            "gripper_qpos": _floats(observation.gripper_qpos)})
        self._write_json("/objects", index, {"object_pos": _floats(observation.object_pos)})
        self._observations += 1

    def add_step(self, action: np.ndarray, reward: float, success: bool,
                 action_source: str, policy_version: str) -> None:
        if action_source not in ACTION_SOURCES:
            raise ValueError(f"unknown action_source {action_source!r}")
        index = self._steps
        self._write_json("/action", index, {"action": _floats(action), "action_source": action_source,
                                            "policy_version": policy_version})
        self._write_json("/reward", index, {"reward": float(reward), "success": bool(success)})
        self._steps += 1

    def finish(self, meta: EpisodeMeta) -> Path:
        if meta.outcome not in OUTCOMES:
            raise ValueError(f"unknown outcome {meta.outcome!r}")
        if meta.length != self._steps:
            raise ValueError(f"meta.length {meta.length} but {self._steps} steps were written")
        self._writer.add_metadata("episode", meta.to_strings())
        if self._image_steps != list(range(self._observations)):
            self._writer.add_metadata("images", {"steps": json.dumps(self._image_steps, separators=(",", ":"))})
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._file.close()
        self._tmp.unlink(missing_ok=True)


def _read_meta(metadata: list, path: Path) -> EpisodeMeta:
    records = [m for m in metadata if m.name == "episode"]
    if len(records) != 1:
        raise CorruptEpisodeError(f"{path}: expected one 'episode' metadata record, found {len(records)}")
    try:
        return EpisodeMeta.from_strings(dict(records[0].metadata))
    except (KeyError, ValueError) as err:
        raise CorruptEpisodeError(f"{path}: bad episode metadata ({err})") from None


def _read_image_steps(metadata: list, path: Path, length: int) -> list[int]:
    """The observations that have images: 0..length, or the ``images`` record's list."""
    records = [m for m in metadata if m.name == "images"]
    if not records:
        return list(range(length + 1))
    try:
        (record,) = records
        steps = json.loads(record.metadata["steps"])
        if steps != sorted(set(steps)) or not all(isinstance(t, int) and 0 <= t <= length for t in steps):
            raise ValueError(f"steps must be increasing observation indices in 0..{length}")
    except (KeyError, ValueError) as err:
        raise CorruptEpisodeError(f"{path}: bad images metadata ({type(err).__name__}: {err})") from None
    return steps


def read_episode_meta(path: Path | str) -> EpisodeMeta:
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            return _read_meta(list(make_reader(handle).iter_metadata()), path)
    except (McapError, OSError, EOFError, ValueError) as err:
        if isinstance(err, CorruptEpisodeError):
            raise
        raise CorruptEpisodeError(f"{path}: unreadable MCAP ({type(err).__name__}: {err})") from None


def read_episode(path: Path | str) -> Episode:
    """Read a whole episode; any truncation, corruption or inconsistency raises one clear error."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            reader = make_reader(handle, validate_crcs=True)
            metadata = list(reader.iter_metadata())  # one pass over the file's metadata records
            meta = _read_meta(metadata, path)
            image_steps = _read_image_steps(metadata, path, meta.length)
            images: dict[str, list[np.ndarray]] = {view: [] for view in CAMERA_TOPICS}
            indices: dict[str, list[int]] = {view: [] for view in CAMERA_TOPICS}
            view_of = {topic: view for view, topic in CAMERA_TOPICS.items()}
            json_rows: dict[str, list[dict]] = {topic: [] for topic in _JSON_CHANNELS}
            for _, channel, message in reader.iter_messages(log_time_order=True):
                if channel.topic in view_of:
                    image = RawImage.FromString(message.data)
                    images[view_of[channel.topic]].append(
                        np.frombuffer(image.data, np.uint8).reshape(image.height, image.width, 3))
                    indices[view_of[channel.topic]].append(message.sequence)
                else:
                    json_rows[channel.topic].append(json.loads(message.data))
    except CorruptEpisodeError:
        raise
    except Exception as err:  # mcap, protobuf, zstd and json all raise their own types
        raise CorruptEpisodeError(f"{path}: unreadable MCAP ({type(err).__name__}: {err})") from None

    length, observations = meta.length, meta.length + 1
    if meta.outcome == "censored" and length == 0 and not json_rows["/proprio"]:
        observations, image_steps = 0, []  # lost with its worker before it observed anything (collect.py)
    counts = {**{t: len(images[v]) for v, t in CAMERA_TOPICS.items()},
              **{t: len(rows) for t, rows in json_rows.items()}}
    expected = {**{t: len(image_steps) for t in CAMERA_TOPICS.values()}, "/proprio": observations,
                "/objects": observations, "/action": length, "/reward": length}
    for topic, count in counts.items():
        if count != expected[topic]:
            raise CorruptEpisodeError(f"{path}: {topic} has {count} messages, expected {expected[topic]}")
    for view, topic in CAMERA_TOPICS.items():
        if indices[view] != image_steps:
            raise CorruptEpisodeError(f"{path}: {topic} holds other observations than its images record lists")
    proprio = json_rows["/proprio"]
    actions = json_rows["/action"]
    return Episode(
        meta=meta,
        images={view: np.stack(frames) if frames else np.empty((0, meta.image_size, meta.image_size, 3), np.uint8)
                for view, frames in images.items()},
        proprio=np.array([p["eef_pos"] + p["eef_quat"] + p["gripper_qpos"] for p in proprio], np.float32).reshape(-1, 9),
        object_pos=np.array([o["object_pos"] for o in json_rows["/objects"]], np.float32),
        actions=np.array([a["action"] for a in actions], np.float32).reshape(length, 7),
        action_source=[a["action_source"] for a in actions],
        policy_version=[a["policy_version"] for a in actions],
        rewards=np.array([r["reward"] for r in json_rows["/reward"]], np.float32),
        success=np.array([r["success"] for r in json_rows["/reward"]], bool),
        image_steps=np.array(image_steps, np.int64),
    )
