"""Paired, seed-clustered differences and Wilson intervals, on hand-computed numbers."""

import math

import pytest

from pave_core.stats import paired_difference, seed_clusters, wilson_interval


def test_wilson_interval_known_values():
    low, high = wilson_interval(2, 4)  # centre (0.5 + z^2/8) / (1 + z^2/4) = 0.5
    assert (low, high) == pytest.approx((0.1500, 0.8500), abs=1e-4)
    assert wilson_interval(0, 50) == pytest.approx((0.0, 0.0713), abs=1e-4)
    assert wilson_interval(50, 50)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_paired_difference_without_clusters_is_the_paired_standard_error():
    a = {1: 1, 2: 1, 3: 0, 4: 1}
    b = {1: 0, 2: 1, 3: 0, 4: 0}
    d = paired_difference(a, b)  # d = 1, 0, 0, 1: mean 0.5, sum (d - 0.5)^2 = 1, se = sqrt(1 / (4 * 3))
    assert d.mean == 0.5 and d.se == pytest.approx(math.sqrt(1 / 12)) and (d.pairs, d.clusters) == (4, 4)


def test_paired_difference_clustered_by_seed():
    # seed 0: d = 1, 1; seed 1: d = 0, 0; seed 2: d = 1, 0. mean = 0.5
    keys = [(s, i) for s in range(3) for i in range(2)]
    d_values = [1, 1, 0, 0, 1, 0]
    a = {k: v for k, v in zip(keys, d_values)}
    b = {k: 0 for k in keys}
    d = paired_difference(a, b, {k: k[0] for k in keys})
    # cluster sums of (d - 0.5): 1, -1, 0 -> CR1 = 3/2 * 2 / 36 = 1/12
    assert d.mean == 0.5 and d.se == pytest.approx(math.sqrt(1 / 12)) and d.clusters == 3
    assert d.z == pytest.approx(0.5 / math.sqrt(1 / 12))
    with pytest.raises(ValueError, match="unmatched"):
        paired_difference(a, {**b, (9, 9): 0})
    single = paired_difference({1: 1, 2: 0}, {1: 0, 2: 0}, {1: "s", 2: "s"})
    assert math.isnan(single.se) and math.isnan(single.z)


def test_seeds_with_equal_differences_keep_the_states_paired_error():
    # two seeds, each 3 states; both seeds' differences are exactly +1/3: CR1 is 0 up to rounding, the
    # states-paired error sqrt(sum (d - 1/3)^2 / (6 x 5)) = sqrt((2 x 4/9 + 4 x 1/9) / 30) is kept
    a = {(s, i): float(i == 0) for s in (0, 1) for i in range(3)}
    b = {k: 0.0 for k in a}
    d = paired_difference(a, b, {k: k[0] for k in a})
    assert d.mean == pytest.approx(1 / 3) and d.se == pytest.approx(math.sqrt(4 / 90)) and d.clusters == 2
    assert d.z == pytest.approx((1 / 3) / math.sqrt(4 / 90))
    # every pair differs by the same amount: no error, no ratio
    same = paired_difference({k: 1.0 for k in a}, b, {k: k[0] for k in a})
    assert same.se == pytest.approx(0.0, abs=1e-12) and math.isnan(same.z)


def test_seed_clusters_cluster_by_seed_only_when_there_are_several():
    keys = [(0, "task", 1), (0, "task", 2), (1, "task", 1)]
    assert seed_clusters(keys) == {keys[0]: 0, keys[1]: 0, keys[2]: 1}
    # one seed: every pair its own cluster (the states-paired error), not one cluster without an error
    one = [(0, "task", 1), (0, "task", 2)]
    assert seed_clusters(one) is None
    d = paired_difference({one[0]: 1, one[1]: 0}, {one[0]: 0, one[1]: 0}, seed_clusters(one))
    assert d.se == pytest.approx(0.5) and d.clusters == 2  # d = 1, 0: sqrt(0.5 / (2 x 1))
