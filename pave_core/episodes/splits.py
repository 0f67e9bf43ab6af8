"""Initial-state allotment and split isolation (paper Appendix A, data isolation).

Each split owns a disjoint block of initial-state ids, the same block for every task, so the
``demo``, ``evolution``, ``dev`` and ``heldout`` splits can never share a (task, init_state_id): the
id alone says which split it belongs to, and every reader checks it.
"""

from __future__ import annotations

import re
from typing import Iterable

SPLITS = ("demo", "evolution", "dev", "heldout")
SPLIT_BLOCK = 1_000_000  # ids per split; far more episodes than any run collects


class SplitIsolationError(ValueError):
    """An episode or id from one split reached a stage reading another split."""


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r} (known: {', '.join(SPLITS)})")


def init_state_ids(split: str, count: int, offset: int = 0) -> list[int]:
    """``count`` initial-state ids of ``split``, starting ``offset`` ids into its block."""
    _check_split(split)
    if offset < 0 or count < 0 or offset + count > SPLIT_BLOCK:
        raise ValueError(f"ids {offset}..{offset + count} do not fit the {split} block")
    base = SPLITS.index(split) * SPLIT_BLOCK
    return list(range(base + offset, base + offset + count))


def episode_id(round: int, task: str, init_state_id: int, attempt: int = 0) -> str:
    """An episode's id: its round, task and initial state, then ``-a<k>`` for attempt k > 0 of that
    state (collect_rollouts.attempts_per_state), so one-attempt collections keep their ids."""
    return f"r{round}-{task}-{init_state_id:07d}" + (f"-a{attempt}" if attempt else "")


_ATTEMPT_SUFFIX = r"-a[0-9]+$"  # what episode_id appends for attempt k > 0


def episode_start(episode_id: str) -> str:
    """The id of attempt 0 of the episode's initial state: what every attempt from that start
    shares (cross-fitting and standard errors treat them as one unit)."""
    return re.sub(_ATTEMPT_SUFFIX, "", episode_id)


def split_of(init_state_id: int) -> str:
    index = init_state_id // SPLIT_BLOCK
    if init_state_id < 0 or index >= len(SPLITS):
        raise SplitIsolationError(f"init_state_id {init_state_id} lies in no split's block")
    return SPLITS[index]


def check_split(rows: Iterable[dict], expected: str | set[str], source: str) -> None:
    """Refuse rows whose recorded split, or whose init-state id, is not one the reader may read."""
    allowed = {expected} if isinstance(expected, str) else set(expected)
    for row in rows:
        actual = split_of(row["init_state_id"])
        if row["split"] != actual:
            raise SplitIsolationError(
                f"{source}: episode {row['episode_id']} says split {row['split']!r} but its "
                f"init_state_id {row['init_state_id']} belongs to {actual!r}"
            )
        if actual not in allowed:
            raise SplitIsolationError(
                f"{source}: episode {row['episode_id']} is from split {actual!r}; "
                f"this stage reads only {sorted(allowed)}"
            )
