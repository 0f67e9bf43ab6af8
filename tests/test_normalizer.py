import numpy as np
import pytest

from pave_core.normalizer import Normalizer

ACTIONS = np.array([[0.5, 0.0, -1.0], [-0.5, 0.0, 1.0], [0.5, 0.0, 1.0], [0.5, 0.0, 1.0]], np.float32)
PROPRIO = np.array([[1.0], [3.0], [1.0], [3.0]], np.float32)


def test_zscore_scaling_uses_mean_and_std_with_a_floor_for_constant_dimensions():
    n = Normalizer.fit(ACTIONS, PROPRIO)
    np.testing.assert_allclose(n.action_mean, [0.25, 0.0, 0.5])
    np.testing.assert_allclose(n.action_std, [np.sqrt(0.1875), 1e-3, np.sqrt(0.75)], rtol=1e-6)
    np.testing.assert_allclose([n.proprio_mean, n.proprio_std], [[2.0], [1.0]])


def test_range_scaling_maps_each_action_dimension_onto_minus_one_to_one():
    n = Normalizer.fit(ACTIONS, PROPRIO, action_scaling="range")
    np.testing.assert_allclose(n.action_mean, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(n.action_std, [0.5, 1e-3, 1.0])
    scaled = (ACTIONS - n.action_mean) / n.action_std
    np.testing.assert_allclose(scaled.min(0), [-1.0, 0.0, -1.0])
    np.testing.assert_allclose(scaled.max(0), [1.0, 0.0, 1.0])
    np.testing.assert_allclose([n.proprio_mean, n.proprio_std], [[2.0], [1.0]])  # proprio stays z-scored


def test_unknown_scaling_is_refused():
    with pytest.raises(ValueError, match="action_scaling"):
        Normalizer.fit(ACTIONS, PROPRIO, action_scaling="quantile")
