"""PPO beside A3C: GAE and the clipped objective against values worked out by hand, a worker's
epochs of minibatches (each sample's memory as it acted), the options PPO alone reads refused
for A3C by name, and runs that resume exactly and replace a killed worker."""

import csv
import math
import multiprocessing as mp
import os
import signal
import threading
import time

import gymnasium as gym
import pytest
import torch

import hpsp.platform.env  # noqa: F401  (registers the ids)
from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.training.a3c.config import PPO_ONLY, make_config, rollout_steps
from hpsp.training.a3c.losses import gae_advantages, n_step_returns, ppo_loss
from hpsp.training.a3c.runfolder import load_training_checkpoint
from hpsp.training.a3c.trainer import train
from hpsp.training.a3c.worker import PPOSettings, Worker
from hpsp.training.specs import SpecError
from tests.conftest import assert_same_training_state

F, T_ = False, True
SMALL = {"algo": "ppo", "workers": 2, "envs_per_worker": 2, "render": False, "memory_steps": 2,
         "n_steps": 8, "minibatches": 2, "eval_episodes": 1}  # fmt: skip


def tensors(*rows, dtype=torch.float32):
    return [torch.tensor(r, dtype=dtype) if dtype else torch.tensor(r) for r in rows]


def gae(rewards, values, terminated, truncated, next_values, gamma=0.5, lam=0.5):
    r, v, nv = tensors(rewards, values, next_values)
    return gae_advantages(r, v, torch.tensor(terminated), torch.tensor(truncated), nv, gamma,
                          lam).tolist()  # fmt: skip


def test_gae_sums_the_temporal_differences_ahead_weighed_by_gamma_lambda():
    # r = 1, 2, 3; V = 1, 2, 4; V after the last step 8; gamma = lambda = 0.5:
    # deltas 1 + 1 - 1 = 1, 2 + 2 - 2 = 2, 3 + 4 - 4 = 3;
    # A2 = 3, A1 = 2 + 0.25 * 3 = 2.75, A0 = 1 + 0.25 * 2.75 = 1.6875
    assert gae([1, 2, 3], [1, 2, 4], [F, F, F], [F, F, F], [0, 0, 8]) == [1.6875, 2.75, 3.0]


def test_gae_stops_at_an_episode_end_bootstrapping_a_truncation_only():
    # Terminated at step 1: its next value is 0 and step 0's sum stops there (A1 = 2 - 2 = 0,
    # A0 = 1 + 0.5 * 2 - 1 + 0.25 * 0 = 1); step 2 starts anew: 3 + 4 - 4 = 3.
    assert gae([1, 2, 3], [1, 2, 4], [F, T_, F], [F, F, F], [9, 9, 8]) == [1.0, 0.0, 3.0]
    # Truncated at step 1: its next value is the critic's of the state it stopped in (6), and
    # step 0's sum stops there too: A1 = 2 + 3 - 2 = 3, A0 = 1 + 1 - 1 + 0.25 * 3 = 1.75.
    assert gae([1, 2, 3], [1, 2, 4], [F, F, F], [F, T_, F], [9, 6, 8]) == [1.75, 3.0, 3.0]
    with pytest.raises(ValueError, match="lam must be in"):
        gae([1], [0], [F], [F], [0], lam=1.5)


def test_gae_at_lambda_one_is_the_n_step_return_less_the_value_and_at_zero_one_step():
    g = torch.Generator().manual_seed(3)
    T, B = 9, 4
    rewards, values, next_values = (torch.randn(T, B, generator=g) for _ in range(3))
    terminated = torch.rand(T, B, generator=g) < 0.15
    truncated = (torch.rand(T, B, generator=g) < 0.15) & ~terminated
    one = gae_advantages(rewards, values, terminated, truncated, next_values, 0.9, 1.0)
    returns = n_step_returns(rewards, terminated, truncated, next_values, 0.9)
    torch.testing.assert_close(one, returns - values)
    zero = gae_advantages(rewards, values, terminated, truncated, next_values, 0.9, 0.0)
    after = torch.cat([values[1:], torch.zeros(1, B)])
    cut = truncated.clone()
    cut[-1] = True
    next_value = torch.where(cut, next_values, after) * ~terminated
    torch.testing.assert_close(zero, rewards + 0.9 * next_value - values)


