"""The MDSL-A memory-decision network (paper Tables 1-3, section 3): tensors in, tensors out.

Observations -> encoders (image, per-channel audio) -> a memory of the last K steps' codes ->
a decision network over memory, the current codes, the normalised game features (and, switched
on, the normalised objective: the route to the next room not yet cleared) -> one
policy head per action branch (or one over a categorical action set) and a value head.
It sees tensors only: nothing here imports the simulator (DESIGN.md section 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

# The shared contract's action branches (hpsp.platform.env.spaces.ACTION_SIZES) and feature count;
# repeated here as plain numbers so the network stays free of the platform.
DEFAULT_ACTION_SIZES = (3, 3, 3, 3, 4, 2, 3)
DEFAULT_ACTION_NAMES = ("move", "strafe", "turn", "look", "stance", "zoom", "weapon")
DEFAULT_FEATURES = 20
DEFAULT_OBJECTIVE = 5  # hpsp.platform.env.spaces.OBJECTIVE's elements


@dataclass(frozen=True)
class NetworkConfig:
    """Shape and switches of the network; the defaults are the paper's.

    Attributes:
        image_size: height and width of the square RGB input (Table 1: 84).
        audio_samples: N of the (2, N) audio input (2520 at 22050 Hz, frame skip 4).
        audio_decimation: samples averaged into one before the 1-D convolutions (section 3.1.2
            averages over 35).
        audio_channels: filters of the two 1-D convolution layers.
        audio_kernels, audio_strides: their kernel sizes and strides.
        memory_steps: K, past steps kept (Table 3: 5; the ablations use 0 and 3).
        memory_stride: keep every ``memory_stride``-th past step (1: the last K steps, as
            Algorithm 2; 9: about a second apart at frame skip 4, the prose's "five seconds").
        image_memory_units, audio_memory_units: the two memory networks' outputs.
        decision_units: the decision layer (FC 128).
        use_audio, use_features: ablation switches (off: that input is left out).
        feature_scales: the features' normalising scales (``features.FEATURE_SCALES``); None: 1.
        use_objective: the observation's ``objective`` vector joins the game features at the
            decision network's input (off: the paper's inputs only).
        n_objective: its size.
        objective_scales: its normalising scales (``spaces.OBJECTIVE_SCALES``); None: 1.
        action_sizes: one policy head per branch of the MultiDiscrete action.
        categorical_actions: > 0: one head over that many combinations instead.
    """

    image_size: int = 84
    audio_samples: int = 2520
    audio_decimation: int = 35
    audio_channels: tuple[int, int] = (16, 32)
    audio_kernels: tuple[int, int] = (5, 3)
    audio_strides: tuple[int, int] = (2, 1)
    memory_steps: int = 5
    memory_stride: int = 1
    image_memory_units: int = 256
    audio_memory_units: int = 64
    decision_units: int = 128
    use_audio: bool = True
    use_features: bool = True
    n_features: int = DEFAULT_FEATURES
    feature_scales: tuple[float, ...] | None = None
    use_objective: bool = False
    n_objective: int = DEFAULT_OBJECTIVE
    objective_scales: tuple[float, ...] | None = None
    action_sizes: tuple[int, ...] = DEFAULT_ACTION_SIZES
    categorical_actions: int = 0

    def __post_init__(self):
        def bad(name: str, what: str) -> None:
            raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")

        if not isinstance(self.image_size, int) or not 36 <= self.image_size <= 512:
            bad("image_size", "an integer in [36, 512] (the three convolutions need 36)")
        if not isinstance(self.memory_steps, int) or not 0 <= self.memory_steps <= 32:
            bad("memory_steps", "an integer in [0, 32]")
        if not isinstance(self.memory_stride, int) or not 1 <= self.memory_stride <= 64:
            bad("memory_stride", "an integer in [1, 64]")
        if not isinstance(self.audio_decimation, int) or self.audio_decimation < 1:
            bad("audio_decimation", "a positive integer")
        if self.audio_samples // self.audio_decimation < 1:
            bad("audio_decimation", f"at most audio_samples ({self.audio_samples})")
        if self.feature_scales is not None and len(self.feature_scales) != self.n_features:
            bad("feature_scales", f"{self.n_features} positive numbers")
        if self.feature_scales is not None and min(self.feature_scales) <= 0:
            bad("feature_scales", "positive numbers")
        if not isinstance(self.n_objective, int) or not 1 <= self.n_objective <= 64:
            bad("n_objective", "an integer in [1, 64]")
        if self.objective_scales is not None and (
            len(self.objective_scales) != self.n_objective or min(self.objective_scales) <= 0
        ):
            bad("objective_scales", f"{self.n_objective} positive numbers")
        if self.categorical_actions < 0 or (
            not self.categorical_actions and not all(n >= 2 for n in self.action_sizes)
        ):
            bad("action_sizes", "branch sizes of at least 2 (or categorical_actions > 0)")

    @property
    def memory_span(self) -> int:
        """Past steps the memory must hold to offer K of them ``memory_stride`` apart."""
        return self.memory_steps * self.memory_stride


def conv_out(size: int, kernel: int, stride: int) -> int:
    """Output length of an unpadded convolution."""
    return (size - kernel) // stride + 1


class ImageEncoder(nn.Module):
    """Table 1: 84x84x3 -> conv 32 8x8/4 -> 64 4x4/2 -> 64 3x3/1 -> FC 512, ReLU after each."""

    code_size = 512

    def __init__(self, image_size: int = 84):
        super().__init__()
        s = conv_out(conv_out(conv_out(image_size, 8, 4), 4, 2), 3, 1)
        self.conv = nn.Sequential(
            nn.Conv2d(3, 32, 8, 4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, 2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, 1),
            nn.ReLU(),
        )
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(64 * s * s, self.code_size), nn.ReLU())

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, 512)."""
        x = rgb.permute(0, 3, 1, 2).float() / 255.0
        return self.fc(self.conv(x))


