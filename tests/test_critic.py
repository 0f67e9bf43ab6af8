import numpy as np
import pytest
import torch

from pave_core.models.critic import CriticConfig, ValueCritic
from pave_core.train.critic import (calibration_table, episode_folds, predict_values, score_outside_pool, score_pool,
                                    value_targets)

torch.set_num_threads(1)


def test_value_targets_follow_eq_13():
    # success of L = 3 and failure of L = 2, M = 10: y = G / 20
    y = value_targets(["a", "a", "a", "b", "b"], np.array([0, 1, 2, 0, 1]), np.array([3, 3, 3, 2, 2]),
                      np.array([True, True, True, False, False]), np.array([10] * 5))
    np.testing.assert_allclose(y, [-2 / 20, -1 / 20, 0.0, -11 / 20, -10 / 20])


def _toy_pool(n_episodes=12, length=10, seed=0):
    """States whose first token says how far the episode is from its end, so V is learnable."""
    rng = np.random.default_rng(seed)
    ids, states, y = [], [], []
    for e in range(n_episodes):
        for t in range(length):
            ids.append(f"e{e}")
            token = np.zeros((2, 8), np.float32)
            token[0, 0] = (length - t) / length
            states.append(token + rng.normal(0, 0.01, token.shape))
            y.append(-(length - 1 - t) / 20)
    return ids, torch.tensor(np.stack(states)), np.array(y)


@pytest.mark.parametrize("kind", ["distributional", "scalar"])
def test_critic_learns_values_in_range(kind):
    ids, states, y = _toy_pool()
    proprio = np.zeros((len(y), 9), np.float32)
    scores = score_pool(CriticConfig(kind=kind, width=32, num_layers=1), states, proprio, y, ids, folds=2,
                        steps=300, batch_size=32, lr=3e-3, seed=0)
    in_sample = [row["loss"] for row in scores.log if row["fold"] == -1]
    assert in_sample[-1] < in_sample[0]
    for values in (scores.in_sample, scores.cross_fit):
        assert np.all(values >= -1.0) and np.all(values <= 0.0)
        assert np.corrcoef(values, y)[0, 1] > 0.9


def test_cross_fitting_scores_each_episode_with_a_critic_that_did_not_see_it():
    ids, states, y = _toy_pool()
    proprio = np.zeros((len(y), 9), np.float32)
    scores = score_pool(CriticConfig(width=16, num_layers=1), states, proprio, y, ids,
                        folds=3, steps=20, batch_size=16, lr=1e-3, seed=0)
    assert len(scores.critics) == 4 and np.all(np.isfinite(scores.cross_fit))
    np.testing.assert_array_equal(scores.fold, episode_folds(ids, 3))
    for episode in set(ids):  # one fold per episode
        assert len(set(scores.fold[np.array(ids) == episode])) == 1
    # balanced: 12 episodes in 3 folds of 4; the critic of fold k (critics[k + 1]) never saw fold k
    assert sorted(np.bincount([scores.fold[ids.index(e)] for e in set(ids)]).tolist()) == [4, 4, 4]
    held = np.flatnonzero(scores.fold == 0)
    np.testing.assert_allclose(scores.cross_fit[held], predict_values(
        scores.critics[1], states[torch.from_numpy(held)],
        torch.zeros(len(held), 9)), rtol=1e-6)


def test_states_outside_the_pool_are_scored_by_the_in_sample_critic_and_the_folds_mean():
    ids, states, y = _toy_pool()
    proprio = np.random.default_rng(1).normal(3.0, 2.0, (len(y), 9)).astype(np.float32)
    scores = score_pool(CriticConfig(width=16, num_layers=1), states, proprio, y, ids,
                        folds=2, steps=20, batch_size=16, lr=1e-3, seed=0)
    # a pooled state scored "outside" reads its proprioception through the pool's statistics, as in the pool
    in_sample, cross_fit = score_outside_pool(scores, states[:5], proprio[:5])
    np.testing.assert_allclose(in_sample, scores.in_sample[:5], rtol=1e-6)
    normalised = torch.from_numpy((proprio[:5] - scores.proprio_mean) / scores.proprio_std).float()
    folds = [predict_values(critic, states[:5], normalised) for critic in scores.critics[1:]]
    np.testing.assert_allclose(cross_fit, (folds[0] + folds[1]) / 2, rtol=1e-6)


def test_critics_trained_in_two_processes_are_the_ones_trained_in_one():
    ids, states, y = _toy_pool(n_episodes=4, length=5)
    proprio = np.zeros((len(y), 9), np.float32)
    kwargs = dict(folds=2, steps=10, batch_size=8, lr=1e-3, seed=3)
    one = score_pool(CriticConfig(width=16, num_layers=1), states, proprio, y, ids, workers=1, **kwargs)
    two = score_pool(CriticConfig(width=16, num_layers=1), states, proprio, y, ids, workers=2, **kwargs)
    np.testing.assert_array_equal(one.in_sample, two.in_sample)
    np.testing.assert_array_equal(one.cross_fit, two.cross_fit)


def test_cross_fitting_needs_as_many_initial_states_as_folds():
    ids, states, y = _toy_pool(n_episodes=2, length=3)
    with pytest.raises(ValueError, match="at least 3 initial states"):
        score_pool(CriticConfig(width=16, num_layers=1), states, np.zeros((len(y), 9), np.float32), y, ids,
                   folds=3, steps=1, batch_size=2, lr=1e-3, seed=0)


def test_distributional_head_has_201_bins_and_expectation_in_range():
    critic = ValueCritic(CriticConfig(), state_dim=16, proprio_dim=9)
    logits = critic(torch.randn(3, 5, 16), torch.randn(3, 9))
    assert logits.shape == (3, 201)
    value = critic.value(logits)
    assert torch.all(value <= 0) and torch.all(value >= -1)


def test_calibration_bins():
    rows = calibration_table(np.array([-0.95, -0.92, -0.05]), np.array([-1.0, -0.8, 0.0]), bins=10)
    assert rows[0]["count"] == 2 and rows[0]["mean_value"] == pytest.approx(-0.935)
    assert rows[0]["mean_return"] == pytest.approx(-0.9) and rows[9]["count"] == 1
    assert rows[5]["mean_value"] is None