def test_the_surrogate_is_clipped_where_the_ratio_leaves_one_plus_or_minus_epsilon():
    # One branch of two actions; the logits give p(action 0) = 0.8 now. Old probabilities 0.5
    # (ratio 1.6) and 0.7 (ratio 8/7), the advantages +1 and -2, epsilon 0.2:
    # sample 0: min(1.6 * 1, 1.2 * 1) = 1.2 (clipped); sample 1: min(8/7 * -2, 1.2 * -2)... the
    # ratio 1.143 lies inside [0.8, 1.2], so -2.2857; policy loss -(1.2 - 2.2857) / 2.
    p = 0.8
    logits = torch.tensor([[math.log(p), math.log(1 - p)]] * 2, requires_grad=True)
    actions = torch.tensor([[0], [0]])
    old_log_probs = torch.log(torch.tensor([0.5, 0.7]))
    advantages = torch.tensor([1.0, -2.0])
    values = torch.tensor([0.0, 1.0], requires_grad=True)
    returns = torch.tensor([1.0, 3.0])
    parts = ppo_loss([logits], actions, values, old_log_probs, values.detach(), advantages,
                     returns, clip_ratio=0.2, value_coef=0.5, entropy_coef=0.1)  # fmt: skip
    assert parts.policy == pytest.approx(-(1.2 - 2 * 0.8 / 0.7) / 2)
    assert parts.value == pytest.approx((1 + 4) / 2)
    entropy = -(p * math.log(p) + (1 - p) * math.log(1 - p))
    assert parts.entropy == pytest.approx(entropy)
    assert float(parts.total.detach()) == pytest.approx(parts.policy + 0.5 * 2.5 - 0.1 * entropy)
    assert parts.clip_fraction == 0.5, "sample 0's ratio left the band"
    parts.total.backward()
    # Sample 0 is clipped: its surrogate has no gradient; sample 1's pushes p(action 0) down.
    p_grad = logits.grad[:, 0] - logits.grad[:, 1]
    assert abs(float(p_grad[0])) < 0.11  # the entropy term alone (0.1 * its gradient)
    expected = 2 * 0.8 * 0.2 / 0.7 + 0.1 * 0.16 * math.log(4)  # the surrogate's and entropy's
    assert float(p_grad[1]) == pytest.approx(expected, rel=1e-4)


def test_value_clipping_takes_the_larger_error_of_the_value_kept_near_the_old_one():
    logits = [torch.zeros(1, 2)]
    actions = torch.tensor([[0]])
    old_log_probs = torch.log(torch.tensor([0.5]))
    # V moved from 0 to 2 for a return of 3: unclipped error 1; kept within 0.5 of the old
    # value, 0.5, error 2.5 ** 2 = 6.25, the larger.
    parts = ppo_loss(logits, actions, torch.tensor([2.0]), old_log_probs, torch.tensor([0.0]),
                     torch.tensor([0.0]), torch.tensor([3.0]), value_clip=0.5)  # fmt: skip
    assert parts.value == pytest.approx(6.25)
    unclipped = ppo_loss(
        logits,
        actions,
        torch.tensor([2.0]),
        old_log_probs,
        torch.tensor([0.0]),
        torch.tensor([0.0]),
        torch.tensor([3.0]),
    )
    assert unclipped.value == pytest.approx(1.0)


def make_worker(epochs=2, minibatches=3, num_envs=2, n_steps=10):
    torch.manual_seed(0)
    return Worker(
        lambda: gym.make(
            "hpsp/Basic-v0", time_limit_s=1.0, render=False, actions={"strafe": ["left", "right"]}
        ),
        lambda: MemoryDecisionNetwork(NetworkConfig(memory_steps=3, init="torch")),
        seed=5,
        n_steps=n_steps,
        num_envs=num_envs,
        ppo=PPOSettings(epochs=epochs, minibatches=minibatches),
    )


def test_a_ppo_worker_pushes_a_gradient_per_minibatch_and_pulls_between_them():
    w = make_worker()
    pushed, pulls = [], []
    weights = {k: v.clone() for k, v in w.net.state_dict().items()}

    def pull():
        pulls.append(1)
        return weights

    stats = w.learn(pushed.append, pull)
    assert len(pushed) == stats.updates == 6 and len(pulls) == 5, "2 epochs of 3 minibatches"
    assert stats.steps == 20 and stats.skipped == 0 and math.isfinite(stats.grad_norm)
    assert all(g is not None and torch.isfinite(g).all() for g in pushed[0])
    assert len(stats.finished) == 2, "each environment's 1 s episode ended and went on"
    w.close()


def test_a_minibatch_before_any_update_recomputes_the_policy_that_acted():
    """Each sample keeps the memory it was acted on, so the network unchanged gives each the
    probability it acted with: the ratio is 1 for all, nothing clipped, no divergence."""
    w = make_worker(epochs=1, minibatches=1)
    rollout = w.collect()
    (_, parts, _), *_ = list(w.minibatches(rollout))
    assert parts.clip_fraction == 0.0 and parts.approx_kl == pytest.approx(0.0, abs=1e-6)
    assert rollout.memory.shape[0] == 20 and rollout.memory[2:].abs().sum() > 0
    w.close()


def test_the_minibatches_are_drawn_from_the_workers_random_stream():
    a = make_worker()
    rollout = a.collect()
    state = a.rng_state()
    first = [parts.policy for _, parts, _ in a.minibatches(rollout)]
    a.set_rng_state(state)
    again = [parts.policy for _, parts, _ in a.minibatches(rollout)]
    assert first == again, "the same stream draws the same minibatches"
    a.close()


