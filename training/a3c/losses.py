"""The A3C objective: n-step returns bootstrapped only past a cut that was not a termination,
and the actor-critic loss over a head per action branch with an entropy bonus."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch


def n_step_returns(
    rewards: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    next_values: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Discounted returns of a rollout of T steps, computed backwards.

    A step that terminated the episode is followed by nothing (its tail is 0). A step where the
    episode was truncated (a time limit), and the rollout's last step, would have gone on: their
    tail is the critic's value of the state they led to. Every other step's tail is the next
    step's return.

    Args:
        rewards: (T,) or (T, B) reward of each step (B environments stepped side by side).
        terminated, truncated: bools of the same shape, as the environments returned them.
        next_values: the critic's value of the state each step led to (read where needed).
        gamma: the discount, in [0, 1].
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
    T = rewards.shape[0]
    out = torch.empty(rewards.shape, dtype=torch.float32)
    running = torch.zeros(rewards.shape[1:])
    for t in range(T - 1, -1, -1):
        cut = truncated[t] | (t == T - 1)
        tail = torch.where(cut, next_values[t].detach().float(), running)
        tail = torch.where(terminated[t], torch.zeros_like(tail), tail)
        running = rewards[t] + gamma * tail
        out[t] = running
    return out


@dataclass
class LossParts:
    total: torch.Tensor
    policy: float
    value: float
    entropy: float
    kickstart: float = 0.0  # the teacher's cross-entropy (kickstarting), before its weight


def actor_critic_loss(
    logits: list[torch.Tensor],
    actions: torch.Tensor,
    values: torch.Tensor,
    returns: torch.Tensor,
    value_coef: float = 0.5,
    entropy_coef: float = 0.01,
) -> LossParts:
    """A3C's loss for a head per action branch (the branches independent given the state).

    Args:
        logits: one (T, n_b) tensor per branch.
        actions: (T, B) the branch values taken.
        values: (T,) the critic's values (with gradient).
        returns: (T,) n-step returns (no gradient).
    """
    terms = loss_terms(logits, actions, values, returns)
    total = terms["policy"] + value_coef * terms["value"] - entropy_coef * terms["entropy"]
    return LossParts(total, *(float(terms[k].detach()) for k in ("policy", "value", "entropy")))


def loss_terms(
    logits: list[torch.Tensor], actions: torch.Tensor, values: torch.Tensor, returns: torch.Tensor
) -> dict[str, torch.Tensor]:
    """The actor-critic loss's terms, unweighted and with their gradients: "policy" (the policy
    gradient's surrogate, the advantage detached), "value" (the critic's squared error) and
    "entropy" (the policy's, summed over the branches), each a mean over the steps."""
    advantage = returns - values
    log_prob = torch.zeros_like(values)
    entropy = torch.zeros_like(values)
    for b, branch in enumerate(logits):
        logp = torch.log_softmax(branch, dim=-1)
        log_prob = log_prob + logp.gather(1, actions[:, b : b + 1]).squeeze(1)
        entropy = entropy - (logp.exp() * logp).sum(dim=-1)
    return {
        "policy": -(log_prob * advantage.detach()).mean(),
        "value": advantage.pow(2).mean(),
        "entropy": entropy.mean(),
    }


def teacher_cross_entropy(
    logits: list[torch.Tensor],
    teacher_actions: torch.Tensor,
    balanced: Sequence[int] = (),
    taught: Sequence[int] | None = None,
) -> torch.Tensor:
    """Kickstarting's term: the cross-entropy of the teacher's actions under the policy, summed
    over the action branches (those in ``taught``, every one when None), averaged over the
    steps.

    Args:
        logits: one (T, n_b) tensor per branch.
        teacher_actions: (T, B) the branch values the teacher would have taken.
        balanced: branches whose labels are weighed by the inverse of their count in the batch,
            so each value the teacher took counts as much as any other (the mean over those
            values of their mean cross-entropy): a rare choice, such as the FSM clearer's
            attack on 2% of its steps, is not outvoted by the common one.
    """
    total = torch.zeros(())
    for b, branch in enumerate(logits):
        if taught is not None and b not in taught:
            continue
        labels = teacher_actions[:, b]
        weight = None
        if b in balanced:
            counts = torch.bincount(labels, minlength=branch.shape[-1]).to(branch.dtype)
            weight = torch.where(counts > 0, 1.0 / counts.clamp(min=1), 0.0)
        total = total + torch.nn.functional.cross_entropy(branch, labels, weight=weight)
    return total
