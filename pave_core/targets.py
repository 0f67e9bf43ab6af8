"""Paired transition target indices and validity masks (section 3.1, Appendix A).

Every function reads one episode of L observations, indexed 0..T with T = L - 1. Provenance is
given as ``segment_ids`` (L,): one id per step, equal within a run of steps that share policy
version and action source with no intervention or censored boundary between them. Only runs
matter, so an id that recurs after a different one counts as a new segment.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

DEFAULT_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
LOCAL_HORIZON = "local"


def local_target_index(t, T: int, delta: int) -> np.ndarray:
    """Fixed-offset target index h_t^delta = min(t + delta, T) (eq. 5)."""
    return np.minimum(np.asarray(t, dtype=np.int64) + delta, T)


def horizon_target_index(t, T: int, rho) -> np.ndarray:
    """Trajectory-relative target index h_{t,k} = clip(round[t + rho (T - t)], t, T) (eq. 8).

    ``round`` is round-half-up. ``rho`` is taken as the decimal it prints as (0.7 means 7/10), and
    the rounding is done in integers: in floats 0.7 * 45 is 31.499999999999996, which would round
    to 31 instead of 32.
    """
    t = np.asarray(t, dtype=np.int64)
    rho = Fraction(str(rho))
    numerator = t * rho.denominator + rho.numerator * (T - t)
    # floor(x + 1/2) with x = numerator / denominator, all in integers.
    rounded = (2 * numerator + rho.denominator) // (2 * rho.denominator)
    return np.clip(rounded, t, T)


def horizon_label(rho) -> str:
    """Column label of a fraction of eq. 7: 1.0 -> '1.0', 0.25 -> '0.25'."""
    return repr(float(rho))


def segment_runs(segment_ids: np.ndarray) -> np.ndarray:
    """Number of provenance-segment changes up to each step; equal values mean one segment."""
    segment_ids = np.asarray(segment_ids)
    if segment_ids.ndim != 1 or len(segment_ids) == 0:
        raise ValueError(f"segment_ids must be a non-empty 1-D array, got shape {segment_ids.shape}")
    changes = segment_ids[1:] != segment_ids[:-1]
    return np.concatenate([[0], np.cumsum(changes)])


def paired_target_table(
    segment_ids: np.ndarray, delta: int = 31, fractions=DEFAULT_FRACTIONS
) -> dict[str, np.ndarray]:
    """Targets of eq. 5 and 8 for every anchor t of one episode, with the pair mask m_t.

    Returns columns ``t``, ``horizon`` ('local' or a fraction label), ``target_t`` and ``valid``,
    one row per (t, horizon), t-major. ``valid`` says that t..target_t lies in one provenance
    segment. A target past a segment break is masked rather than pulled back to the segment end,
    so every valid target is the index the paper's formula gives.
    """
    runs = segment_runs(segment_ids)
    T = len(runs) - 1
    anchors = np.arange(T + 1)
    targets = [local_target_index(anchors, T, delta)]
    targets += [horizon_target_index(anchors, T, rho) for rho in fractions]
    labels = [LOCAL_HORIZON] + [horizon_label(rho) for rho in fractions]

    target_t = np.stack(targets, axis=1).reshape(-1)
    t = np.repeat(anchors, len(labels))
    return {
        "t": t,
        "horizon": np.array(labels * (T + 1), dtype=object),
        "target_t": target_t,
        # runs never decrease, so equal run numbers at both ends mean no break in between.
        "valid": runs[t] == runs[target_t],
    }


def valid_chunk_mask(segment_ids: np.ndarray, horizon: int = 20, censored: bool = False) -> np.ndarray:
    """Anchors whose H actions t..t+H-1 are real and provenance-consistent (Appendix A; m^a of eq. 3).

    A chunk that runs past the episode end would need endpoint replication, which is not a real
    action, so it is invalid. A censored episode has no valid chunk at all.
    """
    runs = segment_runs(segment_ids)
    length = len(runs)
    mask = np.zeros(length, dtype=bool)
    if censored or horizon > length:
        return mask
    last_action = np.arange(horizon - 1, length)
    mask[: length - horizon + 1] = runs[: length - horizon + 1] == runs[last_action]
    return mask


def action_chunk(actions: np.ndarray, t: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """The chunk a_{t:t+H-1} and its per-action mask for the flow loss (eq. 3).

    Steps past the episode end repeat the last action so the chunk keeps its shape; the mask is
    False there so eq. 3 ignores them.
    """
    actions = np.asarray(actions)
    length = len(actions)
    if not 0 <= t < length:
        raise ValueError(f"anchor t={t} outside an episode of {length} actions")
    steps = np.arange(t, t + horizon)
    return actions[np.minimum(steps, length - 1)], steps < length