def test_a_non_finite_loss_withholds_each_minibatchs_gradient_and_counts_them():
    w = make_worker(epochs=2, minibatches=2)
    with torch.no_grad():
        w.net.value.bias.fill_(math.nan)  # the critic: the actions stay finite
    pushed = []
    weights = w.net.state_dict()
    stats = w.learn(pushed.append, lambda: weights)
    assert not pushed and stats.skipped == 4 and stats.updates == 0
    assert math.isnan(stats.grad_norm)
    w.close()


def test_options_ppo_alone_reads_are_refused_for_a3c_naming_them():
    for name, value in (("epochs", 3), ("minibatches", 2), ("clip_ratio", 0.1),
                        ("gae_lambda", 0.9), ("value_clip", 1.0)):  # fmt: skip
        assert name in PPO_ONLY
        with pytest.raises(SpecError, match=f"^{name}: is read by algo ppo only") as e:
            make_config(algo="a3c", **{name: value})
        assert e.value.field == name
        assert getattr(make_config(algo="ppo", **{name: value}), name) == value
    with pytest.raises(SpecError, match=r"^minibatches: 100 minibatches of a rollout of 5 steps"):
        make_config(algo="ppo", n_steps=5, envs_per_worker=2, minibatches=100)
    assert rollout_steps(make_config(algo="a3c")) == 5 and rollout_steps(make_config()) == 32
    assert rollout_steps(make_config(algo="ppo", n_steps=7)) == 7


def test_a_run_saved_before_the_choice_of_algorithm_resumes_as_a3c():
    from hpsp.training.a3c.config import saved_config

    saved = make_config(algo="a3c").as_dict()
    del saved["algo"]
    assert saved_config(saved).algo == "a3c"
    assert saved_config(make_config(algo="ppo").as_dict()).algo == "ppo"


def test_hpsp_train_refuses_a_ppo_option_for_a3c_by_its_option(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "r"
    command = ["train", "basic", "--algo", "a3c", "--epochs", "3", "--out", str(out)]
    done = subprocess.run([sys.executable, "-m", "hpsp.training.cli", *command],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2
    assert "--epochs: is read by algo ppo only; this run's algo is 'a3c'" in done.stderr
    assert not out.exists(), "nothing written"


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_a_ppo_run_resumes_exactly_counters_optimiser_and_random_streams(tmp_path):
    summary = train(make_config(frames=400, **SMALL), tmp_path, progress=False)
    updates = rows(tmp_path / "updates.csv")
    assert all(int(u["gradients"]) == 4 for u in updates), "2 epochs of 2 minibatches"
    assert sum(int(u["gradients"]) for u in updates) == summary["updates"]
    assert {u["clip_fraction"] for u in updates} != {""} and float(updates[-1]["wall_s"]) > 0
    saved, _ = load_training_checkpoint(tmp_path)
    again = train(make_config(frames=saved["frames"], **SMALL), tmp_path, resume=True,
                  progress=False)  # fmt: skip
    reloaded = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert again["frames"] == saved["frames"]
    assert_same_training_state(saved, reloaded)
    for before, after in zip(saved["rng"]["workers"], reloaded["rng"]["workers"], strict=True):
        assert torch.equal(before["actions"], after["actions"]), "the minibatch stream"
        assert before["envs"] == after["envs"]
    assert reloaded["seconds"] >= saved["seconds"] > 0, "the wall time goes on"
    more = train(make_config(frames=saved["frames"] + 200, **SMALL), tmp_path, resume=True,
                 progress=False)  # fmt: skip
    assert more["frames"] >= saved["frames"] + 200 and more["updates"] > saved["updates"]


@pytest.mark.slow
def test_a_ppo_run_from_one_seed_is_the_same_run_again(tmp_path):
    one = {**SMALL, "workers": 1, "eval_episodes": 0}
    for name in ("a", "b"):
        train(make_config(frames=300, seed=3, **one), tmp_path / name, progress=False)
    a, b = (torch.load(tmp_path / n / "latest.pt", weights_only=True) for n in ("a", "b"))
    assert all(torch.equal(v, b["model"][k]) for k, v in a["model"].items())


@pytest.mark.slow
def test_a_ppo_worker_killed_mid_rollout_is_replaced_and_the_run_finishes(tmp_path):
    killed = []

    def kill_one():
        deadline = time.time() + 60
        while time.time() < deadline and not killed:
            updates = tmp_path / "updates.csv"
            if updates.exists() and len(rows(updates)) >= 2:
                victim = mp.active_children()[0]
                os.kill(victim.pid, signal.SIGKILL)
                killed.append(victim.pid)
            time.sleep(0.1)

    thread = threading.Thread(target=kill_one)
    thread.start()
    summary = train(make_config(frames=1200, **SMALL), tmp_path, progress=False)
    thread.join()
    assert killed and summary["restarts"] >= 1 and summary["frames"] >= 1200


@pytest.mark.slow
def test_a_wall_time_budget_ends_the_run_as_finished(tmp_path):
    summary = train(make_config(frames=10**9, wall_time_s=8, **SMALL), tmp_path, progress=False)
    assert not summary["interrupted"] and summary["frames"] < 10**9
    assert torch.load(tmp_path / "latest.pt", weights_only=True)["seconds"] >= 8
