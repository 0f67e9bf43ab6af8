"""Sidecar tables of a round: N-step advantages of every pooled step, and the chunk labels.

Conventions (sec. 3.2, stated once here and in pave_core/values.py): an episode of L steps has
r_t = -1 for t < L-1 and r_{L-1} = 0 on success or -C_fail on failure, C_fail = M_task; G_t is the
undiscounted return; y_t = G_t / (2 M_task); rbar_t = r_t / (2 M_task); with N = H = 20,
Ghat_t = sum_{j < min(N, L-t)} rbar_{t+j} + [t+N < L] V(s_{t+N}) and A_t = Ghat_t - V(s_t).
A chunk at t is eligible when all H actions lie inside the episode (t + H <= L) in one provenance
segment; censored episodes are never eligible (and are never encoded, so they have no rows).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from pave_core.targets import valid_chunk_mask
from pave_core.values import (NoEligibleChunksError, episode_rewards, label_chunks, normalized_return,
                              nstep_advantages, returns_to_go)

ADVANTAGES_FILE = "advantages.parquet"
LABELS_FILE = "labels.parquet"
ADVANTAGES_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("task", pa.string()), ("t", pa.int32()), ("length", pa.int32()),
    ("outcome", pa.string()), ("task_horizon", pa.int32()), ("reward", pa.float64()),
    ("return", pa.float64()), ("target", pa.float64()), ("value", pa.float64()),
    ("value_next", pa.float64()), ("bootstrap", pa.bool_()), ("nstep_return", pa.float64()),
    ("advantage", pa.float64()), ("eligible", pa.bool_()),
])
LABELS_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("task", pa.string()), ("t", pa.int32()), ("advantage", pa.float64()),
    ("label", pa.string()), ("source", pa.string()),
])
_LABEL_SOURCE = {"policy": "critic", "correction": "correction", "expert": "expert"}


class NonFiniteValueError(ValueError):
    """The critic produced a NaN or infinite value; nothing is labelled from it."""


def _episode_slices(episode_ids: list[str]) -> list[tuple[int, int]]:
    """Contiguous (start, stop) row ranges of each episode (frames are written episode by episode)."""
    if not episode_ids:
        return []
    bounds = [0] + [i for i in range(1, len(episode_ids)) if episode_ids[i] != episode_ids[i - 1]]
    return list(zip(bounds, bounds[1:] + [len(episode_ids)]))


def advantage_table(frames: pa.Table, values: np.ndarray, task_horizon: dict[str, int], n_step: int,
                    chunk: int) -> pa.Table:
    """One row per pooled anchor with returns, critic values, N-step returns and advantages."""
    if not np.all(np.isfinite(values)):
        bad = frames["episode_id"][int(np.flatnonzero(~np.isfinite(values))[0])]
        raise NonFiniteValueError(f"critic value is not finite for episode {bad}")
    ids = frames["episode_id"].to_pylist()
    all_t, all_segments = frames["t"].to_numpy(), frames["segment"].to_numpy()
    columns: dict[str, list] = {name: [] for name in ADVANTAGES_SCHEMA.names}
    for start, stop in _episode_slices(ids):
        row = frames.slice(start, 1).to_pylist()[0]
        length, horizon = row["length"], task_horizon[row["task"]]
        if not np.array_equal(all_t[start:stop], np.arange(length)):
            raise ValueError(f"episode {row['episode_id']}: frames are not its anchors 0..{length - 1}")
        rewards = episode_rewards(length, row["outcome"] == "success", horizon)
        returns = returns_to_go(rewards)
        nstep = nstep_advantages(rewards, values[start:stop], horizon, n_step)
        segments = all_segments[start:stop]
        eligible = valid_chunk_mask(segments, chunk, censored=row["outcome"] == "censored")
        columns["episode_id"] += [row["episode_id"]] * length
        columns["task"] += [row["task"]] * length
        columns["t"] += list(range(length))
        columns["length"] += [length] * length
        columns["outcome"] += [row["outcome"]] * length
        columns["task_horizon"] += [horizon] * length
        columns["reward"] += rewards.tolist()
        columns["return"] += returns.tolist()
        columns["target"] += normalized_return(returns, horizon).tolist()
        columns["value"] += nstep["value"].tolist()
        columns["value_next"] += [None if np.isnan(v) else float(v) for v in nstep["value_next"]]
        columns["bootstrap"] += nstep["bootstrap"].tolist()
        columns["nstep_return"] += nstep["nstep_return"].tolist()
        columns["advantage"] += nstep["advantage"].tolist()
        columns["eligible"] += eligible.tolist()
    return pa.table(columns, schema=ADVANTAGES_SCHEMA)


def label_table(advantages: pa.Table, action_source: list[str], top_fraction: float,
                demo_rows: pa.Table | None = None, unlabelled: bool = False) -> tuple[pa.Table, list[str]]:
    """Labels of the pool's chunks (top ``top_fraction`` of eligible chunks per task positive, the
    rest negative, ineligible null = not trained on), then the expert demonstrations (all positive).

    ``unlabelled`` is the paper's unlabelled multi-round BC control (Table 8): the same chunks
    train, but every one of them, demonstrations included, under the ``"null"`` condition.

    A task without any eligible chunk is not an error of the whole round: its rows get null labels
    and a warning is returned, for the caller to record in the artifact."""
    tasks = np.asarray(advantages["task"].to_pylist())
    advantage = advantages["advantage"].to_numpy()
    eligible = advantages["eligible"].to_numpy(zero_copy_only=False)
    source = np.asarray(action_source)
    labels = np.full(len(tasks), None, dtype=object)
    warnings = []
    for task in sorted(set(tasks)):
        rows = tasks == task
        try:
            labels[rows] = label_chunks(tasks[rows], advantage[rows], eligible[rows], source[rows], top_fraction)
        except NoEligibleChunksError as err:
            warnings.append(f"{err}: its {int(rows.sum())} pooled steps are left unlabelled (null)")
    if unlabelled:
        labels[labels != None] = "null"  # noqa: E711  (elementwise on an object array)
    table = pa.table({
        "episode_id": advantages["episode_id"], "task": advantages["task"], "t": advantages["t"],
        "advantage": advantages["advantage"], "label": pa.array(labels.tolist(), pa.string()),
        "source": pa.array([_LABEL_SOURCE[s] for s in action_source], pa.string())}, schema=LABELS_SCHEMA)
    if demo_rows is not None and demo_rows.num_rows:
        experts = pa.table({
            "episode_id": demo_rows["episode_id"], "task": demo_rows["task"], "t": demo_rows["t"],
            "advantage": pa.nulls(demo_rows.num_rows, pa.float64()),
            "label": pa.array(["null" if unlabelled else "positive"] * demo_rows.num_rows, pa.string()),
            "source": pa.array(["expert"] * demo_rows.num_rows, pa.string())}, schema=LABELS_SCHEMA)
        table = pa.concat_tables([table, experts])
    return table, warnings
