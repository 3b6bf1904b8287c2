"""A3C and the objective (the route hint, in every world's observation): the run's network takes
it unless switched off, its checkpoint records it, the checkpoint starts a run of the other key
set by the documented rule and plays as a ``ckpt:`` policy."""

import dataclasses

import pytest
import torch

from hpsp.agents.mdsl.policy import save_weights
from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.setup import NetworkSpec, initial_network, make_env
from hpsp.training.a3c.trainer import train
from hpsp.training.cli import build_parser
from hpsp.training.commands import imitate
from hpsp.training.commands import train as train_command
from hpsp.training.imitation import ImitationConfig, make_teacher_env, student

SCENARIO = """
name = "objective-one-floor"
world = "building"
layout_seed = 5
time_limit_s = 20.0
[world_params]
floors = 1
rooms_per_floor = 4
footprint = [16.0, 12.0]
[observation]
audio = false
objective = true
[[slots]]
name = "blue_0"
team = "blue"
policy = "learned"
spawn = "entrance"
"""
SMALL = {"workers": 1, "envs_per_worker": 1, "render": False, "use_audio": False,
         "memory_steps": 2, "n_steps": 10, "eval_episodes": 0}  # fmt: skip


def scenario(tmp_path) -> str:
    path = tmp_path / "objective.toml"
    path.write_text(SCENARIO)
    return str(path)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A run of a few hundred frames with the objective on: its scenario and checkpoint."""
    tmp_path = tmp_path_factory.mktemp("objective")
    cfg = make_config(scenario=scenario(tmp_path), frames=400, **SMALL)
    summary = train(cfg, tmp_path / "run", progress=False)
    assert summary["frames"] >= 400
    return tmp_path, tmp_path / "run" / "latest.pt"


@pytest.mark.slow
def test_a_run_with_the_objective_trains_a_network_that_takes_it(trained):
    _, checkpoint = trained
    network = torch.load(checkpoint, weights_only=True)["network"]
    assert network["use_objective"] is True and network["n_objective"] == 5
    assert len(network["objective_scales"]) == 5


@pytest.mark.slow
def test_its_checkpoint_starts_a_run_of_either_key_set_key_by_key(trained):
    """With the objective every weight carries over; without it, every weight but the
    objective's encoder and decision block (the documented rule, ``load_matching``)."""
    tmp_path, checkpoint = trained
    saved = torch.load(checkpoint, weights_only=True)["model"]
    cfg = make_config(scenario=scenario(tmp_path), init=str(checkpoint), **SMALL)
    env = make_env(cfg)
    net = initial_network(NetworkSpec.of(cfg), env)
    assert all(torch.equal(net.state_dict()[k], v) for k, v in saved.items())
    env.close()
    plain = make_config(scenario=scenario(tmp_path), init=str(checkpoint), use_objective=False,
                        **SMALL)  # fmt: skip
    env = make_env(plain)
    net = initial_network(NetworkSpec.of(plain), env)
    env.close()
    left_out = {k for k in saved if k not in net.state_dict()}
    assert left_out and all(
        k.startswith(("encoders.objective.", "decision.objective.")) for k in left_out
    )
    assert all(torch.equal(v, saved[k]) for k, v in net.state_dict().items())


def test_a_checkpoint_without_the_objective_starts_a_run_with_it_acting_as_it_did(tmp_path):
    """A network that did not read the objective into a run that does: every weight it has
    carries over; the objective's encoder starts fresh and its decision block at zero, so the
    policy acts exactly as the checkpoint's until training gives the new input a say."""
    plain = make_config(scenario=scenario(tmp_path), use_objective=False, **SMALL)
    env = make_env(plain)
    source = initial_network(NetworkSpec.of(plain), env)
    env.close()
    with torch.no_grad():  # weights away from a fresh network's, so that a lost one would show
        for p in source.parameters():
            p.add_(0.05 * torch.randn_like(p))
    save_weights(tmp_path / "plain.pt", source)
    cfg = make_config(scenario=scenario(tmp_path), init=str(tmp_path / "plain.pt"), **SMALL)
    env = make_env(cfg)
    net = initial_network(NetworkSpec.of(cfg), env)
    env.close()
    assert net.cfg.use_objective and not source.cfg.use_objective
    theirs = source.state_dict()
    for name, value in net.state_dict().items():
        if name in theirs:
            assert torch.equal(value, theirs[name]), name
        else:
            assert name.startswith(("encoders.objective.", "decision.objective.")), name
    assert not net.decision["objective"].weight.any()
    assert net.encoders["objective"].state_dict()  # fresh, not zero: it learns once given a say
    env = make_env(cfg)
    obs, _ = env.reset(seed=3)
    env.close()
    batch = {k: torch.as_tensor(v)[None] for k, v in obs.items()}
    with torch.no_grad():
        ours, theirs = net(batch, net.initial_memory()), source(batch, source.initial_memory())
    assert all(torch.equal(a, b) for a, b in zip(ours.logits, theirs.logits, strict=True))
    assert torch.equal(ours.value, theirs.value)


