"""Frozen features, computed once per frame: E(o_t) and the paired targets E_pair(o_t, o_h).

Training never runs the frozen encoder again: the encode stage writes, for every anchor t of every
episode (t = 0..L-1, the steps that have an action), the current tokens and, for the local offset
(eq. 5) and each fraction of the remaining episode (eq. 8), the paired transition target (eq. 4).
Targets that would cross a provenance-segment boundary are not computed and are marked invalid.

Files of a features artifact:
  features.safetensors   ``current`` (F, N_v, d_v) and ``targets`` (P, N_v, d_v), float16; with
                         shift augmentation also ``current_shifted`` (F, K, N_v, d_v): E of K
                         randomly shifted copies of each anchor's frames. A single-image encoder's
                         E_pair is a function of the two frames' own grids (``pair_tokens``), so
                         for it ``current`` holds every observation (the anchors and each episode's
                         last one) and ``pairs`` (P, 2) int64 the two ``current`` rows of each target
                         instead of ``targets``: the targets are formed when training gathers them
                         (``PairedTargets``), at a sixth of the bytes with the paper's 5 targets
  frames.parquet         one row per anchor: episode_id, task, t, feature_row (its ``current``
                         row), proprio, action, segment, plus episode fields (length, outcome,
                         strategy, behaviour, ...)
  targets_index.parquet  episode_id, t, horizon, target_t, valid, target_row (null when invalid)
  encoder.safetensors    the frozen encoder's weights, so the online actor embeds frames exactly
                         as the features were embedded (random-init tiny encoders included)
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from pave_core.artifacts import Artifact
from pave_core.episodes.manifest import episode_file, write_parquet
from pave_core.episodes.mcap_episode import Episode, read_episode
from pave_core.models.config import EncoderConfig
from pave_core.models.encoders import FrozenVisualEncoder, frozen_encoder, pair_tokens
from pave_core.models.seeding import seeded
from pave_core.runtime import CPU, Runtime
from pave_core.targets import paired_target_table

FEATURES_FILE = "features.safetensors"
FRAMES_FILE = "frames.parquet"
TARGETS_INDEX_FILE = "targets_index.parquet"
ENCODER_FILE = "encoder.safetensors"

FRAMES_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("task", pa.string()), ("instruction", pa.string()),
    ("t", pa.int32()), ("length", pa.int32()), ("outcome", pa.string()),
    ("strategy", pa.string()), ("behaviour", pa.string()),
    ("action_source", pa.string()), ("policy_version", pa.string()), ("round", pa.int32()),
    ("segment", pa.int32()), ("feature_row", pa.int64()),
    ("proprio", pa.list_(pa.float32(), 9)), ("action", pa.list_(pa.float32(), 7)),
])
TARGETS_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("t", pa.int32()), ("horizon", pa.string()),
    ("target_t", pa.int32()), ("valid", pa.bool_()), ("target_row", pa.int64()),
])


def build_encoder(cfg: EncoderConfig, init_seed: int) -> FrozenVisualEncoder:
    """The frozen encoder: local weights if configured, else a random init drawn from model.init_seed
    (the same stream an actor built with that seed draws its encoder from)."""
    with seeded(init_seed, "encoder"):
        return frozen_encoder(cfg)


def save_encoder(encoder: FrozenVisualEncoder, path: Path) -> None:
    save_file({k: v.cpu().contiguous() for k, v in encoder.state_dict().items()}, path)


def load_encoder(cfg: EncoderConfig, path: Path) -> FrozenVisualEncoder:
    encoder = frozen_encoder(cfg, load_pretrained=False)
    encoder.load_state_dict(load_file(path), strict=True)
    return encoder


def observation_segments(episode: Episode) -> np.ndarray:
    """Provenance segment of each observation 0..L: observation t takes the (action source,
    policy version) of the action taken from it; the last one that of the final action."""
    keys = list(zip(episode.action_source, episode.policy_version))
    if not keys:
        return np.zeros(1, dtype=np.int32)
    changes = np.array([0] + [int(a != b) for a, b in zip(keys[:-1], keys[1:])])
    per_action = np.cumsum(changes).astype(np.int32)
    return np.append(per_action, per_action[-1])


def shift_frames(frames: torch.Tensor, pixels: int, generator: torch.Generator) -> torch.Tensor:
    """Random-shift augmentation (DrQ): each (H, W, 3) frame of the batch moved by its own offset
    in [-pixels, pixels]^2, edge pixels replicated (= pad by ``pixels``, crop at a random place).

    Frozen features are cached, so image augmentation must happen here, before encoding: DESIGN.md
    names its absence as the likely reason cached frozen features trailed an augmented CNN."""
    batch, height, width, _ = frames.shape
    offsets = torch.randint(-pixels, pixels + 1, (batch, 2), generator=generator)
    rows = (torch.arange(height)[None, :] + offsets[:, :1]).clamp(0, height - 1)
    cols = (torch.arange(width)[None, :] + offsets[:, 1:]).clamp(0, width - 1)
    return frames[torch.arange(batch)[:, None, None], rows[:, :, None], cols[:, None, :]]


def _batched(function, inputs: Sequence[torch.Tensor], batch_size: int, runtime: Runtime) -> torch.Tensor:
    """``function`` over ``batch_size`` rows at a time on ``runtime``'s device; float16 on the CPU."""
    total = inputs[0].shape[0]
    outputs = []
    for i in range(0, total, batch_size):
        with runtime.autocast():
            outputs.append(function(*(x[i:i + batch_size].to(runtime.device) for x in inputs)).float().cpu())
    return torch.cat(outputs).to(torch.float16) if outputs else torch.empty(0, dtype=torch.float16)


