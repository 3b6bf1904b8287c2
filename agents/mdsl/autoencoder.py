"""The encoders pretrained as autoencoders (paper Algorithm 1): decoders, losses, their files.

An ``Autoencoder`` holds an ``ImageEncoder`` and an ``AudioEncoder`` shaped by a
``NetworkConfig``, and a decoder mirroring each. The image decoder gives the picture back on the
scale the encoder reads it, (B, H, W, 3) in [0, 1] (``rgb / 255``). The audio decoder gives back
the *decimated* (B, 2, N / decimation) signal, not the raw (B, 2, N): the encoder's first step
averages each run of ``audio_decimation`` samples, a fixed step with no weights, so nothing it
averages away can come back from the code. A raw target would only add that lost part as a floor
under the loss (measured on random play in ``basic``: 59% of the signal's energy) and hide how
well the code keeps what the encoder does see.

The paper's audio front end has no bottleneck (2 x 32 x 32 = 2,048 numbers at the defaults,
wider than the 144 decimated samples it reads); the network's audio encoder ends in one of
``audio_code`` numbers (64 at the defaults), so the autoencoder learns a compression of what
the front end hears. The decoders start from the normalised codes the network reads.

The losses are mean squared errors (Algorithm 1 sums the squares; the mean differs by a constant
factor and reads the same whatever the batch and image size). The two encoders share no weight,
so the sum of the two losses trains each as if alone.

``save_encoders`` writes a file of tensors and plain values (``torch.load(weights_only=True)``
reads it); ``load_encoders`` copies its weights into a ``MemoryDecisionNetwork``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from hpsp.agents.mdsl.network import (
    AudioEncoder,
    ImageEncoder,
    MemoryDecisionNetwork,
    NetworkConfig,
    conv_out,
)
from hpsp.agents.mdsl.policy import atomic_torch_save, read_torch_file

ENCODERS_FORMAT = 2  # 2: the normalised codes and the audio bottleneck
# Told apart from a network checkpoint (policy.CHECKPOINT_FORMAT is a number too).
ENCODERS_KIND = "hpsp-encoders"
# The NetworkConfig fields that shape the encoders; a file fits a network when they agree.
ENCODER_FIELDS = (
    "image_size",
    "audio_samples",
    "audio_decimation",
    "audio_channels",
    "audio_kernels",
    "audio_strides",
    "image_code",
    "audio_code",
    "norm",
)


def _output_padding(size_in: int, size_out: int, kernel: int, stride: int) -> int:
    """What a transposed convolution must add to undo ``conv_out`` exactly (0 to stride - 1)."""
    return size_out - ((size_in - 1) * stride + kernel)


class ImageDecoder(nn.Module):
    """Table 1 backwards: 512 -> FC -> deconv 64 3x3/1 -> 32 4x4/2 -> 3 8x8/4, a sigmoid last."""

    def __init__(self, image_size: int = 84, code_size: int = 512):
        super().__init__()
        s1 = conv_out(image_size, 8, 4)
        s2 = conv_out(s1, 4, 2)
        s3 = conv_out(s2, 3, 1)
        self.fc = nn.Sequential(nn.Linear(code_size, 64 * s3 * s3), nn.ReLU())
        self.deconv = nn.Sequential(
            nn.Unflatten(1, (64, s3, s3)),
            nn.ConvTranspose2d(64, 64, 3, 1),
            nn.ReLU(),
            nn.ConvTranspose2d(64, 32, 4, 2, output_padding=_output_padding(s2, s1, 4, 2)),
            nn.ReLU(),
            nn.ConvTranspose2d(32, 3, 8, 4, output_padding=_output_padding(s1, image_size, 8, 4)),
            nn.Sigmoid(),
        )

    def forward(self, code: torch.Tensor) -> torch.Tensor:
        """(B, 512) -> (B, H, W, 3) in [0, 1]."""
        return self.deconv(self.fc(code)).permute(0, 2, 3, 1)


class AudioDecoder(nn.Module):
    """The bottleneck and the two 1-D convolutions backwards, one decoder for both ears as one
    encoder hears both; a tanh last, for the signal's [-1, 1]."""

    def __init__(self, cfg: NetworkConfig):
        super().__init__()
        n = cfg.audio_samples // cfg.audio_decimation
        (c1, c2), (k1, k2), (s1, s2) = cfg.audio_channels, cfg.audio_kernels, cfg.audio_strides
        n1 = conv_out(n, k1, s1)
        n2 = conv_out(n1, k2, s2)
        self.code_shape = (c2, n2)
        self.fc = nn.Sequential(nn.Linear(cfg.audio_code // 2, c2 * n2), nn.ReLU())
        self.deconv = nn.Sequential(
            nn.ConvTranspose1d(c2, c1, k2, s2, output_padding=_output_padding(n2, n1, k2, s2)),
            nn.ReLU(),
            nn.ConvTranspose1d(c1, 1, k1, s1, output_padding=_output_padding(n1, n, k1, s1)),
            nn.Tanh(),
        )

    def forward(self, code: torch.Tensor) -> torch.Tensor:
        """(B, code_size) -> (B, 2, N / decimation)."""
        b = code.shape[0]
        ears = self.fc(code.reshape(b * 2, -1))
        return self.deconv(ears.reshape(b * 2, *self.code_shape)).reshape(b, 2, -1)


def image_target(rgb: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> float in [0, 1]: the scale the image encoder reads."""
    return rgb.float() / 255.0


def decimated(encoder: AudioEncoder, audio: torch.Tensor) -> torch.Tensor:
    """(B, 2, N) -> (B, 2, N / decimation): the averaged signal the encoder's convolutions see."""
    b = audio.shape[0]
    x = audio[:, :, : encoder.samples].float()
    return x.reshape(b, 2, -1, encoder.decimation).mean(dim=3)


def undecimated(encoder: AudioEncoder, audio: torch.Tensor) -> torch.Tensor:
    """A decimated signal (B, 2, n) as raw input (B, 2, n * decimation) that averages back to it,
    so a collection can keep audio 35 times smaller and still feed the encoder."""
    return audio.repeat_interleave(encoder.decimation, dim=2)


@dataclass
class Reconstruction:
    """One forward pass of the autoencoder: each input given back on its target's scale."""

    rgb: torch.Tensor  # (B, H, W, 3) in [0, 1]
    audio: torch.Tensor  # (B, 2, N / decimation) in [-1, 1]


class Autoencoder(nn.Module):
    """The image and audio encoders of a ``NetworkConfig``, each with its mirroring decoder.

    The encoders are named ``image`` and ``audio``, as in ``MemoryDecisionNetwork``.
    """

    def __init__(self, cfg: NetworkConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or NetworkConfig()
        if cfg.image_encoder != "paper":  # the decoder mirrors Table 1's convolutions
            raise ValueError(f"image_encoder must be 'paper' for pretraining, got "
                             f"{cfg.image_encoder!r}")  # fmt: skip
        self.image = ImageEncoder.of(cfg)
        self.audio = AudioEncoder(cfg)
        self.image_decoder = ImageDecoder(cfg.image_size, cfg.image_code)
        self.audio_decoder = AudioDecoder(cfg)

    def forward(self, rgb: torch.Tensor, audio: torch.Tensor) -> Reconstruction:
        """(B, H, W, 3) uint8 and (B, 2, N) raw audio -> their reconstructions."""
        return Reconstruction(
            self.image_decoder(self.image(rgb)), self.audio_decoder(self.audio(audio))
        )

    def losses(self, rgb: torch.Tensor, audio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The image and audio mean squared errors of one batch, each against its target."""
        out = self(rgb, audio)
        image_mse = nn.functional.mse_loss(out.rgb, image_target(rgb))
        audio_mse = nn.functional.mse_loss(out.audio, decimated(self.audio, audio))
        return image_mse, audio_mse


def encoder_config(cfg: NetworkConfig) -> dict[str, Any]:
    """The fields of ``cfg`` that shape the encoders, as plain values."""
    values = dataclasses.asdict(cfg)
    return {name: values[name] for name in ENCODER_FIELDS}


def save_encoders(path: str | os.PathLike, autoencoder: Autoencoder, **extra: Any) -> Path:
    """Writes the encoders' shape and weights (and plain ``extra`` values) atomically: a
    temporary file beside ``path``, flushed to disk, then renamed into place."""
    payload = {
        "kind": ENCODERS_KIND,
        "format": ENCODERS_FORMAT,
        "encoders": encoder_config(autoencoder.cfg),
        "image": autoencoder.image.state_dict(),
        "audio": autoencoder.audio.state_dict(),
    } | extra
    return atomic_torch_save(path, payload)


def read_encoders(path: str | os.PathLike) -> dict[str, Any]:
    """The contents of an encoders file; ValueError naming the file when it cannot be read."""
    path = Path(path)
    payload = read_torch_file(path, "encoders file")
    if not isinstance(payload, dict) or (payload.get("kind"), payload.get("format")) != (
        ENCODERS_KIND,
        ENCODERS_FORMAT,
    ):
        raise ValueError(
            f"'{path}' is not an hpsp encoders file (format {ENCODERS_FORMAT}, written by "
            "hpsp pretrain)"
        )
    return payload


def encoder_modules(net: MemoryDecisionNetwork) -> list[nn.Module]:
    """The encoders ``net`` has: the image encoder, and the audio encoder unless it hears none."""
    return [net.image] if net.audio is None else [net.image, net.audio]


def freeze_encoders(net: MemoryDecisionNetwork) -> MemoryDecisionNetwork:
    """Sets ``requires_grad=False`` on ``net``'s encoder parameters, so backward gives them no
    gradient (None) and an optimiser step leaves them alone; the rest still learns."""
    for module in encoder_modules(net):
        for p in module.parameters():
            p.requires_grad_(False)
    return net


def load_encoders(
    net: MemoryDecisionNetwork, path: str | os.PathLike, freeze: bool = False
) -> MemoryDecisionNetwork:
    """Copies pretrained encoder weights (``hpsp pretrain``'s ``encoders.pt``) into ``net``.

    The image encoder always; the audio encoder when ``net`` has one (a ``use_audio=False``
    network takes the image encoder alone). With ``freeze``, ``freeze_encoders(net)`` after.

    In a trainer, once the global network is built and before its optimiser exists::

        net = MemoryDecisionNetwork(network_config(cfg, env))
        load_encoders(net, Path(cfg.encoders) / "encoders.pt", freeze=cfg.freeze_encoders)

    With ``freeze``, each A3C worker's local network needs ``freeze_encoders`` too: its weights
    come by ``pull`` (a state dict carries no ``requires_grad``), and a gradient it pushes into a
    frozen global parameter's ``.grad`` is stepped by torch's optimisers all the same.

    Raises:
        ValueError: the file is missing, unreadable or not an encoders file, or its encoders
            are shaped differently from ``net``'s config (the message names the field, the
            file's value and the network's). ``net`` is then left untouched.
    """
    path = Path(path)
    payload = read_encoders(path)
    saved = payload.get("encoders", {})
    for name, value in encoder_config(net.cfg).items():
        have = saved.get(name)
        have = tuple(have) if isinstance(have, list) else have
        if have != value:
            raise ValueError(
                f"encoders file '{path}' was pretrained with {name}={have!r}, the network has "
                f"{name}={value!r}: pretrain on the scenario the network is built for"
            )
    modules = encoder_modules(net)
    states = [payload.get("image"), payload.get("audio")][: len(modules)]
    for module, state in zip(modules, states, strict=True):  # all checked before any changes
        if not isinstance(state, dict) or set(state) != set(module.state_dict()):
            raise ValueError(f"encoders file '{path}' holds other weights than the encoders")
    for module, state in zip(modules, states, strict=True):
        module.load_state_dict(state)
    return freeze_encoders(net) if freeze else net


__all__ = [
    "ENCODERS_FORMAT",
    "ENCODERS_KIND",
    "ENCODER_FIELDS",
    "AudioDecoder",
    "Autoencoder",
    "ImageDecoder",
    "Reconstruction",
    "decimated",
    "encoder_config",
    "encoder_modules",
    "freeze_encoders",
    "image_target",
    "load_encoders",
    "read_encoders",
    "save_encoders",
    "undecimated",
]
