import math

import numpy as np
import pytest
import torch

from pave_core.values import (
    NoEligibleChunksError,
    distributional_value_loss,
    episode_rewards,
    expected_value,
    label_chunks,
    normalized_return,
    nstep_advantages,
    returns_to_go,
    two_hot,
    value_supports,
)

torch.set_num_threads(1)


def test_success_of_length_5_with_horizon_10():
    rewards = episode_rewards(5, success=True, task_horizon=10)
    assert rewards.tolist() == [-1, -1, -1, -1, 0]
    G = returns_to_go(rewards)
    assert G.tolist() == [-4, -3, -2, -1, 0]
    # y = G / (2*10)
    assert normalized_return(G, 10) == pytest.approx([-0.2, -0.15, -0.1, -0.05, 0.0])


def test_failure_of_length_4_with_horizon_10():
    rewards = episode_rewards(4, success=False, task_horizon=10)
    assert rewards.tolist() == [-1, -1, -1, -10]  # terminal -C_fail = -M
    G = returns_to_go(rewards)
    assert G.tolist() == [-13, -12, -11, -10]  # -10 - 3, -10 - 2, -10 - 1, -10
    assert normalized_return(G, 10) == pytest.approx([-0.65, -0.6, -0.55, -0.5])


def test_normalized_return_clips_a_failure_longer_than_the_horizon():
    # L = 15 > M = 10: G_0 = -14 - 10 = -24, y = -1.2 -> -1; G_14 = -10 -> -0.5
    y = normalized_return(returns_to_go(episode_rewards(15, success=False, task_horizon=10)), 10)
    assert y[0] == -1.0
    assert y[-1] == pytest.approx(-0.5)


def test_value_supports_span_minus_one_to_zero():
    supports = value_supports()
    assert len(supports) == 201
    assert supports[0] == -1.0 and supports[-1] == 0.0
    assert supports[1] - supports[0] == pytest.approx(0.005)  # 1 / 200


def test_two_hot_on_five_supports():
    supports = value_supports(num_bins=5)  # -1, -0.75, -0.5, -0.25, 0
    probs = two_hot(np.array([-0.5, -0.6, -1.0, 0.0, -1.3]), supports)
    expected = [
        [0, 0, 1, 0, 0],  # exactly on -0.5
        [0, 0.4, 0.6, 0, 0],  # (-0.6 + 0.75) / 0.25 = 0.6 on -0.5, 0.4 on -0.75
        [1, 0, 0, 0, 0],  # low end
        [0, 0, 0, 0, 1],  # high end
        [1, 0, 0, 0, 0],  # below the supports: clipped to -1
    ]
    np.testing.assert_allclose(probs, expected, atol=1e-12)


def test_two_hot_on_201_supports_is_exact_at_supports_and_keeps_batch_shape():
    supports = value_supports()
    probs = two_hot(supports[[0, 100, 200]], supports)
    assert probs.shape == (3, 201)
    assert probs[0, 0] == 1.0 and probs[1, 100] == 1.0 and probs[2, 200] == 1.0
    assert probs.sum() == 3.0
    # -0.4975 sits halfway between z_100 = -0.5 and z_101 = -0.495
    halfway = two_hot(np.array([[-0.4975]]), supports)
    assert halfway.shape == (1, 1, 201)
    assert halfway[0, 0, 100] == pytest.approx(0.5) and halfway[0, 0, 101] == pytest.approx(0.5)
    with pytest.raises(ValueError):
        two_hot(np.array([np.nan]), supports)


def test_distributional_value_loss_is_cross_entropy():
    # softmax([0, ln 3]) = [0.25, 0.75]; target [1, 0]: -ln 0.25 = ln 4
    logits = torch.tensor([[0.0, math.log(3.0)]], requires_grad=True)
    loss = distributional_value_loss(logits, torch.tensor([[1.0, 0.0]]))
    assert loss.item() == pytest.approx(math.log(4.0))
    loss.backward()
    # d/dlogits = softmax - target = [0.25 - 1, 0.75 - 0]
    assert logits.grad.tolist()[0] == pytest.approx([-0.75, 0.75])
    # batch mean: rows ln 4 and (uniform logits, target [.5, .5]) ln 2 -> 1.5 ln 2
    batch = distributional_value_loss(
        torch.tensor([[0.0, math.log(3.0)], [0.0, 0.0]]), torch.tensor([[1.0, 0.0], [0.5, 0.5]])
    )
    assert batch.item() == pytest.approx(1.5 * math.log(2.0))


def test_expected_value_is_the_distribution_mean():
    # 0.25 * -1 + 0.75 * 0 = -0.25
    logits = torch.tensor([[0.0, math.log(3.0)]])
    assert expected_value(logits, np.array([-1.0, 0.0])).item() == pytest.approx(-0.25)
    # uniform over 201 supports symmetric about -0.5
    assert expected_value(torch.zeros(201), value_supports()).item() == pytest.approx(-0.5)


