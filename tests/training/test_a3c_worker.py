"""An A3C worker on the basic scenario: gradients for every parameter, episodes handed on,
memory cleared at episode ends, a non-finite loss kept away from the global model."""

import math

import gymnasium as gym
import pytest
import torch

import hpsp.platform.env  # noqa: F401  (registers the ids)
from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.training.a3c.worker import Worker


def make_worker(time_limit_s=10.0, n_steps=12, num_envs=1, **net):
    torch.manual_seed(0)
    return Worker(
        # Strafing only: no shot ends an episode before its time limit.
        lambda: gym.make(
            "hpsp/Basic-v0",
            time_limit_s=time_limit_s,
            render=False,
            actions={"strafe": ["left", "right"]},
        ),
        lambda: MemoryDecisionNetwork(NetworkConfig(memory_steps=3, init="torch", **net)),
        seed=5,
        n_steps=n_steps,
        num_envs=num_envs,
    )


def test_a_rollout_gives_a_finite_gradient_for_every_parameter():
    w = make_worker()
    grads, stats = w.rollout()
    assert stats.steps == 12 and math.isfinite(stats.grad_norm)
    params = list(w.net.parameters())
    assert len(grads) == len(params)
    assert all(g is not None and g.shape == p.shape and torch.isfinite(g).all()
               for g, p in zip(grads, params, strict=True))  # fmt: skip
    assert any(g.abs().sum() > 0 for g in grads[-3:]), "the heads learn"
    w.close()


def test_an_episode_that_ends_is_handed_on_and_the_memory_starts_again():
    w = make_worker(time_limit_s=1.0, n_steps=10)  # 9 steps to the time limit, then one more
    _, stats = w.rollout()
    assert stats.steps == 10, "the environment was reset and went on"
    assert len(stats.finished) == 1 and stats.finished[0]["outcome"] == "timeout"
    assert not w.memory[:, :2].any(), "nothing of the last episode is remembered"
    assert w.memory[:, 2].any(), "the new episode's first step is"
    w.close()


def test_environments_side_by_side_give_one_gradient_over_all_their_steps():
    w = make_worker(time_limit_s=1.0, n_steps=10, num_envs=3)
    places = {tuple(env.unwrapped.match.position("target")) for env in w.envs}
    assert len(places) == 3, "seeded apart: the target stands at a different place in each"
    grads, stats = w.rollout()
    assert stats.steps == 30 and len(stats.finished) == 3
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert w.memory.shape[0] == 3 and not w.memory[:, :2].any()
    w.close()


@pytest.mark.parametrize("features", [True, False])
def test_a_timeout_ends_the_return_where_the_time_left_is_observed_else_is_bootstrapped(features):
    w = make_worker(time_limit_s=1.0, n_steps=10, use_features=features)
    with torch.no_grad():
        w.net.value.bias.fill_(100.0)  # every state is worth 100: a bootstrap shows
    rollout = w.collect()
    timeout_step = rollout.returns[8]  # 9 steps to the time limit
    assert rollout.finished[0]["outcome"] == "timeout"
    if features:  # the time left is an input: the timeout is part of the task, terminal
        assert abs(timeout_step) < 5
    else:  # nothing says time is running out: the episode is cut, bootstrapped
        assert timeout_step > 90
    assert rollout.returns[9] > 90, "the next episode's step is bootstrapped as ever"
    w.close()


def test_a_non_finite_loss_gives_no_gradient():
    w = make_worker()
    with torch.no_grad():
        w.net.value.bias.fill_(math.nan)
    grads, stats = w.rollout()
    assert all(g is None for g in grads) and math.isnan(stats.grad_norm)
    w.close()


def test_a_worker_continues_the_random_streams_it_is_given():
    a, b = make_worker(), make_worker()
    b.pull(a.net.state_dict())
    state = a.rng_state()
    a.set_rng_state(state)
    b.generator.manual_seed(123)  # elsewhere, until it is given a's streams
    b.set_rng_state(state)
    grads_a, stats_a = a.rollout()
    grads_b, stats_b = b.rollout()
    assert stats_a.loss.policy == stats_b.loss.policy
    assert all(torch.equal(x, y) for x, y in zip(grads_a, grads_b, strict=True))
    a.close()
    b.close()


@pytest.mark.slow
def test_the_batched_gradient_pass_equals_a_graph_kept_step_by_step():
    from hpsp.training.a3c.losses import actor_critic_loss

    w = make_worker(time_limit_s=1.0, n_steps=10, num_envs=3)  # episodes end at step 9
    rollout = w.collect()
    grads, stats = w.gradients(rollout)
    # The reference: each step on its own (3 environments), its graph kept, one loss over all.
    w.net.zero_grad()
    outs = [
        w.net({k: v[3 * t : 3 * t + 3] for k, v in rollout.observations.items()},
                rollout.memory[3 * t : 3 * t + 3])
        for t in range(10)
    ]  # fmt: skip
    logits = [torch.cat([o.logits[b] for o in outs]) for b in range(len(outs[0].logits))]
    loss = actor_critic_loss(logits, rollout.actions, torch.cat([o.value for o in outs]),
                             rollout.returns, w.value_coef, w.entropy_coef)  # fmt: skip
    loss.total.backward()
    torch.nn.utils.clip_grad_norm_(w.net.parameters(), w.max_grad_norm)
    assert stats.steps == 30 and stats.finished, "an episode ended inside the rollout"
    assert rollout.memory.abs().sum() > 0, "the memory held codes"
    for g, p in zip(grads, w.net.parameters(), strict=True):
        torch.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-6)
    w.close()