class AudioEncoder(nn.Module):
    """Section 3.1.2: each channel averaged down, then two 1-D convolutions; the left and right
    codes (one encoder, the same weights for both ears) concatenated, left first."""

    def __init__(self, cfg: NetworkConfig):
        super().__init__()
        self.decimation = cfg.audio_decimation
        n = cfg.audio_samples // cfg.audio_decimation
        (c1, c2), (k1, k2), (s1, s2) = cfg.audio_channels, cfg.audio_kernels, cfg.audio_strides
        n1 = conv_out(n, k1, s1)
        n2 = conv_out(n1, k2, s2)
        if n2 < 1:
            raise ValueError(
                f"audio_decimation {cfg.audio_decimation} leaves {n} samples, too few for "
                f"kernels {cfg.audio_kernels} with strides {cfg.audio_strides}"
            )
        self.samples = n * cfg.audio_decimation
        self.conv = nn.Sequential(
            nn.Conv1d(1, c1, k1, s1), nn.ReLU(), nn.Conv1d(c1, c2, k2, s2), nn.ReLU()
        )
        self.code_size = 2 * c2 * n2

    def forward(self, audio: torch.Tensor) -> torch.Tensor:
        """(B, 2, N) float in [-1, 1] -> (B, code_size)."""
        b = audio.shape[0]
        x = audio[:, :, : self.samples].float()
        x = x.reshape(b * 2, 1, -1, self.decimation).mean(dim=3)  # the paper's averaging
        return self.conv(x).reshape(b, -1)


@dataclass
class Output:
    """What one forward pass gives: per-branch logits, the value, and the memory after it."""

    logits: list[torch.Tensor]  # one (B, n) tensor per head
    value: torch.Tensor  # (B,)
    memory: torch.Tensor  # (B, span, code) the past codes, newest last


