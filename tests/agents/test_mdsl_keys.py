"""The network's key sets: the objective as one input among others, its normalisation, the rule
that joins networks, observations and weights of other key sets, and old checkpoints refused."""

import pytest
import torch

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig, load_matching
from hpsp.agents.mdsl.policy import load_network, save_weights
from hpsp.platform.env.spaces import OBJECTIVE_SCALES

SCALES = tuple(float(s) for s in OBJECTIVE_SCALES)
SMALL = {"memory_steps": 0, "use_audio": False}


def batch(objective: list[float], b: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        "rgb": torch.randint(0, 256, (b, 84, 84, 3), generator=g, dtype=torch.uint8),
        "features": torch.rand((b, 20), generator=g),
        "objective": torch.tensor([objective] * b, dtype=torch.float32),
    }


def test_the_objective_joins_the_decision_layer_as_a_block_of_its_own():
    plain = MemoryDecisionNetwork(NetworkConfig(**SMALL))
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    assert set(net.decision) == set(plain.decision) | {"objective"}
    assert net.cfg.keys == ("rgb", "features", "objective") and plain.cfg.keys == (
        "rgb",
        "features",
    )
    ahead, behind = [0.0, 1.0, 5.0, 0.0, 0.0], [0.0, -1.0, 5.0, 0.0, 0.0]
    a, b = net(batch(ahead), net.initial_memory(1)), net(batch(behind), net.initial_memory(1))
    assert not torch.equal(a.value, b.value), "the route changes what the network makes of it"
    # Without the objective the same observation acts the same, whatever its route.
    p, q = (
        plain(batch(ahead), plain.initial_memory(1)),
        plain(batch(behind), plain.initial_memory(1)),
    )
    assert torch.equal(p.value, q.value)


def test_the_objective_is_divided_by_its_scales():
    scaled = MemoryDecisionNetwork(
        NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES)
    )
    unit = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True))
    ones = {"encoders.objective.scales": torch.ones(len(SCALES))}
    unit.load_state_dict(scaled.state_dict() | ones)
    route = [0.6, 0.8, 14.0, 1.0, 0.0]  # 14 m and a floor up
    normalised = [v / s for v, s in zip(route, SCALES, strict=True)]
    out = scaled(batch(route), scaled.initial_memory(1)).value
    assert torch.allclose(out, unit(batch(normalised), unit.initial_memory(1)).value)


def test_a_key_the_observation_lacks_has_a_zero_code():
    """The rule for acting: the network with the objective, given no objective, acts as the
    same weights without the objective's encoder and block."""
    torch.manual_seed(1)
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    plain = MemoryDecisionNetwork(NetworkConfig(**SMALL))
    assert load_matching(plain, net.state_dict()) == []
    obs = batch([0.0, 1.0, 3.0, 0.0, 0.0])
    del obs["objective"]
    ours, theirs = net(obs, net.initial_memory(1)), plain(obs, plain.initial_memory(1))
    assert torch.equal(ours.value, theirs.value)
    assert all(torch.equal(a, b) for a, b in zip(ours.logits, theirs.logits, strict=True))


def test_weights_of_another_key_set_load_key_by_key_an_extra_input_fresh_without_a_say(tmp_path):
    torch.manual_seed(2)
    plain = MemoryDecisionNetwork(NetworkConfig(**SMALL))
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    fresh = {k: v.clone() for k, v in net.state_dict().items()}
    assert load_matching(net, plain.state_dict()) == ["decision.objective", "encoders.objective"]
    for name, value in net.state_dict().items():
        if name.startswith("decision.objective"):  # the new input's say starts at zero
            assert not value.any(), name
        else:
            assert torch.equal(value, plain.state_dict().get(name, fresh[name])), name
    route = [0.0, 1.0, 3.0, 0.0, 0.0]
    assert torch.equal(net(batch(route), net.initial_memory(1)).value,
                       plain(batch(route), plain.initial_memory(1)).value)  # fmt: skip
    with pytest.raises(ValueError, match=r"weight 'encoders.features.fc.0.weight' has shape"):
        load_matching(
            net, MemoryDecisionNetwork(NetworkConfig(**SMALL, features_code=8)).state_dict()
        )
    on = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    back = load_network(save_weights(tmp_path / "on.pt", on))
    assert back.cfg == on.cfg
    assert torch.equal(
        back(batch(route), back.initial_memory(1)).value,
        on.eval()(batch(route), on.initial_memory(1)).value,
    )


def test_a_checkpoint_of_the_network_before_balanced_inputs_is_refused_saying_what_changed(
    tmp_path,
):
    old = tmp_path / "old.pt"
    torch.save({"format": 1, "network": {}, "model": {}}, old)
    with pytest.raises(
        ValueError,
        match=r"checkpoint '.*old.pt' is of format 1, the network "
        r"before balanced inputs .* 64-wide audio bottleneck",
    ):
        load_network(old)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"n_objective": 0}, r"n_objective must be an integer in \[1, 64\], got 0"),
        ({"objective_scales": (1.0, 2.0)}, r"objective_scales must be 5 positive numbers"),
        ({"objective_scales": (1.0, 1.0, 0.0, 1.0, 1.0)}, "objective_scales must be 5 positive"),
    ],
)
def test_a_bad_objective_shape_is_refused_naming_it(given, message):
    with pytest.raises(ValueError, match=message):
        NetworkConfig(use_objective=True, **given)
