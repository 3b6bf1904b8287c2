"""The encoders as autoencoders (paper Algorithm 1): decoders that give each input back on its
encoder's scale, a file that puts the same encoders into a network, refusals, frozen encoders."""

import re

import pytest
import torch

from hpsp.agents.mdsl.autoencoder import (
    Autoencoder,
    decimated,
    load_encoders,
    save_encoders,
    undecimated,
)
from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.agents.mdsl.policy import save_weights


def inputs(cfg: NetworkConfig, b: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    n = cfg.image_size
    rgb = torch.randint(0, 256, (b, n, n, 3), generator=g, dtype=torch.uint8)
    audio = torch.rand((b, 2, cfg.audio_samples), generator=g) * 2 - 1
    return rgb, audio


def autoencoder(cfg: NetworkConfig, seed: int = 0) -> Autoencoder:
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return Autoencoder(cfg)


@pytest.mark.parametrize(
    "cfg",
    [NetworkConfig(), NetworkConfig(image_size=64), NetworkConfig(audio_samples=1000,
                                                                  audio_decimation=7)],
)  # fmt: skip
def test_the_decoders_give_back_the_image_and_the_decimated_audio_in_their_ranges(cfg):
    ae = autoencoder(cfg)
    rgb, audio = inputs(cfg)
    out = ae(rgb, audio)
    n = cfg.image_size
    assert out.rgb.shape == (3, n, n, 3)
    assert out.audio.shape == (3, 2, cfg.audio_samples // cfg.audio_decimation)
    assert out.rgb.min() >= 0.0 and out.rgb.max() <= 1.0
    assert out.audio.min() >= -1.0 and out.audio.max() <= 1.0
    image_mse, audio_mse = ae.losses(rgb, audio)
    assert image_mse.item() > 0 and audio_mse.item() > 0


def test_the_audio_target_is_what_the_encoders_convolutions_see():
    cfg = NetworkConfig()
    ae = autoencoder(cfg)
    _, audio = inputs(cfg)
    target = decimated(ae.audio, audio)
    assert target.shape == (3, 2, 72)
    through_convs = ae.audio.fc(ae.audio.conv(target.reshape(6, 1, -1))).reshape(3, -1)
    assert torch.equal(through_convs, ae.audio(audio))
    # A collection keeps the decimated signal; expanded back, the encoder hears the same.
    expanded = undecimated(ae.audio, target)
    assert expanded.shape == (3, 2, 2520)
    torch.testing.assert_close(decimated(ae.audio, expanded), target)
    torch.testing.assert_close(ae.audio(expanded), ae.audio(audio))


def test_a_saved_file_is_plain_tensors_and_gives_a_network_the_same_encoder_outputs(tmp_path):
    cfg = NetworkConfig()
    ae = autoencoder(cfg, seed=1)
    path = save_encoders(tmp_path / "encoders.pt", ae, frames=400, scenario="basic")
    payload = torch.load(path, weights_only=True)
    assert payload["frames"] == 400 and payload["encoders"]["image_size"] == 84
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file left behind"
    net = MemoryDecisionNetwork(NetworkConfig(memory_steps=3))
    rgb, audio = inputs(cfg)
    assert not torch.equal(net.image(rgb), ae.image(rgb)), "a fresh network encodes otherwise"
    assert load_encoders(net, path) is net
    assert torch.equal(net.image(rgb), ae.image(rgb))
    assert torch.equal(net.audio(audio), ae.audio(audio))
    # A network without audio input takes the image encoder alone.
    mute = load_encoders(MemoryDecisionNetwork(NetworkConfig(use_audio=False)), path)
    assert torch.equal(mute.image(rgb), ae.image(rgb))


@pytest.mark.parametrize(
    ("saved", "wanted", "field"),
    [
        (NetworkConfig(image_size=64), NetworkConfig(), "image_size=64"),
        (NetworkConfig(audio_decimation=20), NetworkConfig(), "audio_decimation=20"),
        (NetworkConfig(audio_channels=(8, 16)), NetworkConfig(), "audio_channels=(8, 16)"),
    ],
)
def test_a_file_of_other_encoder_shapes_is_refused_and_the_network_left_alone(
    tmp_path, saved, wanted, field
):
    path = save_encoders(tmp_path / "encoders.pt", autoencoder(saved))
    net = MemoryDecisionNetwork(wanted)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    with pytest.raises(ValueError, match=re.escape(f"pretrained with {field}")):
        load_encoders(net, path)
    assert all(torch.equal(v, before[k]) for k, v in net.state_dict().items())


def test_files_that_are_not_encoders_are_refused_naming_the_file(tmp_path):
    net = MemoryDecisionNetwork()
    checkpoint = save_weights(tmp_path / "latest.pt", net)
    with pytest.raises(ValueError, match=re.escape("latest.pt' is not an hpsp encoders file")):
        load_encoders(net, checkpoint)
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not torch")
    with pytest.raises(ValueError, match=re.escape("broken.pt' cannot be read")):
        load_encoders(net, broken)
    with pytest.raises(ValueError, match=re.escape("nowhere.pt' does not exist")):
        load_encoders(net, tmp_path / "nowhere.pt")


def test_frozen_encoders_stay_as_pretrained_through_an_optimiser_step_while_the_rest_learns(
    tmp_path,
):
    cfg = NetworkConfig()
    path = save_encoders(tmp_path / "encoders.pt", autoencoder(cfg, seed=2))
    net = load_encoders(MemoryDecisionNetwork(cfg), path, freeze=True)
    before = {k: v.clone() for k, v in net.named_parameters()}
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-2)
    rgb, audio = inputs(cfg)
    obs = {"rgb": rgb, "audio": audio, "features": torch.ones(3, cfg.n_features)}
    memory = torch.rand(net.initial_memory(3).shape)  # past codes, so the memory layers learn
    out = net(obs, memory)
    loss = out.value.square().mean() + sum(logits.square().mean() for logits in out.logits)
    loss.backward()
    optimizer.step()
    encoders = [k for k in before if k.startswith(("encoders.rgb.", "encoders.audio."))]
    rest = [k for k in before if k not in encoders]
    assert encoders and rest
    params = dict(net.named_parameters())
    assert all(torch.equal(params[k], before[k]) for k in encoders)
    assert all(not params[k].requires_grad and params[k].grad is None for k in encoders)
    changed = [k for k in rest if not torch.equal(params[k], before[k])]
    assert changed == rest