class MemoryDecisionNetwork(nn.Module):
    """The whole MDSL-A network. ``initial_memory(batch)`` is an episode's empty memory (zeros,
    "padded until it fills"); ``forward(obs, memory)`` acts and returns the memory with this
    step's codes pushed in. The codes of past frames are kept, never recomputed."""

    def __init__(self, cfg: NetworkConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or NetworkConfig()
        self.image = ImageEncoder(cfg.image_size)
        self.audio = AudioEncoder(cfg) if cfg.use_audio else None
        self.image_code = self.image.code_size
        self.audio_code = self.audio.code_size if self.audio is not None else 0
        self.code_size = self.image_code + self.audio_code
        k = cfg.memory_steps
        self.image_memory = (
            nn.Sequential(nn.Linear(k * self.image_code, cfg.image_memory_units), nn.ReLU())
            if k
            else None
        )
        self.audio_memory = (
            nn.Sequential(nn.Linear(k * self.audio_code, cfg.audio_memory_units), nn.ReLU())
            if k and self.audio is not None
            else None
        )
        memory_units = (cfg.image_memory_units if k else 0) + (
            cfg.audio_memory_units if self.audio_memory is not None else 0
        )
        features = cfg.n_features if cfg.use_features else 0
        scales = cfg.feature_scales or (1.0,) * cfg.n_features
        self.register_buffer("feature_scales", torch.tensor(scales, dtype=torch.float32))
        objective = cfg.n_objective if cfg.use_objective else 0
        if cfg.use_objective:  # only then: checkpoints without the objective load unchanged
            scales = cfg.objective_scales or (1.0,) * cfg.n_objective
            self.register_buffer("objective_scales", torch.tensor(scales, dtype=torch.float32))
        self.decision = nn.Sequential(
            nn.Linear(memory_units + self.code_size + features + objective, cfg.decision_units),
            nn.ReLU(),
        )
        sizes = (cfg.categorical_actions,) if cfg.categorical_actions else cfg.action_sizes
        self.policy = nn.ModuleList(nn.Linear(cfg.decision_units, n) for n in sizes)
        self.value = nn.Linear(cfg.decision_units, 1)

    def initial_memory(self, batch: int = 1) -> torch.Tensor:
        return torch.zeros(batch, self.cfg.memory_span, self.code_size)

    def encode(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """This step's codes, (B, code_size): image, then audio."""
        codes = [self.image(obs["rgb"])]
        if self.audio is not None:
            codes.append(self.audio(obs["audio"]))
        return torch.cat(codes, dim=1)

    def forward(self, obs: dict[str, torch.Tensor], memory: torch.Tensor) -> Output:
        cfg = self.cfg
        code = self.encode(obs)
        parts = []
        if cfg.memory_steps:
            # The K kept steps, ``memory_stride`` apart, the newest first in time order.
            kept = memory[:, cfg.memory_stride - 1 :: cfg.memory_stride]
            image_past = kept[:, :, : self.image_code].flatten(1)
            parts.append(self.image_memory(image_past))
            if self.audio_memory is not None:
                parts.append(self.audio_memory(kept[:, :, self.image_code :].flatten(1)))
        parts.append(code)
        if cfg.use_features:
            parts.append(obs["features"].float() / self.feature_scales)
        if cfg.use_objective:
            if "objective" not in obs:
                raise ValueError(
                    "this network reads the objective (use_objective) but the observation has "
                    "no 'objective': the scenario needs [observation] objective = true"
                )
            parts.append(obs["objective"].float() / self.objective_scales)
        h = self.decision(torch.cat(parts, dim=1))
        new_memory = (
            torch.cat([memory[:, 1:], code.unsqueeze(1).detach()], dim=1)
            if cfg.memory_span
            else memory
        )
        return Output([head(h) for head in self.policy], self.value(h).squeeze(1), new_memory)


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def expected_image_parameters(image_size: int = 84) -> int:
    """Table 1's layers counted by hand: weights and biases of each."""
    s = conv_out(conv_out(conv_out(image_size, 8, 4), 4, 2), 3, 1)
    convs = (3 * 32 * 64 + 32) + (32 * 64 * 16 + 64) + (64 * 64 * 9 + 64)
    return convs + 64 * s * s * 512 + 512


__all__ = [
    "AudioEncoder",
    "ImageEncoder",
    "MemoryDecisionNetwork",
    "NetworkConfig",
    "Output",
    "conv_out",
    "expected_image_parameters",
    "parameter_count",
]