@dataclass
class _Accumulator:
    current: list[torch.Tensor]
    shifted: list[torch.Tensor]
    targets: list[torch.Tensor]
    frames: list[dict]
    target_rows: list[dict]
    num_current: int = 0
    num_targets: int = 0


def _encode_episode(episode: Episode, encoder: FrozenVisualEncoder, local_offset: int,
                    fractions: Sequence[float], batch_size: int, shift_copies: int, shift_pixels: int,
                    acc: _Accumulator, runtime: Runtime) -> None:
    meta, length = episode.meta, episode.meta.length
    views = [torch.from_numpy(episode.images[v]) for v in ("global", "wrist")]
    # a frame-wise encoder's targets are rows of ``current``, so the last observation (no anchor,
    # but the frame of the targets at h = T) is encoded too
    observed = torch.arange(length + 1 if encoder.frame_wise else length)
    current = _batched(encoder.encode_current, [views[0][observed], views[1][observed]], batch_size, runtime)
    if shift_copies:
        # seeded by the episode, so a re-encode gives the same bytes whatever else is encoded
        generator = torch.Generator().manual_seed(zlib.crc32(meta.episode_id.encode()))
        acc.shifted.append(torch.stack([
            _batched(encoder.encode_current, [shift_frames(v[observed], shift_pixels, generator) for v in views],
                     batch_size, runtime) for _ in range(shift_copies)], dim=1))

    segments = observation_segments(episode)
    table = paired_target_table(segments, delta=local_offset, fractions=fractions)
    keep = table["t"] < length  # the last observation has no action, so it is no anchor
    t, target_t, valid = table["t"][keep], table["target_t"][keep], table["valid"][keep]
    horizons = table["horizon"][keep]
    pair_t, pair_h = torch.from_numpy(t[valid]), torch.from_numpy(target_t[valid])
    if encoder.frame_wise:
        targets = torch.stack([pair_t, pair_h], dim=1).long() + acc.num_current
    else:
        targets = _batched(lambda g0, w0, g1, w1: encoder.encode_pair((g0, w0), (g1, w1)),
                           [views[0][pair_t], views[1][pair_t], views[0][pair_h], views[1][pair_h]], batch_size,
                           runtime)

    target_row = np.full(len(t), -1, dtype=np.int64)
    target_row[valid] = acc.num_targets + np.arange(int(valid.sum()))
    for i in range(len(t)):
        acc.target_rows.append({"episode_id": meta.episode_id, "t": int(t[i]),
                                "horizon": horizons[i], "target_t": int(target_t[i]),
                                "valid": bool(valid[i]),
                                "target_row": int(target_row[i]) if valid[i] else None})
    for step in range(length):
        acc.frames.append({
            "episode_id": meta.episode_id, "task": meta.task, "instruction": meta.instruction,
            "t": step, "length": length, "outcome": meta.outcome,
            "strategy": meta.strategy, "behaviour": meta.behaviour,
            "action_source": episode.action_source[step], "policy_version": episode.policy_version[step],
            "round": meta.round, "segment": int(segments[step]), "feature_row": acc.num_current + step,
            "proprio": episode.proprio[step].tolist(), "action": episode.actions[step].tolist()})
    acc.current.append(current)
    acc.targets.append(targets)
    acc.num_current += len(observed)
    acc.num_targets += len(targets)