def test_nstep_on_an_episode_shorter_than_n():
    # L = 5 success, M = 10, N = 20: rbar = [-.05]*4 + [0], never bootstraps
    rewards = episode_rewards(5, success=True, task_horizon=10)
    values = np.array([-0.3, -0.2, -0.1, -0.05, 0.0])
    out = nstep_advantages(rewards, values, task_horizon=10, n_step=20)
    assert not out["bootstrap"].any()
    assert np.isnan(out["value_next"]).all()
    # Ghat = y = [-0.2, -0.15, -0.1, -0.05, 0]; A = Ghat - V
    assert out["nstep_return"] == pytest.approx([-0.2, -0.15, -0.1, -0.05, 0.0])
    assert out["advantage"] == pytest.approx([0.1, 0.05, 0.0, 0.0, 0.0])
    assert out["value"].tolist() == values.tolist()


def test_nstep_on_a_failure_with_bootstrap():
    # L = 4 failure, M = 10, N = 2: rbar = [-.05, -.05, -.05, -.5]
    rewards = episode_rewards(4, success=False, task_horizon=10)
    values = np.array([-0.6, -0.55, -0.5, -0.45])
    out = nstep_advantages(rewards, values, task_horizon=10, n_step=2)
    assert out["bootstrap"].tolist() == [True, True, False, False]  # t + 2 < 4
    # t=0: -.1 + V2 = -.6; t=1: -.1 + V3 = -.55; t=2: -.05 - .5 = -.55; t=3: -.5
    assert out["nstep_return"] == pytest.approx([-0.6, -0.55, -0.55, -0.5])
    assert out["advantage"] == pytest.approx([0.0, 0.0, -0.05, -0.05])


def test_nstep_bootstrap_boundary_on_25_steps():
    # L = 25 success, M = 25, N = 20: rbar = -1/50 = -0.02 except terminal 0; V_t = -t/100
    rewards = episode_rewards(25, success=True, task_horizon=25)
    values = -np.arange(25) / 100
    out = nstep_advantages(rewards, values, task_horizon=25, n_step=20)
    assert out["bootstrap"].tolist() == [True] * 5 + [False] * 20  # t + 20 < 25 iff t <= 4
    assert out["value_next"][:5] == pytest.approx([-0.20, -0.21, -0.22, -0.23, -0.24])
    assert np.isnan(out["value_next"][5:]).all()
    # t=0: 20*-0.02 + V20 = -0.4 - 0.2 = -0.6, A = -0.6 - 0
    # t=4: -0.4 + V24 = -0.64, A = -0.64 + 0.04 = -0.6
    # t=5: 19*-0.02 + 0 (terminal, no bootstrap) = -0.38, A = -0.38 + 0.05 = -0.33
    # t=24: terminal 0 only, A = 0 + 0.24
    assert out["nstep_return"][[0, 4, 5, 24]] == pytest.approx([-0.6, -0.64, -0.38, 0.0])
    assert out["advantage"][[0, 4, 5, 24]] == pytest.approx([-0.6, -0.6, -0.33, 0.24])


def test_nstep_rejects_values_of_the_wrong_length():
    with pytest.raises(ValueError):
        nstep_advantages(np.array([-1.0, 0.0]), np.array([0.0]), task_horizon=10)


def test_label_chunks_top_30_percent_per_task_with_ties_and_experts():
    rows = [
        # task, source, eligible, advantage, expected label
        ("A", "policy", True, 0.5, "negative"),
        ("A", "policy", True, 0.9, "positive"),  # A rank 1
        ("B", "policy", True, 0.1, "negative"),
        ("A", "policy", True, 0.1, "negative"),
        ("A", "policy", True, 0.7, "positive"),  # A rank 2 (first 0.7)
        ("A", "policy", True, 0.7, "positive"),  # A rank 3 (second 0.7)
        ("B", "policy", True, 0.3, "positive"),
        ("A", "policy", True, 0.2, "negative"),
        ("A", "policy", True, 0.7, "negative"),  # third 0.7: tie at the threshold, later row loses
        ("A", "policy", False, 5.0, "no_action"),  # ineligible: not ranked, trains no action
        ("A", "policy", True, 0.0, "negative"),
        ("A", "expert", False, np.nan, "positive"),  # experts are positive, never ranked
        ("A", "policy", True, -0.1, "negative"),
        ("B", "policy", True, 0.3, "positive"),
        ("A", "correction", True, -9.0, "positive"),  # corrections are positive, never ranked
        ("A", "policy", True, 0.4, "negative"),
        ("B", "policy", True, 0.2, "negative"),
    ]
    # A: 10 ranked rows -> ceil(0.3*10) = 3 positive; B: 4 rows -> ceil(1.2) = 2 positive
    task, source, eligible, advantage, expected = map(list, zip(*rows))
    labels = label_chunks(np.array(task), np.array(advantage), np.array(eligible), np.array(source))
    assert labels.tolist() == expected


def test_label_chunks_names_a_task_without_eligible_chunks():
    with pytest.raises(NoEligibleChunksError, match="'stack'"):
        label_chunks(
            np.array(["lift", "stack", "stack"]),
            np.array([0.1, 0.2, 0.3]),
            np.array([True, False, True]),
            np.array(["policy", "policy", "expert"]),
        )
    assert issubclass(NoEligibleChunksError, ValueError)


def test_label_chunks_rejects_an_unknown_source():
    with pytest.raises(ValueError, match="human"):
        label_chunks(np.array(["lift"]), np.array([0.0]), np.array([True]), np.array(["human"]))
