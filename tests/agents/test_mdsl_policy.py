"""Learned policies from checkpoints in any slot: one shared pass, own memories, clear errors."""

import os
import stat

import pytest
import torch

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.agents.mdsl.policy import load_network, save_weights
from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names

IDLE = action_from_names()
QUIET = {"audio": False, "render": False}


@pytest.fixture
def checkpoint(tmp_path):
    """PyTorch's initialisation: decided logits, and a dark, silent frame has a code too."""
    torch.manual_seed(0)
    path = tmp_path / "net.pt"
    net = MemoryDecisionNetwork(NetworkConfig(memory_steps=3, init="torch"))
    save_weights(path, net, frames=123)
    return path


def test_a_checkpoint_is_plain_tensors_and_loads_back_the_same_network(checkpoint):
    payload = torch.load(checkpoint, weights_only=True)
    assert payload["frames"] == 123 and payload["network"]["memory_steps"] == 3
    net = load_network(checkpoint)
    assert net.cfg.memory_steps == 3 and not net.training
    for k, v in net.state_dict().items():
        assert torch.equal(v, payload["model"][k])


def test_a_checkpoint_gets_the_mode_a_plain_file_would(checkpoint):
    """Written through a temporary file (0600), renamed: others on the machine can still read it."""
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(checkpoint.stat().st_mode) == 0o666 & ~umask
    assert list(checkpoint.parent.iterdir()) == [checkpoint]  # no temporary file left


def test_ckpt_slots_share_one_network_pass_and_keep_their_own_memory(checkpoint):
    s = load_scenario("arena-deathmatch", policies={"red": f"ckpt:{checkpoint}"}, **QUIET)
    m = Match(s)
    red = [m.policies[f"red_{k}"] for k in range(4)]
    assert len({id(p.batch) for p in red}) == 1, "one actor for the four slots"
    calls = []
    act_batch = red[0].batch.act_batch
    red[0].batch.act_batch = lambda requests: calls.append(len(requests)) or act_batch(requests)
    m.reset(seed=0)
    for _ in range(4):
        m.step({"blue_0": IDLE})
    assert calls == [4, 4, 4, 4]
    assert all(p.memory.abs().sum() > 0 for p in red), "each remembers what it saw"
    m.combat.kill(m.sim, m.index["red_1"])
    m.step({"blue_0": IDLE})
    assert not red[1].memory.any(), "a death clears the memory"
    assert red[0].memory.any()
    m.reset(seed=1)
    assert not any(p.memory.any() for p in red), "so does a new episode"


def test_greedy_play_repeats_itself_and_sampling_follows_the_seed(checkpoint):
    def actions(spec, seed):
        m = Match(load_scenario("arena-deathmatch", policies={"red_0": spec}, **QUIET))
        m.reset(seed=seed)
        out = []
        for _ in range(5):
            obs = m.observation("red_0")
            out.append(m.policies["red_0"].act(obs).tolist())
            m.step({"blue_0": IDLE})
        return out

    assert actions(f"ckpt:{checkpoint}", 0) == actions(f"ckpt:{checkpoint}", 0)
    assert actions(f"ckpt:{checkpoint}?sample", 3) == actions(f"ckpt:{checkpoint}?sample", 3)
    assert all(0 <= a < n for row in actions(f"ckpt:{checkpoint}?sample", 4)
               for a, n in zip(row, (3, 3, 3, 3, 4, 2, 3), strict=True))  # fmt: skip


@pytest.mark.slow
def test_a_temperature_sharpens_or_flattens_the_sampled_policy(checkpoint):
    """Drawn at T = 0.01 the actions are the greedy ones; at T = 1 as ``?sample``; at a high T
    the draws spread over each branch's actions."""
    from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor, load_network, temperature_of

    assert [temperature_of(m) for m in ("greedy", "sample", "sample=0.5")] == [0.0, 1.0, 0.5]
    net = load_network(checkpoint)
    with torch.no_grad():  # logits decided enough that T = 0.01 is as greedy
        for head in net.policy:
            head.weight *= 100.0
    m = Match(load_scenario("arena-deathmatch", **QUIET))
    m.reset(seed=0)
    obs = m.observation("red_0")

    def draws(mode, n=40):  # n steps on the same observation, from the same draw seed
        policy = MemoryPolicy(NetworkActor(net, mode))
        policy.reset(seed=5)
        return torch.tensor([policy.act(obs).tolist() for _ in range(n)])

    greedy, cold, one = (draws(m) for m in ("greedy", "sample=0.01", "sample"))
    assert torch.equal(greedy, cold)
    assert torch.equal(one, draws("sample=1.0"))
    assert not torch.equal(one, greedy)
    spread = [len(set(draws("sample=100")[:, b].tolist())) for b in range(7)]
    assert spread == [3, 3, 3, 3, 4, 2, 3], spread


