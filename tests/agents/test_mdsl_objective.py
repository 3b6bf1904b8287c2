"""The network's objective input: where it joins, its normalisation, and checkpoints before it."""

from pathlib import Path

import pytest
import torch

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.agents.mdsl.policy import load_network, save_weights
from hpsp.platform.env.spaces import OBJECTIVE_NAMES, OBJECTIVE_SCALES

MODELS = Path(__file__).resolve().parents[2] / "models"
SCALES = tuple(float(s) for s in OBJECTIVE_SCALES)
SMALL = {"memory_steps": 0, "use_audio": False}


def batch(objective: list[float], b: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        "rgb": torch.randint(0, 256, (b, 84, 84, 3), generator=g, dtype=torch.uint8),
        "features": torch.rand((b, 20), generator=g),
        "objective": torch.tensor([objective] * b, dtype=torch.float32),
    }


def test_the_objective_joins_the_game_features_at_the_decision_input():
    plain = MemoryDecisionNetwork(NetworkConfig(**SMALL))
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    n = len(OBJECTIVE_NAMES)
    assert net.decision[0].in_features == plain.decision[0].in_features + n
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
    unit.load_state_dict(scaled.state_dict() | {"objective_scales": torch.ones(len(SCALES))})
    route = [0.6, 0.8, 14.0, 1.0, 0.0]  # 14 m and a floor up
    normalised = [v / s for v, s in zip(route, SCALES, strict=True)]
    out = scaled(batch(route), scaled.initial_memory(1)).value
    assert torch.allclose(out, unit(batch(normalised), unit.initial_memory(1)).value)


def test_off_the_network_and_its_weights_are_as_before(tmp_path):
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL))
    assert "objective_scales" not in net.state_dict()
    old = load_network(MODELS / "arena-hunt.pt")  # saved before the objective existed
    assert "use_objective" not in torch.load(MODELS / "arena-hunt.pt", weights_only=True)["network"]
    assert old.cfg.use_objective is False and "objective_scales" not in old.state_dict()
    on = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True, objective_scales=SCALES))
    back = load_network(save_weights(tmp_path / "on.pt", on))
    assert back.cfg == on.cfg
    route = [0.0, 1.0, 3.0, 0.0, 0.0]
    assert torch.equal(
        back(batch(route), back.initial_memory(1)).value,
        on.eval()(batch(route), on.initial_memory(1)).value,
    )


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


def test_a_network_that_reads_the_objective_refuses_an_observation_without_it():
    net = MemoryDecisionNetwork(NetworkConfig(**SMALL, use_objective=True))
    obs = batch([0.0, 1.0, 3.0, 0.0, 0.0])
    del obs["objective"]
    with pytest.raises(ValueError, match=r"needs \[observation\] objective = true"):
        net(obs, net.initial_memory(1))
