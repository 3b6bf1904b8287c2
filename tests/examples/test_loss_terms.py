"""examples/loss_terms.py: each A3C loss term's share of the update and its push on an action."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hpsp.agents.mdsl.policy import save_weights
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import initial_network, make_env, make_worker

ATTACK = "weapon=attack"


@pytest.fixture
def run(tmp_path):
    """A run directory of shooting-range with the scripted agent as its teacher, and a fresh
    network's checkpoint."""
    cfg = make_config(scenario="shooting-range", envs_per_worker=2, n_steps=5, render=True,
                      actions="branches", kickstart_teacher="scripted",
                      kickstart_balance="weapon")  # fmt: skip
    (tmp_path / "config.json").write_text(json.dumps(cfg.as_dict()))
    env = make_env(cfg)
    net = initial_network(cfg, env)
    env.close()
    return cfg, tmp_path, str(save_weights(tmp_path / "fresh.pt", net))


def test_a_terms_push_is_the_change_a_small_step_along_it_makes(load_example, run):
    example = load_example("loss_terms")
    cfg, _, _ = run
    env = make_env(cfg)
    net = initial_network(cfg, env)
    env.close()
    worker = make_worker(cfg, net.cfg, seed=3)
    worker.pull(net.state_dict())
    action = example.parse_action(ATTACK)
    weights = example.term_weights(cfg, frames=0)
    assert set(weights) == {"policy", "value", "entropy", "kickstart"}
    rollout = worker.collect()
    figures, h = example.rollout_figures(worker, rollout, weights, action)
    assert all(np.isnan(figures[t]["push_plain_elsewhere"]) for t in weights)
    again, _ = example.rollout_figures(worker, rollout, weights, action, elsewhere=h)
    for t in weights:  # the same states elsewhere: the same push
        assert again[t]["push_plain_elsewhere"] == pytest.approx(figures[t]["push_plain_here"])
    assert sum(figures[t]["share"] for t in weights) == pytest.approx(1.0, abs=1e-4)
    assert 0 < figures["p_action"] < 1 and 0 <= figures["teacher_action"] <= 1

    def mean_p() -> float:
        with torch.no_grad():
            out = worker.net(rollout.observations, rollout.memory)
            return float(torch.softmax(out.logits[action[0]], -1)[:, action[1]].mean())

    before, lr = mean_p(), 1e-3
    for term in ("kickstart", "entropy"):
        push = figures[term]["push_plain_here"]
        worker.pull(net.state_dict())
        out = worker.net(rollout.observations, rollout.memory)
        if term == "kickstart":
            loss = example.teacher_cross_entropy(
                out.logits, rollout.teacher_actions, worker.balanced, worker.taught
            )
        else:
            loss = example.loss_terms(out.logits, rollout.actions, out.value, rollout.returns)[term]
        worker.net.zero_grad()
        (weights[term] * loss).backward()
        with torch.no_grad():
            for p in worker.net.parameters():
                if p.grad is not None:
                    p -= lr * p.grad
        change = mean_p() - before
        assert change == pytest.approx(lr * push, rel=0.2, abs=1e-7), term
    worker.close()


def test_the_table_gives_every_term_of_each_checkpoint(load_example, run, capsys):
    example = load_example("loss_terms")
    _, folder, path = run
    assert example.main([str(folder), "--checkpoints", path, "--rollouts", "2",
                         "--no-progress"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert f"### {path}" in out and f"p({ATTACK})" in out
    for term in ("policy", "value", "entropy", "kickstart"):
        assert f"| {term} |" in out


def test_bad_options_are_refused_by_name(load_example, run, capsys, tmp_path):
    example = load_example("loss_terms")
    _, folder, _ = run
    for bad, name in (([str(tmp_path / "nowhere")], "run"),
                      ([str(folder), "--checkpoints", str(tmp_path / "none.pt")], "checkpoints"),
                      ([str(folder), "--rollouts", "0"], "rollouts"),
                      ([str(folder), "--action", "weapon=fire"], "action")):  # fmt: skip
        with pytest.raises(SystemExit) as stop:
            example.main(bad)
        assert stop.value.code == 2 and name in capsys.readouterr().err
