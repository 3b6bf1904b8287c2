"""Kickstarting: a teacher's actions in the states the learner visits, learnt alongside the
return with a weight that fades out; off, nothing of it reaches the loss."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import hpsp.platform.env  # noqa: F401  (registers the ids)
from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.training.a3c.config import (
    kickstart_balanced_branches,
    kickstart_taught_branches,
    kickstart_weight,
    make_config,
)
from hpsp.training.a3c.losses import teacher_cross_entropy
from hpsp.training.a3c.worker import Worker


def taught(**values):
    """A kickstarted run's config: a head per action branch, as a teacher's actions are."""
    return make_config(actions="branches", **values)


def test_a_teacher_needs_a_head_per_branch():
    with pytest.raises(ValueError, match="'kickstart_teacher' needs actions 'branches'"):
        make_config(kickstart_teacher="idle")


def make_worker(teacher, num_envs=2):
    torch.manual_seed(0)
    return Worker(
        lambda: gym.make("hpsp/Basic-v0", time_limit_s=2.0, render=False),
        lambda: MemoryDecisionNetwork(NetworkConfig(memory_steps=3)),
        seed=5,
        n_steps=5,
        entropy_coef=0.0,
        num_envs=num_envs,
        teacher=teacher,
    )


def test_the_teachers_term_is_the_cross_entropy_summed_over_branches():
    torch.manual_seed(1)
    logits = [torch.randn(6, 3), torch.randn(6, 5)]
    labels = torch.tensor([[0, 4], [1, 3], [2, 2], [0, 1], [1, 0], [2, 4]])
    by_hand = sum(
        -torch.log_softmax(branch, -1)[torch.arange(6), labels[:, b]].mean()
        for b, branch in enumerate(logits)
    )
    assert torch.allclose(teacher_cross_entropy(logits, labels), by_hand)


def test_the_teachers_weight_fades_linearly_to_zero():
    cfg = taught(kickstart_teacher="idle", kickstart_coef=2.0, kickstart_frames=1000)
    assert [kickstart_weight(cfg, f) for f in (0, 250, 1000, 5000)] == [2.0, 1.5, 0.0, 0.0]
    assert kickstart_weight(make_config(), 0) == 0.0, "no teacher, no weight"
    with pytest.raises(ValueError, match="'kickstart_teacher' must be a policy of"):
        taught(kickstart_teacher="nobody")


def test_the_teachers_weight_can_fade_to_a_floor_and_stay_there():
    cfg = taught(kickstart_teacher="idle", kickstart_coef=1.0, kickstart_frames=1000,
                      kickstart_floor=0.5)  # fmt: skip
    assert [kickstart_weight(cfg, f) for f in (0, 500, 1000, 10**9)] == [1.0, 0.75, 0.5, 0.5]
    with pytest.raises(ValueError, match=r"'kickstart_floor' .* must not exceed kickstart_coef"):
        taught(kickstart_teacher="idle", kickstart_coef=0.5, kickstart_floor=1.0)


def agreement(worker, rollout):
    """The share of steps where the greedy action is the teacher's on every branch."""
    with torch.no_grad():
        out = worker.net(rollout.observations, rollout.memory)
    greedy = torch.stack([branch.argmax(-1) for branch in out.logits], dim=1)
    return float((greedy == rollout.teacher_actions).all(dim=1).float().mean())


@pytest.mark.parametrize("weight", [0.0, 5.0])
@pytest.mark.slow
def test_the_learner_comes_to_act_as_its_teacher_only_when_it_is_weighed(weight):
    w = make_worker("idle")
    first = w.collect()
    assert first.teacher_actions.shape == (10, first.actions.shape[1])
    assert not first.teacher_actions.any(), "the idle teacher does nothing on every branch"
    before = agreement(w, first)
    optimiser = torch.optim.Adam(w.net.parameters(), lr=1e-3)
    w.kickstart_weight = weight
    for _ in range(40):
        grads, stats = w.gradients(w.collect())
        assert np.isfinite(stats.loss.kickstart) and stats.loss.kickstart >= 0
        for p, g in zip(w.net.parameters(), grads, strict=True):
            p.grad = g
        optimiser.step()
    after = agreement(w, w.collect())
    w.close()
    if weight:
        assert before < 0.2 and after > 0.9, (before, after)
    else:
        assert after < 0.2, "nothing pulls it to the teacher"


