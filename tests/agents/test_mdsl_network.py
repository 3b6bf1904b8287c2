"""The memory-decision network: layer shapes and parameter counts against the paper's tables,
memory that keeps the right past steps, ablation switches, and determinism."""

import pytest
import torch

from hpsp.agents.mdsl.network import (
    AudioEncoder,
    ImageEncoder,
    MemoryDecisionNetwork,
    NetworkConfig,
    expected_image_parameters,
    parameter_count,
)


def batch(b=2, seed=0, n=2520):
    g = torch.Generator().manual_seed(seed)
    return {
        "rgb": torch.randint(0, 256, (b, 84, 84, 3), generator=g, dtype=torch.uint8),
        "audio": torch.rand((b, 2, n), generator=g) * 2 - 1,
        "features": torch.rand((b, 20), generator=g) * 100,
    }


def test_the_image_encoder_follows_table_1():
    enc = ImageEncoder()
    x = batch()["rgb"].permute(0, 3, 1, 2).float()
    shapes = []
    for layer in enc.conv:
        x = layer(x)
        if isinstance(layer, torch.nn.Conv2d):
            shapes.append(tuple(x.shape[1:]))
    assert shapes == [(32, 20, 20), (64, 9, 9), (64, 7, 7)]
    assert enc(batch()["rgb"]).shape == (2, 512)
    assert parameter_count(enc) == expected_image_parameters() == 1_682_080 + 2 * 512  # + LayerNorm


def test_the_small_image_encoder_is_impalas_shallow_network_with_the_same_code():
    enc = ImageEncoder(arch="small")
    x = batch()["rgb"].permute(0, 3, 1, 2).float()
    shapes = [tuple((x := layer(x)).shape[1:]) for layer in enc.conv
              if isinstance(layer, torch.nn.Conv2d)]  # fmt: skip
    assert shapes == [(16, 20, 20), (32, 9, 9)]
    assert enc(batch()["rgb"]).shape == (2, 512)
    by_hand = (3 * 16 * 64 + 16) + (16 * 32 * 16 + 32) + 32 * 9 * 9 * 512 + 512 + 2 * 512
    assert parameter_count(enc) == by_hand

    # The work of a frame, multiply-adds of the convolutions and the FC: a third of the paper's.
    def work(arch):
        e, x, macs = ImageEncoder(arch=arch), batch(1)["rgb"].permute(0, 3, 1, 2).float(), 0
        for layer in e.conv:
            y = layer(x)
            if isinstance(layer, torch.nn.Conv2d):
                macs += y.numel() * layer.weight[0].numel()
            x = y
        return macs + x.numel() * 512

    assert 0.3 < work("small") / work("paper") < 0.4


def test_a_network_of_the_small_encoder_acts_and_its_checkpoint_config_says_so():
    cfg = NetworkConfig(image_encoder="small")
    net = MemoryDecisionNetwork(cfg)
    out = net(batch(), net.initial_memory(2))
    assert [x.shape for x in out.logits] == [(2, n) for n in cfg.action_sizes]
    assert len(net.state_dict()) < len(MemoryDecisionNetwork().state_dict())  # one conv fewer
    with pytest.raises(ValueError, match="image_encoder must be one of"):
        NetworkConfig(image_encoder="huge")


def test_the_audio_encoder_averages_each_channel_down_and_keeps_left_before_right():
    cfg = NetworkConfig()
    enc = AudioEncoder(cfg)
    audio = torch.zeros(1, 2, 2520)
    audio[0, 0] = 0.5  # sound in the left ear only
    code = enc(audio)
    half = enc.code_size // 2
    silent = enc(torch.zeros(1, 2, 2520))
    assert code.shape == (1, enc.code_size)
    assert not torch.equal(code[0, :half], silent[0, :half]), "the left code hears it"
    assert torch.equal(code[0, half:], silent[0, half:]), "the right one does not"
    # Averaging blocks of samples to one: a tone that averages out over each block is silence.
    pairs = AudioEncoder(NetworkConfig(audio_decimation=2))
    alternating = torch.tensor([1.0, -1.0] * 1260).repeat(1, 2, 1)
    assert torch.equal(pairs(alternating), pairs(torch.zeros(1, 2, 2520)))


def test_the_whole_network_gives_a_head_per_branch_and_a_value():
    net = MemoryDecisionNetwork()
    out = net(batch(), net.initial_memory(2))
    assert [tuple(t.shape) for t in out.logits] == [(2, n) for n in (3, 3, 3, 3, 4, 2, 3)]
    assert out.value.shape == (2,) and out.memory.shape == (2, 5, net.code_size)
    cat = MemoryDecisionNetwork(NetworkConfig(categorical_actions=23))
    assert [tuple(t.shape) for t in cat(batch(), cat.initial_memory(2)).logits] == [(2, 23)]


