"""Statistics every results table shares (the run report and scripts/ablations.py alike).

Experiments here are seeds x paired states: every policy of a comparison is evaluated on the same
fixed initial states, and the seeds of one experiment share the encoder, the demonstrations and
the states. Two policies are therefore compared on their paired per-episode differences, with a
standard error clustered by seed (episodes of one seed are not independent draws), and one
policy's success on a task gets a Wilson score interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Collection, Hashable, Mapping

Z_95 = 1.959963984540054  # two-sided 95% normal quantile


def wilson_interval(successes: int, episodes: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a success rate (k of n), which stays inside [0, 1] and is not
    degenerate at 0 or n successes, unlike the normal approximation."""
    if episodes <= 0:
        raise ValueError("a Wilson interval needs at least one episode")
    rate = successes / episodes
    denominator = 1 + z * z / episodes
    centre = (rate + z * z / (2 * episodes)) / denominator
    half = z * math.sqrt(rate * (1 - rate) / episodes + z * z / (4 * episodes * episodes)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class PairedDifference:
    mean: float  # mean of a - b over the pairs
    se: float  # cluster-robust standard error of that mean, at least the states-paired one (nan: one cluster)
    pairs: int
    clusters: int

    @property
    def z(self) -> float:
        """The difference in standard errors (nan when the error is unknown or 0: every pair differs
        by the same amount)."""
        return self.mean / self.se if math.isfinite(self.se) and self.se > 1e-9 else float("nan")


def seed_clusters(keys: Collection[tuple]) -> dict[tuple, Hashable] | None:
    """The seed (a key's first element) as each key's cluster for ``paired_difference``; None (every
    pair its own cluster, the states-paired error) when the keys come from one seed, where clusters
    by seed would be a single cluster with no error at all."""
    seeds = {k: k[0] for k in keys}
    return seeds if len(set(seeds.values())) > 1 else None


def _cr1(cluster_sums: Collection[float], n: int) -> float:
    """CR1 standard error of a mean of n values from their clusters' sums of deviations."""
    g = len(cluster_sums)
    return math.sqrt(g / (g - 1) * sum(s * s for s in cluster_sums) / (n * n)) if g > 1 else float("nan")


def paired_difference(a: Mapping[Hashable, float], b: Mapping[Hashable, float],
                      cluster_of: Mapping[Hashable, Hashable] | None = None) -> PairedDifference:
    """Mean of a[k] - b[k] over the keys both share (e.g. (seed, task, init_state_id) -> success)
    and its standard error clustered by ``cluster_of[k]`` (e.g. the seed): the CR1 estimator
    G / (G - 1) * sum_g (sum_{k in g} (d_k - mean))^2 / n^2. Without ``cluster_of`` every pair is
    its own cluster, which is the ordinary paired standard error sqrt(sum (d - mean)^2 / (n (n - 1))).
    With clusters the error is never below that paired one: from two or three seeds CR1 is itself a
    noisy estimate, and seeds whose mean differences happen to agree would make it 0, while sharing
    a seed can only add variance to the episodes' own."""
    if set(a) != set(b):
        raise ValueError(f"paired comparison of different episodes ({len(set(a) ^ set(b))} unmatched keys)")
    keys = sorted(a, key=repr)
    if not keys:
        raise ValueError("paired comparison of no episodes")
    diffs = {k: float(a[k]) - float(b[k]) for k in keys}
    n = len(keys)
    mean = sum(diffs.values()) / n
    cluster_sums: dict[Hashable, float] = {}
    for k in keys:
        cluster = k if cluster_of is None else cluster_of[k]
        cluster_sums[cluster] = cluster_sums.get(cluster, 0.0) + diffs[k] - mean
    g = len(cluster_sums)
    se = _cr1(cluster_sums.values(), n)
    if cluster_of is not None and g > 1:  # the floor: every pair its own cluster
        se = max(se, _cr1([d - mean for d in diffs.values()], n))
    return PairedDifference(mean=mean, se=se, pairs=n, clusters=g)