def test_bad_checkpoints_are_refused_naming_the_file(tmp_path, checkpoint):
    broken = tmp_path / "broken.pt"
    broken.write_bytes(checkpoint.read_bytes()[:100])
    cases = [
        ("ckpt", "needs a checkpoint"),
        (f"ckpt:{tmp_path / 'missing.pt'}", "missing.pt' does not exist"),
        (f"ckpt:{broken}", "broken.pt' cannot be read"),
        (f"ckpt:{checkpoint}?often", "ckpt mode must be 'greedy', 'sample' or 'sample=T'"),
        (f"ckpt:{checkpoint}?sample=0", "got 'sample=0'"),
        (f"ckpt:{checkpoint}?sample=-1", "got 'sample=-1'"),
        (f"ckpt:{checkpoint}?sample=hot", "got 'sample=hot'"),
        (f"ckpt:{checkpoint}?greedy=2", "got 'greedy=2'"),
    ]
    for spec, message in cases:
        with pytest.raises(ValueError, match=message):
            Match(load_scenario("arena-deathmatch", policies={"red_0": spec}, **QUIET))


@pytest.mark.slow
def test_held_noise_draws_from_each_steps_policy_and_changes_only_every_k_steps(checkpoint):
    """On one observation the policy is the same every step: with the noise held 5 steps the
    action changes only at steps 5, 10, ..., and over many draws each branch's actions still
    come in the policy's proportions; a death starts a new stretch."""
    from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor, load_network, mode_of

    assert mode_of("sample&hold=5")[:2] == (1.0, 5) and mode_of("sample=0.5")[:2] == (0.5, 1)
    net = load_network(checkpoint)
    m = Match(load_scenario("arena-deathmatch", **QUIET))
    m.reset(seed=0)
    obs = m.observation("red_0")
    policy = MemoryPolicy(NetworkActor(net, "sample=3&hold=5"))  # hot: every branch spreads

    def act():
        policy.memory = net.initial_memory(1)  # the same policy every step
        return policy.act(obs).tolist()

    def play(steps):
        policy.reset(seed=7)
        return torch.tensor([act() for _ in range(steps)])

    rows = play(2000)
    changes = {t for t in range(1, len(rows)) if not torch.equal(rows[t], rows[t - 1])}
    assert changes and all(t % 5 == 0 for t in changes), sorted(changes)[:10]
    assert torch.equal(rows[:100], play(100)), "the draws follow the seed"
    with torch.no_grad():
        logits = net({k: torch.as_tensor(v)[None] for k, v in obs.items()
                      if k in ("rgb", "audio", "features", "objective")},
                     net.initial_memory(1)).logits  # fmt: skip
    held = rows[::5]  # one draw per held stretch: 400 independent draws
    for b, branch in enumerate(logits):
        expected = (branch[0] / 3).softmax(0)
        shares = torch.bincount(held[:, b], minlength=len(expected)) / len(held)
        assert (shares - expected).abs().max() < 0.07, (b, shares, expected)
    policy.reset(seed=7)
    first = [act() for _ in range(2)]
    policy.forget()  # a death: the stretch after it starts with new noise
    after = torch.tensor(first + [act() for _ in range(300)])
    changes = {t for t in range(1, len(after)) if not torch.equal(after[t], after[t - 1])}
    assert changes and all((t - 2) % 5 == 0 for t in changes), sorted(changes)[:10]