def test_a_masked_output_is_never_picked_and_adds_no_entropy():
    mask = (True, False) * 11 + (True,)
    net = MemoryDecisionNetwork(NetworkConfig(categorical_actions=23, action_mask=mask))
    probs = net(batch(), net.initial_memory(2)).logits[0].softmax(-1)
    assert (probs[:, 1::2] == 0).all() and torch.allclose(probs.sum(-1), torch.ones(2))
    logp = net(batch(), net.initial_memory(2)).logits[0].log_softmax(-1)
    entropy = -(logp.exp() * logp).sum(-1)
    assert torch.isfinite(entropy).all() and (entropy <= torch.log(torch.tensor(12.0)) + 1e-5).all()
    assert "masked_out" not in net.state_dict(), "the config rebuilds it"


def test_memory_keeps_the_last_k_steps_or_every_strideth_and_starts_empty():
    net = MemoryDecisionNetwork(NetworkConfig(memory_steps=3, memory_stride=2))
    memory = net.initial_memory(1)
    assert memory.shape == (1, 6, net.code_size) and not memory.any()
    codes = []
    for t in range(7):
        obs = batch(1, seed=t)
        code = net.encode(obs)
        codes.append(torch.cat([code["rgb"], code["audio"]], dim=1))  # the remembered keys
        memory = net(obs, memory).memory
    assert torch.equal(memory[0, -1], codes[-1][0]), "the newest code is the last step's"
    assert torch.equal(memory[0, 1::2], torch.cat(codes[2::2]))  # steps 2, 4, 6 are kept
    assert net.code_size == 512 + 64, "a remembered step keeps the small codes"
    none = MemoryDecisionNetwork(NetworkConfig(memory_steps=0))
    assert not none.memories and none(batch(), none.initial_memory(2)).value.shape == (2,)


def test_ablations_leave_their_input_out():
    obs = batch()
    deaf = MemoryDecisionNetwork(NetworkConfig(use_audio=False))
    out = deaf(obs, deaf.initial_memory(2))
    louder = dict(obs, audio=torch.ones_like(obs["audio"]))
    assert torch.equal(deaf(louder, deaf.initial_memory(2)).value, out.value)
    blind_to_features = MemoryDecisionNetwork(NetworkConfig(use_features=False))
    a = blind_to_features(obs, blind_to_features.initial_memory(2)).value
    b = blind_to_features(
        dict(obs, features=obs["features"] * 3), blind_to_features.initial_memory(2)
    ).value
    assert torch.equal(a, b)
    full = MemoryDecisionNetwork()
    # Shifted, not scaled: the features' code ends in a LayerNorm after a bias-free (zero-bias)
    # layer, which a scaled input leaves as it was up to its epsilon (equal at times).
    assert not torch.equal(
        full(obs, full.initial_memory(2)).value,
        full(dict(obs, features=obs["features"] + 5.0), full.initial_memory(2)).value,
    )


def test_the_same_observations_in_the_same_order_give_the_same_distributions():
    torch.manual_seed(0)
    net = MemoryDecisionNetwork()
    runs = []
    for _ in range(2):
        memory, probs = net.initial_memory(1), []
        for t in range(6):
            out = net(batch(1, seed=t), memory)
            memory = out.memory
            probs.append(torch.cat([head.softmax(-1) for head in out.logits], dim=1))
        runs.append(torch.cat(probs))
    assert torch.equal(runs[0], runs[1])
    memory = net.initial_memory(1)
    for t in (1, 0, 2, 3, 4):  # the same frames in another order: another memory, other odds
        memory = net(batch(1, seed=t), memory).memory
    other = torch.cat([head.softmax(-1) for head in net(batch(1, seed=5), memory).logits], dim=1)
    assert not torch.equal(other[0], runs[0][-1])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"memory_steps": -1}, "memory_steps must be an integer in"),
        ({"memory_stride": 0}, "memory_stride must be an integer in"),
        ({"audio_decimation": 5000}, "audio_decimation must be at most"),
        ({"feature_scales": (1.0,)}, "feature_scales must be 20 positive numbers"),
        ({"image_size": 20}, "image_size must be an integer in"),
        ({"categorical_actions": 3, "action_mask": (True,)}, "action_mask must be 3 booleans"),
        ({"categorical_actions": 2, "action_mask": (False, False)}, "at least one true"),
    ],
)
def test_a_bad_config_is_refused_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NetworkConfig(**kwargs)
