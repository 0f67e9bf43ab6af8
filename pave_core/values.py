"""Returns, distributional value targets, N-step advantages and chunk labels (section 3.2).

Reward convention (eq. 13): an episode of L steps has r_t = -1 for t < L - 1 and a terminal
reward r_{L-1} = 0 on success or -C_fail on failure, with C_fail = M_task, the task's fixed
horizon. Returns are undiscounted and divided by 2 M_task, so that the value of any episode no
longer than M_task lies in [-1, 0], the span of the critic's supports.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import torch

# A critic artifact's files (stages/critic.py writes them): V(s_t) of every pooled anchor, and the
# calibration by value bin. Named here, not beside the critic's training, so that a stage reading
# the values does not import the actor's model code.
VALUES_FILE = "values.parquet"
DEMO_VALUES_FILE = "demo_values.parquet"  # critic.score_demonstrations: V(s_t) of the successful demonstrations
CALIBRATION_FILE = "calibration.json"

CRITIC_RANKED_SOURCE = "policy"
ALWAYS_POSITIVE_SOURCES = ("expert", "correction")
POSITIVE, NEGATIVE, NULL = "positive", "negative", "null"  # the conditions c_t a chunk's actions train under
# the label of a chunk whose actions train under no condition: a string, not a missing value, because
# Polars prints a missing value as `null` too, the very word of the null condition
NO_ACTION = "no_action"


class NoEligibleChunksError(ValueError):
    """A task has no eligible critic-scored chunk, so its top 30% is undefined."""


def episode_rewards(length: int, success: bool, task_horizon: int) -> np.ndarray:
    """Per-step rewards r_0..r_{L-1} of one episode (eq. 13 convention, see module docstring)."""
    if length < 1:
        raise ValueError(f"an episode has at least one step, got length {length}")
    rewards = np.full(length, -1.0)
    rewards[-1] = 0.0 if success else -float(task_horizon)
    return rewards


def returns_to_go(rewards: np.ndarray) -> np.ndarray:
    """Undiscounted return G_t = sum_{i=t}^{L-1} r_i (eq. 13)."""
    return np.cumsum(np.asarray(rewards, dtype=float)[::-1])[::-1]


def normalized_return(G: np.ndarray, task_horizon: int) -> np.ndarray:
    """Critic target y_t = G_t / (2 M_task) (eq. 13), clipped to [-1, 0].

    With L <= M the worst return is -(L - 1) - M > -2M, so y already lies in [-1, 0]. A failure
    longer than M_task would fall below -1, outside every support; clipping keeps its two-hot
    target on the lowest bin instead of failing.
    """
    return np.clip(np.asarray(G, dtype=float) / (2 * task_horizon), -1.0, 0.0)


def value_supports(num_bins: int = 201, low: float = -1.0, high: float = 0.0) -> np.ndarray:
    """Equally spaced supports z_0..z_{K-1} of the distributional critic (section 3.2)."""
    return np.linspace(low, high, num_bins)


def two_hot(y: np.ndarray, supports: np.ndarray) -> np.ndarray:
    """Linear projection p* of scalars y onto their two neighbouring supports (target of eq. 14).

    Returns shape y.shape + (K,). Weights sum to 1 and reproduce y as an expectation; a y equal to
    a support puts all weight on it. Values outside the supports are clipped to the ends.
    """
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)):
        raise ValueError("two_hot needs finite values")
    supports = np.asarray(supports, dtype=float)
    y = np.clip(y, supports[0], supports[-1])
    # side='right' makes an exact support the lower neighbour, with weight 1.
    upper = np.clip(np.searchsorted(supports, y, side="right"), 1, len(supports) - 1)
    lower = upper - 1
    upper_weight = (y - supports[lower]) / (supports[upper] - supports[lower])

    probs = np.zeros(y.shape + (len(supports),))
    np.put_along_axis(probs, lower[..., None], (1.0 - upper_weight)[..., None], axis=-1)
    np.put_along_axis(probs, upper[..., None], upper_weight[..., None], axis=-1)
    return probs


def distributional_value_loss(logits: torch.Tensor, target_probs: torch.Tensor) -> torch.Tensor:
    """Cross-entropy -sum_i p*_i log p_phi(z_i | s) (eq. 14), averaged over the batch."""
    log_probs = torch.log_softmax(logits, dim=-1)
    return -(target_probs.to(log_probs) * log_probs).sum(dim=-1).mean()


def expected_value(logits: torch.Tensor, supports) -> torch.Tensor:
    """Scalar value V_phi(s) = sum_i p_phi(z_i | s) z_i (eq. 15)."""
    probs = torch.softmax(logits, dim=-1)
    return (probs * torch.as_tensor(supports).to(probs)).sum(dim=-1)


def nstep_advantages(
    rewards: np.ndarray, values: np.ndarray, task_horizon: int, n_step: int = 20
) -> dict[str, np.ndarray]:
    """N-step target (eq. 16) and advantage (eq. 17) for every step of one episode.

    With rbar = r / (2 M) and h_t = min(N, L - t):
    Ghat_t = sum_{j<h_t} rbar_{t+j} + 1[t + N < L] V(s_{t+N}) and A_t = Ghat_t - V(s_t).
    Returns columns ``value``, ``value_next`` (V(s_{t+N}), NaN without bootstrap), ``bootstrap``,
    ``nstep_return`` and ``advantage``. Rewards are not clipped: only the critic target is.
    """
    scaled_rewards = np.asarray(rewards, dtype=float) / (2 * task_horizon)
    values = np.asarray(values, dtype=float)
    length = len(scaled_rewards)
    if values.shape != (length,):
        raise ValueError(f"values has shape {values.shape}, rewards have {length} steps")

    t = np.arange(length)
    window_end = t + np.minimum(n_step, length - t)
    reward_sums = np.concatenate([[0.0], np.cumsum(scaled_rewards)])
    bootstrap = t + n_step < length
    value_next = np.full(length, np.nan)
    value_next[bootstrap] = values[t[bootstrap] + n_step]

    nstep_return = reward_sums[window_end] - reward_sums[t] + np.where(bootstrap, value_next, 0.0)
    return {
        "value": values,
        "value_next": value_next,
        "bootstrap": bootstrap,
        "nstep_return": nstep_return,
        "advantage": nstep_return - values,
    }


def label_chunks(
    task: np.ndarray,
    advantage: np.ndarray,
    eligible: np.ndarray,
    source: np.ndarray,
    top_fraction: float = 0.3,
) -> np.ndarray:
    """Advantage text labels c_t (section 3.2): 'positive', 'negative' or NO_ACTION.

    Rows with source 'expert' or 'correction' are 'positive' whatever their advantage or
    eligibility, and take no part in the ranking. Within each task the n eligible 'policy' rows
    are ranked by advantage, highest first; exactly ceil(top_fraction * n) of them are 'positive'
    (computed exactly, so 0.3 * 10 gives 3) and the rest 'negative'. Ties are broken by row
    order, earlier first, so the labels do not depend on the sort algorithm. Ineligible policy
    rows get NO_ACTION. A task with no eligible policy row raises NoEligibleChunksError.
    """
    task = np.asarray(task)
    advantage = np.asarray(advantage, dtype=float)
    eligible = np.asarray(eligible, dtype=bool)
    source = np.asarray(source)
    unknown = set(source.tolist()) - {CRITIC_RANKED_SOURCE, *ALWAYS_POSITIVE_SOURCES}
    if unknown:
        raise ValueError(f"unknown action source(s) {sorted(unknown)}")

    labels = np.full(len(task), NO_ACTION, dtype=object)
    labels[np.isin(source, ALWAYS_POSITIVE_SOURCES)] = POSITIVE
    ranked = eligible & (source == CRITIC_RANKED_SOURCE)
    for task_name in np.unique(task):
        rows = np.flatnonzero(ranked & (task == task_name))
        if len(rows) == 0:
            raise NoEligibleChunksError(f"task {task_name!r} has no eligible critic-scored chunk")
        if not np.all(np.isfinite(advantage[rows])):
            raise ValueError(f"task {task_name!r} has a non-finite advantage on an eligible chunk")
        num_positive = math.ceil(Fraction(str(top_fraction)) * len(rows))
        best_first = rows[np.argsort(-advantage[rows], kind="stable")]
        labels[best_first[:num_positive]] = POSITIVE
        labels[best_first[num_positive:]] = NEGATIVE
    return labels