@torch.no_grad()
def encode_collection(collection: Artifact, rows: Sequence[dict], encoder: FrozenVisualEncoder,
                      out_dir: Path, *, local_offset: int, fractions: Sequence[float],
                      batch_size: int, shift_copies: int = 0, shift_pixels: int = 4,
                      runtime: Runtime = CPU) -> dict[str, int]:
    """Write the features of ``rows`` (manifest rows of ``collection``) into ``out_dir``, with
    ``shift_copies`` randomly shifted encodings of every anchor (see ``shift_frames``). ``encoder``
    runs on ``runtime``'s device (where it must be) and precision.

    Censored episodes are skipped (never trained on); episodes without a step have no anchor.
    """
    acc = _Accumulator([], [], [], [], [])
    usable = [row for row in sorted(rows, key=lambda r: r["episode_id"])
              if row["outcome"] != "censored" and row["length"] > 0]
    for row in tqdm(usable, desc="encode", unit="ep", dynamic_ncols=True):
        path = episode_file(collection, row)
        episode = read_episode(path)
        episode.require_every_image(path)
        _encode_episode(episode, encoder, local_offset, fractions, batch_size, shift_copies, shift_pixels, acc, runtime)
    d_v, n_v = encoder.cfg.hidden_size, encoder.cfg.num_visual_tokens
    empty = torch.empty(0, n_v, d_v, dtype=torch.float16)
    tensors = {"current": torch.cat(acc.current) if acc.current else empty}
    if encoder.frame_wise:
        tensors["pairs"] = torch.cat(acc.targets) if acc.targets else torch.empty(0, 2, dtype=torch.int64)
    else:
        tensors["targets"] = torch.cat(acc.targets) if acc.targets else empty
    if shift_copies:
        tensors["current_shifted"] = (torch.cat(acc.shifted) if acc.shifted
                                      else torch.empty(0, shift_copies, n_v, d_v, dtype=torch.float16))
    save_file(tensors, out_dir / FEATURES_FILE)
    write_parquet(pa.Table.from_pylist(acc.frames, schema=FRAMES_SCHEMA), out_dir / FRAMES_FILE)
    write_parquet(pa.Table.from_pylist(acc.target_rows, schema=TARGETS_SCHEMA), out_dir / TARGETS_INDEX_FILE)
    save_encoder(encoder, out_dir / ENCODER_FILE)
    return {"episodes": len(usable), "anchors": len(acc.frames), "targets": acc.num_targets}


@dataclass
class PairedTargets:
    """The E_pair targets of a single-image encoder, formed from the cached per-frame tokens when
    indexed: ``targets[rows]`` is ``pair_tokens`` of the two frames of each row (float32)."""

    frames: torch.Tensor  # (O, N_v, d_v) float16, the features' ``current``
    pairs: torch.Tensor  # (P, 2) int64 rows of ``frames``: (o_t, o_h)

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, rows: torch.Tensor) -> torch.Tensor:
        pair = self.pairs[rows]
        return pair_tokens(self.frames[pair[..., 0]].float(), self.frames[pair[..., 1]].float())


Targets = torch.Tensor | PairedTargets


def concat_targets(parts: Sequence[Targets]) -> Targets:
    """The targets of several features artifacts, in order (rows of a later part follow the earlier)."""
    if all(isinstance(part, torch.Tensor) for part in parts):
        return torch.cat(list(parts))
    if not all(isinstance(part, PairedTargets) for part in parts):
        raise ValueError("features of a video encoder and of a single-image encoder cannot train together")
    offsets = np.cumsum([0] + [len(part.frames) for part in parts[:-1]])
    return PairedTargets(torch.cat([part.frames for part in parts]),
                         torch.cat([part.pairs + int(offset) for part, offset in zip(parts, offsets)]))


@dataclass
class Features:
    """A features artifact loaded for training (tensors memory-mapped by safetensors)."""

    current: torch.Tensor
    targets: Targets
    frames: pa.Table
    targets_index: pa.Table
    shifted: torch.Tensor | None = None  # (F, K, N_v, d_v) when encoded with shift augmentation


def training_demonstrations(frames: pa.Table) -> pa.Table:
    """The demonstration frames a round trains on and labels: the expert's successful episodes."""
    return frames.filter(pc.and_(pc.equal(frames["action_source"], "expert"), pc.equal(frames["outcome"], "success")))


def load_features(artifact: Artifact) -> Features:
    tensors = load_file(artifact.file(FEATURES_FILE))
    targets = PairedTargets(tensors["current"], tensors["pairs"]) if "pairs" in tensors else tensors["targets"]
    return Features(current=tensors["current"], targets=targets, shifted=tensors.get("current_shifted"),
                    frames=pq.read_table(artifact.file(FRAMES_FILE)),
                    targets_index=pq.read_table(artifact.file(TARGETS_INDEX_FILE)))