def test_without_a_teacher_a_rollout_has_no_labels_and_no_term():
    w = make_worker("", num_envs=1)
    rollout = w.collect()
    assert rollout.teacher_actions is None
    assert w.gradients(rollout)[1].loss.kickstart == 0.0
    w.close()


@pytest.mark.slow
def test_hpsp_train_kickstarts_from_the_command_line(tmp_path):
    import csv
    import json
    import subprocess
    import sys

    run = tmp_path / "run"
    out = subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", "train", "basic",
         "--workers", "1", "--envs-per-worker", "2", "--frames", "400", "--no-render",
         "--eval-episodes", "0", "--actions", "branches", "--kickstart-teacher", "idle",
         "--kickstart-frames", "200",
         "--out", str(run), "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["kickstart_teacher"] == "idle" and cfg["kickstart_frames"] == 200
    rows = list(csv.DictReader((run / "updates.csv").read_text().splitlines()))
    assert rows and all(float(r["kickstart"]) > 0 for r in rows), "the teacher's term is logged"


def test_a_balanced_branch_counts_each_teacher_value_alike_however_rare():
    torch.manual_seed(2)
    logits = [torch.randn(8, 3), torch.randn(8, 3)]
    # The second branch's teacher attacks on one step in eight.
    labels = torch.tensor([[0, 0], [1, 0], [2, 0], [0, 0], [1, 0], [2, 1], [0, 0], [1, 0]])
    ce = -torch.log_softmax(logits[1], -1)[torch.arange(8), labels[:, 1]]
    plain = teacher_cross_entropy(logits, labels)
    balanced = teacher_cross_entropy(logits, labels, balanced=(1,))
    first = teacher_cross_entropy([logits[0]], labels[:, :1])
    assert torch.allclose(plain - first, ce.mean())
    assert torch.allclose(balanced - first, (ce[labels[:, 1] == 0].mean() + ce[5]) / 2)


def test_the_teacher_teaches_only_the_branches_it_is_given():
    torch.manual_seed(3)
    logits = [torch.randn(6, 3), torch.randn(6, 3), torch.randn(6, 3)]
    labels = torch.tensor([[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 0, 0], [1, 1, 1], [2, 2, 2]])
    each = [
        teacher_cross_entropy([branch], labels[:, b : b + 1]) for b, branch in enumerate(logits)
    ]
    assert torch.allclose(teacher_cross_entropy(logits, labels, taught=(0, 2)), each[0] + each[2])
    assert torch.allclose(teacher_cross_entropy(logits, labels, taught=None), sum(each))
    cfg = taught(kickstart_teacher="idle", kickstart_branches=("move", "turn"))
    assert kickstart_taught_branches(cfg) == (0, 2)
    assert kickstart_taught_branches(taught(kickstart_teacher="idle")) is None, "all"
    with pytest.raises(ValueError, match=r"'kickstart_branches' must be names from \[.*'fire'"):
        taught(kickstart_teacher="idle", kickstart_branches=("move", "fire"))


def test_a_worker_kickstarts_only_the_branches_it_is_given():
    w = make_worker("idle")
    w.taught, w.kickstart_weight = (0,), 1.0  # the move branch only
    rollout = w.collect()
    _, stats = w.gradients(rollout)
    with torch.no_grad():
        move = w.net(rollout.observations, rollout.memory).logits[0]
    by_hand = torch.nn.functional.cross_entropy(move, rollout.teacher_actions[:, 0])
    assert stats.loss.kickstart == pytest.approx(float(by_hand), rel=1e-5)
    w.close()


def test_kickstart_balance_names_action_branches():
    cfg = taught(kickstart_teacher="idle", kickstart_balance=("weapon", "move"))
    assert kickstart_balanced_branches(cfg) == (6, 0)
    with pytest.raises(ValueError, match=r"'kickstart_balance' must be names from \[.*'fire'"):
        taught(kickstart_teacher="idle", kickstart_balance=("weapon", "fire"))