def test_a_checkpoint_of_the_other_action_heads_is_refused_naming_them(tmp_path):
    branches = make_config(scenario=scenario(tmp_path), actions="branches", **SMALL)
    env = make_env(branches)
    save_weights(tmp_path / "branches.pt", initial_network(NetworkSpec.of(branches), env))
    combos = make_config(scenario=scenario(tmp_path), init=str(tmp_path / "branches.pt"), **SMALL)
    with pytest.raises(ValueError, match="acts with actions 'branches', this run with 'combos'"):
        initial_network(NetworkSpec.of(combos), env)
    env.close()


@pytest.mark.slow
def test_its_checkpoint_plays_as_a_ckpt_policy(trained):
    tmp_path, checkpoint = trained
    s = load_scenario(scenario(tmp_path), policies={"blue_0": f"ckpt:{checkpoint}"})  # it sees
    m = Match(s)
    m.reset(seed=0)
    for _ in range(20):
        m.step({})
    assert m.steps == 20
    assert m.policies["blue_0"].memory.abs().sum() > 0  # it acted through its network
    m.close()


def test_the_objective_switched_off_leaves_the_route_hint_out_of_the_inputs(tmp_path):
    """The objective lever's ablation: the world gives the route hint, the learner reads none."""
    path = scenario(tmp_path)
    cfg = make_config(scenario=path, use_objective=False, **SMALL)
    env = make_env(cfg)
    try:
        assert "objective" in env.observation_space.spaces
        net = initial_network(NetworkSpec.of(cfg), env)
        assert not net.cfg.use_objective and "objective" not in net.encoders
    finally:
        env.close()
    bc = ImitationConfig(scenario=path, use_objective=False, use_audio=False)
    assert not student(bc).cfg.use_objective
    assert student(dataclasses.replace(bc, use_objective=True)).cfg.use_objective
    parser = build_parser()
    for command, module in (("train", train_command), ("imitate", imitate)):
        args = parser.parse_args([command, path, "--out", str(tmp_path / "o")])
        assert module.config_from_args(args).use_objective
        args = parser.parse_args([command, path, "--out", str(tmp_path / "o"),
                                  "--no-objective"])  # fmt: skip
        assert not module.config_from_args(args).use_objective


def test_one_layout_for_every_episode_where_the_scenario_draws_a_new_one_each():
    """The varied layouts lever's ablation: building-one-floor draws a layout per episode."""
    assert load_scenario("building-one-floor").regenerate_every == 1
    for regenerate_every in (0, 3):
        cfg = make_config(scenario="building-one-floor", regenerate_every=regenerate_every, **SMALL)
        env = make_env(cfg)
        assert env.scenario.regenerate_every == regenerate_every
        env.close()
        bc = ImitationConfig(scenario="building-one-floor", teacher="fsm-clearer",
                             regenerate_every=regenerate_every)  # fmt: skip
        env, _ = make_teacher_env(bc)
        assert env.scenario.regenerate_every == regenerate_every, "the demonstrations' layouts"
        env.close()
    args = build_parser().parse_args(["imitate", "--regenerate-every", "0", "--out", "o"])
    assert imitate.config_from_args(args).regenerate_every == 0
    args = build_parser().parse_args(["train", "building-one-floor"])
    assert train_command.config_from_args(args).regenerate_every is None
    with pytest.raises(ValueError, match="parameter 'regenerate_every' must be"):
        ImitationConfig(regenerate_every=-1)


def test_without_the_route_hint_the_network_reads_no_objective():
    """The arena, basic, the range: the key is there ("no room left" at every step), and a run's
    network leaves it out, as it carries nothing."""
    cfg = make_config(scenario="shooting-range", **SMALL)
    env = make_env(cfg)
    try:
        assert "objective" in env.observation_space.spaces
        assert not initial_network(NetworkSpec.of(cfg), env).cfg.use_objective
    finally:
        env.close()