@pytest.mark.slow
def test_a_hold_on_some_branches_draws_the_others_afresh_every_step(checkpoint):
    """``&branches=move,turn``: those branches change only every K steps, the others also in
    between; naming every branch is the plain hold, draw for draw."""
    from hpsp.agents.mdsl.network import DEFAULT_ACTION_NAMES, DEFAULT_ACTION_SIZES
    from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor, load_network, mode_of
    from hpsp.platform.env.spaces import ACTION_NAMES, ACTION_SIZES

    assert (DEFAULT_ACTION_NAMES, DEFAULT_ACTION_SIZES) == (ACTION_NAMES, ACTION_SIZES)
    assert mode_of("sample&hold=5&branches=turn,move") == (1.0, 5, (0, 2))
    net = load_network(checkpoint)
    m = Match(load_scenario("arena-deathmatch", **QUIET))
    m.reset(seed=0)
    obs = m.observation("red_0")

    def play(mode, steps=600):
        policy = MemoryPolicy(NetworkActor(net, mode))
        policy.reset(seed=7)
        rows = []
        for _ in range(steps):
            policy.memory = net.initial_memory(1)  # the same policy every step
            rows.append(policy.act(obs).tolist())
        return torch.tensor(rows)

    rows = play("sample=3&hold=5&branches=move,turn")
    for b in range(rows.shape[1]):
        changes = {t for t in range(1, len(rows)) if rows[t, b] != rows[t - 1, b]}
        assert changes, b
        off_beat = any(t % 5 for t in changes)
        assert off_beat == (b not in (0, 2)), (b, sorted(changes)[:10])
    every = ",".join(reversed(DEFAULT_ACTION_NAMES))
    assert torch.equal(play(f"sample=3&hold=5&branches={every}"), play("sample=3&hold=5"))


def test_a_hold_is_refused_unless_it_follows_a_sampling_mode(checkpoint):
    from hpsp.agents.mdsl.policy import mode_of

    for mode in ("greedy&hold=4", "sample&hold=0", "sample&hold=2.5", "sample&wait=4",
                 "sample&hold=100001", "sample&branches=move"):  # fmt: skip
        with pytest.raises(ValueError, match=f"got '{mode}'"):
            mode_of(mode)
    for mode in ("sample&hold=4&branches=aim", "sample&hold=4&branches=move,move",
                 "sample&hold=4&branches=", "sample&hold=4&on=move",
                 "sample&hold=4&branches=move&hold=2"):  # fmt: skip
        with pytest.raises(ValueError, match=f"'&branches=' follows '&hold=K'.*got '{mode}'"):
            mode_of(mode)
    s = load_scenario("arena-deathmatch", policies={"red_0": f"ckpt:{checkpoint}?sample&hold=0"},
                      **QUIET)  # fmt: skip
    with pytest.raises(ValueError, match="'&hold=K' follows a sampling mode"):
        Match(s)


def test_a_categorical_head_plays_the_papers_combinations_in_the_multidiscrete_space(tmp_path):
    from hpsp.agents.mdsl.policy import NetworkActor, action_table
    from hpsp.platform.env.spaces import DEFAULT_COMBOS, combo_table

    torch.manual_seed(0)
    combos = tuple(map(tuple, combo_table().tolist()))
    cfg = NetworkConfig(memory_steps=3, categorical_actions=len(DEFAULT_COMBOS), combos=combos,
                        init="torch")  # fmt: skip
    table = action_table(cfg)
    assert table.shape == (len(DEFAULT_COMBOS), 7)
    assert (table[DEFAULT_COMBOS.index({"turn": "left", "weapon": "attack"})]
            == action_from_names(turn="left", weapon="attack")).all()  # fmt: skip
    net = MemoryDecisionNetwork(cfg)
    with torch.no_grad():  # every state picks combination 11 (turn left and fire)
        net.policy[0].bias.fill_(-1e3)
        net.policy[0].bias[11] = 1e3
    path = tmp_path / "combos.pt"
    save_weights(path, net)
    m = Match(load_scenario("arena-deathmatch", policies={"red_0": f"ckpt:{path}?sample"},
                            **QUIET))  # fmt: skip
    m.reset(seed=0)
    obs = m.observation("red_0")
    assert (m.policies["red_0"].act(obs) == table[11]).all()
    assert (NetworkActor(net).act_batch([(m.policies["red_0"], obs)])[0] == table[11]).all()
    assert load_network(path).cfg.combos == combos, "the checkpoint carries its table"
    with pytest.raises(ValueError, match="categorical head of 5 actions and no combinations"):
        action_table(NetworkConfig(categorical_actions=5))
    with pytest.raises(ValueError, match="combos must be 2 rows"):
        NetworkConfig(categorical_actions=2, combos=((0,) * 7,))
