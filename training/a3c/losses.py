"""The learners' objectives: A3C's n-step returns and actor-critic loss, PPO's generalised
advantage estimates and clipped surrogate, over a head per action branch with an entropy bonus.
Returns are bootstrapped only past a cut that was not a termination."""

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


def gae_advantages(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    next_values: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """Generalised advantage estimates (Schulman et al., 2016) of a rollout of T steps.

    Each step's temporal difference is ``r + gamma * V(next) - V(s)``, its next state's value 0
    after a termination, the critic's value of the state it led to after a truncation and at the
    rollout's last step (``next_values``), else the next step's ``values``. The advantage sums
    the differences ahead, weighed by ``(gamma * lam) ** k``, up to where the episode or the
    rollout ends: with ``lam`` 1 it is the n-step return less the value (``n_step_returns``),
    with 0 the one-step difference.

    Args:
        rewards, values: (T,) or (T, B): each step's reward and the critic's value of its state
            when it was acted on.
        terminated, truncated: bools of the same shape.
        next_values: the critic's value of the state each step led to (read where needed).
        gamma, lam: the discount and GAE's lambda, each in [0, 1].
    """
    for name, x in (("gamma", gamma), ("lam", lam)):
        if not 0.0 <= x <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {x!r}")
    T = rewards.shape[0]
    values = values.detach().float()
    out = torch.empty(rewards.shape, dtype=torch.float32)
    running = torch.zeros(rewards.shape[1:])
    for t in range(T - 1, -1, -1):
        cut = truncated[t] | (t == T - 1)
        after = values[t + 1] if t + 1 < T else torch.zeros_like(running)
        next_value = torch.where(cut, next_values[t].detach().float(), after)
        next_value = torch.where(terminated[t], torch.zeros_like(next_value), next_value)
        delta = rewards[t] + gamma * next_value - values[t]
        ends = cut | terminated[t]  # the chain stops where the episode or the rollout does
        running = delta + gamma * lam * torch.where(ends, torch.zeros_like(running), running)
        out[t] = running
    return out


@dataclass
class LossParts:
    total: torch.Tensor
    policy: float
    value: float
    entropy: float
    kickstart: float = 0.0  # the teacher's cross-entropy (kickstarting), before its weight
    clip_fraction: float = 0.0  # PPO: the share of samples whose ratio was clipped
    approx_kl: float = 0.0  # PPO: the mean of (ratio - 1) - log(ratio), KL(old || new)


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


def log_probs_and_entropy(
    logits: list[torch.Tensor], actions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The log-probability of each step's actions and the policy's entropy there, each summed
    over the branches (independent given the state): two (T,) tensors."""
    log_prob = torch.zeros(actions.shape[0])
    entropy = torch.zeros(actions.shape[0])
    for b, branch in enumerate(logits):
        logp = torch.log_softmax(branch, dim=-1)
        log_prob = log_prob + logp.gather(1, actions[:, b : b + 1]).squeeze(1)
        entropy = entropy - (logp.exp() * logp).sum(dim=-1)
    return log_prob, entropy


def ppo_loss(
    logits: list[torch.Tensor],
    actions: torch.Tensor,
    values: torch.Tensor,
    old_log_probs: torch.Tensor,
    old_values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    clip_ratio: float = 0.2,
    value_clip: float = 0.0,
    value_coef: float = 0.5,
    entropy_coef: float = 0.01,
) -> LossParts:
    """PPO's loss (Schulman et al., 2017) for a head per action branch: the clipped surrogate
    ``-mean(min(rho * A, clip(rho, 1 - eps, 1 + eps) * A))`` with ``rho`` the ratio of the
    actions' probability now to when they were acted on, the critic's squared error to the
    returns (with ``value_clip`` > 0, the larger of it and the error of the value kept within
    ``value_clip`` of the old one), and the entropy bonus. The advantages are used as given
    (the worker normalises them per minibatch).

    Args:
        logits: one (N, n_b) tensor per branch; actions: (N, B) the values taken.
        values: (N,) the critic's values now (with gradient).
        old_log_probs, old_values: (N,) the actions' log-probability and the state's value when
            acted on.
        advantages, returns: (N,) the advantages and the returns the critic learns.
    """
    log_prob, entropy = log_probs_and_entropy(logits, actions)
    log_ratio = log_prob - old_log_probs.detach()
    ratio = log_ratio.exp()
    advantages = advantages.detach()
    clipped = ratio.clamp(1.0 - clip_ratio, 1.0 + clip_ratio)
    policy = -torch.min(ratio * advantages, clipped * advantages).mean()
    returns = returns.detach()
    value = (values - returns).pow(2)
    if value_clip > 0:
        old = old_values.detach()
        kept = old + (values - old).clamp(-value_clip, value_clip)
        value = torch.max(value, (kept - returns).pow(2))
    value = value.mean()
    entropy = entropy.mean()
    total = policy + value_coef * value - entropy_coef * entropy
    with torch.no_grad():
        clip_fraction = float(((ratio - 1.0).abs() > clip_ratio).float().mean())
        approx_kl = float(((ratio - 1.0) - log_ratio).mean())
    return LossParts(total, float(policy.detach()), float(value.detach()),
                     float(entropy.detach()), clip_fraction=clip_fraction,
                     approx_kl=approx_kl)  # fmt: skip


def loss_terms(
    logits: list[torch.Tensor], actions: torch.Tensor, values: torch.Tensor, returns: torch.Tensor
) -> dict[str, torch.Tensor]:
    """The actor-critic loss's terms, unweighted and with their gradients: "policy" (the policy
    gradient's surrogate, the advantage detached), "value" (the critic's squared error) and
    "entropy" (the policy's, summed over the branches), each a mean over the steps."""
    advantage = returns - values
    log_prob, entropy = log_probs_and_entropy(logits, actions)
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
