"""A3C's returns and loss against values worked out by hand."""

import math

import pytest
import torch

from hpsp.training.a3c.losses import actor_critic_loss, n_step_returns

F, T_ = False, True


def returns(rewards, terminated, truncated, next_values, gamma=0.5):
    return n_step_returns(
        torch.tensor(rewards, dtype=torch.float32),
        torch.tensor(terminated),
        torch.tensor(truncated),
        torch.tensor(next_values, dtype=torch.float32),
        gamma,
    ).tolist()


def test_a_rollout_cut_mid_episode_bootstraps_from_the_value_after_it():
    # r = 1, 2, 3; V(after the last step) = 8: 3 + 4 = 7, 2 + 3.5 = 5.5, 1 + 2.75 = 3.75
    assert returns([1, 2, 3], [F, F, F], [F, F, F], [0, 0, 8]) == [3.75, 5.5, 7.0]


def test_a_termination_never_bootstraps_and_a_truncation_does():
    # terminated at step 1: step 1's tail is 0 whatever the critic says; step 2 starts anew.
    assert returns([1, 2, 3], [F, T_, F], [F, F, F], [9, 9, 8]) == [2.0, 2.0, 7.0]
    # truncated at step 1 (time limit): its tail is V of the state it stopped in (6).
    assert returns([1, 2, 3], [F, F, F], [F, T_, F], [9, 6, 8]) == [3.5, 5.0, 7.0]
    with pytest.raises(ValueError, match="gamma must be in"):
        returns([1], [F], [F], [0], gamma=1.5)


def test_the_loss_weighs_log_probabilities_by_the_advantage_and_rewards_entropy():
    logits = [torch.zeros(2, 3, requires_grad=True), torch.zeros(2, 2, requires_grad=True)]
    actions = torch.tensor([[0, 1], [2, 0]])
    values = torch.tensor([1.0, 0.0], requires_grad=True)
    rets = torch.tensor([3.0, -1.0])
    parts = actor_critic_loss(logits, actions, values, rets, value_coef=0.5, entropy_coef=0.1)
    logp = math.log(1 / 3) + math.log(1 / 2)  # uniform heads
    advantages = (2.0, -1.0)
    assert parts.policy == pytest.approx(-logp * sum(advantages) / 2)
    assert parts.value == pytest.approx((4 + 1) / 2)
    assert parts.entropy == pytest.approx(math.log(3) + math.log(2))
    expected = parts.policy + 0.5 * parts.value - 0.1 * parts.entropy
    assert float(parts.total.detach()) == pytest.approx(expected)
    parts.total.backward()
    # The taken action of the positive-advantage step gains probability: its logit's gradient
    # is negative (the loss falls as it rises).
    assert logits[0].grad[0, 0] < 0 and logits[0].grad[1, 2] > 0
    assert values.grad[0] < 0, "the critic is pulled up towards the higher return"


def test_returns_of_environments_side_by_side_are_each_columns_own():
    g = torch.Generator().manual_seed(3)
    T, B = 7, 4
    rewards = torch.randn(T, B, generator=g)
    terminated = torch.rand(T, B, generator=g) < 0.2
    truncated = (torch.rand(T, B, generator=g) < 0.2) & ~terminated
    next_values = torch.randn(T, B, generator=g)
    both = n_step_returns(rewards, terminated, truncated, next_values, 0.9)
    for b in range(B):
        column = n_step_returns(rewards[:, b], terminated[:, b], truncated[:, b],
                                next_values[:, b], 0.9)  # fmt: skip
        assert torch.allclose(both[:, b], column)
