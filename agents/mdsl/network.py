"""The MDSL-A memory-decision network (paper Tables 1-3, section 3): tensors in, tensors out.

Observations -> one encoder per observation key (``ENCODERS``: the image, the stereo audio, the
game features, the objective) -> a memory of the last K steps' image and audio codes -> a
decision network over the memory, the current codes and the features -> one policy head per
action branch (or one over a categorical action set) and a value head. It sees tensors only:
nothing here imports the simulator (DESIGN.md section 1).

**Balanced inputs.** Every encoder ends in a code of its own width (``image_code``,
``audio_code``, ``features_code``, ``objective_code``) through a normalisation (LayerNorm, then
ReLU): whatever the input's scale, each element of every code is of order one, so an input's
say at the decision layer is set by its code's width, not by its loudness. The paper's audio
front end (two 1-D convolutions, 2,048 numbers at the defaults) ends in a bottleneck of
``audio_code`` numbers; the image keeps Table 1's 512. Weights are initialised orthogonally, as
cleanrl's and Sample Factory's actor-critics are: gain sqrt(2) in the trunk, 0.01 on the policy
heads (a near-uniform first policy), 1 on the value head; biases zero.

**Key sets.** A network reads exactly the keys of ``cfg.keys`` (``rgb``, then ``audio``,
``features`` and ``objective`` as switched on). The decision layer is a sum of one linear block
per input (``decision.<part>``: the same as one linear layer over their concatenation), so one
rule joins a network and observations or weights of another key set: **an input the
observation lacks has a zero code** (it adds nothing at the decision layer), and **a checkpoint's
weights load into a network of another key set key by key** (``load_matching``): the encoders and
blocks both have are taken, an extra encoder of the new network starts fresh with its decision
block at zero (the loaded policy acts as it did until training gives the input a say), one it
lacks is left out. Nothing is widened by hand. Every world's observation has the same keys (the
objective included: "no room left" without the route hint); the trainer builds a network that
reads them all but those a run switches off, and the objective only where the route hint is on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

# The shared contract's action branches (hpsp.platform.env.spaces.ACTION_SIZES) and feature count;
# repeated here as plain numbers so the network stays free of the platform.
DEFAULT_ACTION_SIZES = (3, 3, 3, 3, 4, 2, 3)
DEFAULT_ACTION_NAMES = ("move", "strafe", "turn", "look", "stance", "zoom", "weapon")
DEFAULT_FEATURES = 20
DEFAULT_OBJECTIVE = 5  # hpsp.platform.env.spaces.OBJECTIVE's elements
NORMS = ("layer", "none")
INITS = ("orthogonal", "torch")
# The image encoder's convolutions, (filters, kernel, stride) each: "paper" MDSL-A Table 1's
# (Mnih et al.'s DQN), "small" IMPALA's shallow network (Espeholt et al., 2018), a third of the
# paper's multiply-adds, for more frames a CPU-hour. Both end in the FC to ``image_code``.
IMAGE_ENCODERS = {
    "paper": ((32, 8, 4), (64, 4, 2), (64, 3, 1)),
    "small": ((16, 8, 4), (32, 4, 2)),
}
REMEMBERED = ("rgb", "audio")  # the keys whose codes the memory keeps (paper section 3.1.3)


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
        image_code: the image encoder's code (Table 1: 512).
        image_encoder: its convolutions, a key of ``IMAGE_ENCODERS`` ("paper": Table 1's).
        audio_code: the audio encoder's bottleneck, both ears (half each, left first); the paper
            gives no width: 64, the size of its audio memory layer.
        features_code, objective_code: the codes of the game features and the objective.
        norm: "layer" (each code through a LayerNorm before its ReLU) or "none" (the codes as
            the layers give them).
        init: "orthogonal" (trunk gain sqrt(2), policy heads 0.01, value 1, biases 0) or
            "torch" (PyTorch's default initialisation).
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
        combos: for that head, the MultiDiscrete action each output stands for (one row of
            branch values each): the checkpoint carries its own action table.
        action_mask: which of the heads' outputs (concatenated, head by head) may be picked,
            the scenario's available actions; the others get a logit of -1e9 (probability 0).
            Empty: every one.
    """

    image_size: int = 84
    audio_samples: int = 2520
    audio_decimation: int = 35
    audio_channels: tuple[int, int] = (16, 32)
    audio_kernels: tuple[int, int] = (5, 3)
    audio_strides: tuple[int, int] = (2, 1)
    memory_steps: int = 5
    memory_stride: int = 1
    image_code: int = 512
    image_encoder: str = "paper"
    audio_code: int = 64
    features_code: int = 64
    objective_code: int = 32
    norm: str = "layer"
    init: str = "orthogonal"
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
    combos: tuple[tuple[int, ...], ...] = ()
    action_mask: tuple[bool, ...] = ()

    @property
    def head_sizes(self) -> tuple[int, ...]:
        return (self.categorical_actions,) if self.categorical_actions else self.action_sizes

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
        for name in ("image_code", "audio_code", "features_code", "objective_code"):
            if not isinstance(getattr(self, name), int) or not 2 <= getattr(self, name) <= 4096:
                bad(name, "an integer in [2, 4096]")
        if self.audio_code % 2:
            bad("audio_code", "even (half for each ear)")
        if self.image_encoder not in IMAGE_ENCODERS:
            bad("image_encoder", f"one of {tuple(IMAGE_ENCODERS)}")
        if self.norm not in NORMS:
            bad("norm", f"one of {NORMS}")
        if self.init not in INITS:
            bad("init", f"one of {INITS}")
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
        if self.combos and (
            len(self.combos) != self.categorical_actions
            or any(len(c) != len(self.action_sizes) or not all(0 <= v < n for v, n in
                   zip(c, self.action_sizes, strict=True)) for c in self.combos)
        ):  # fmt: skip
            bad("combos", f"{self.categorical_actions} rows of values of branches "
                f"{self.action_sizes}")  # fmt: skip
        if self.action_mask:
            sizes = self.head_sizes
            starts = [sum(sizes[:b]) for b in range(len(sizes))]
            if len(self.action_mask) != sum(sizes) or not all(
                any(self.action_mask[s : s + n]) for s, n in zip(starts, sizes, strict=True)
            ):
                bad("action_mask", f"{sum(sizes)} booleans, at least one true in each head")

    @property
    def keys(self) -> tuple[str, ...]:
        """The observation keys the network reads, in the order their codes join."""
        switched = (("audio", self.use_audio), ("features", self.use_features),
                    ("objective", self.use_objective))  # fmt: skip
        return ("rgb", *tuple(key for key, on in switched if on))

    @property
    def memory_span(self) -> int:
        """Past steps the memory must hold to offer K of them ``memory_stride`` apart."""
        return self.memory_steps * self.memory_stride


def conv_out(size: int, kernel: int, stride: int) -> int:
    """Output length of an unpadded convolution."""
    return (size - kernel) // stride + 1


def code_layer(n_in: int, n_out: int, norm: str) -> nn.Sequential:
    """A linear layer to a code of ``n_out``, through a LayerNorm (``norm`` "layer"), then ReLU."""
    layers = [nn.Linear(n_in, n_out)]
    if norm == "layer":
        layers.append(nn.LayerNorm(n_out))
    return nn.Sequential(*layers, nn.ReLU())


class ImageEncoder(nn.Module):
    """Table 1 (``arch`` "paper"): 84x84x3 -> conv 32 8x8/4 -> 64 4x4/2 -> 64 3x3/1 -> FC 512
    (normalised), ReLU after each; "small": IMPALA's conv 16 8x8/4 -> 32 4x4/2, then the same
    FC (``IMAGE_ENCODERS``)."""

    def __init__(self, image_size: int = 84, code_size: int = 512, norm: str = "layer",
                 arch: str = "paper"):  # fmt: skip
        super().__init__()
        self.code_size = code_size
        layers, channels, s = [], 3, image_size
        for filters, kernel, stride in IMAGE_ENCODERS[arch]:
            layers += [nn.Conv2d(channels, filters, kernel, stride), nn.ReLU()]
            channels, s = filters, conv_out(s, kernel, stride)
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Sequential(nn.Flatten(), *code_layer(channels * s * s, code_size, norm))

    @classmethod
    def of(cls, cfg: NetworkConfig) -> ImageEncoder:
        return cls(cfg.image_size, cfg.image_code, cfg.norm, cfg.image_encoder)

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, code_size)."""
        x = rgb.permute(0, 3, 1, 2).float() / 255.0
        return self.fc(self.conv(x))


class AudioEncoder(nn.Module):
    """Section 3.1.2: each channel averaged down, then two 1-D convolutions (the paper's front
    end), then a bottleneck to ``audio_code / 2`` numbers an ear (normalised); one encoder, the
    same weights for both ears, the left and right codes concatenated, left first."""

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
        self.front_size = c2 * n2  # an ear's code before the bottleneck
        self.fc = nn.Sequential(nn.Flatten(), *code_layer(self.front_size, cfg.audio_code // 2,
                                                          cfg.norm))  # fmt: skip
        self.code_size = cfg.audio_code

    def front(self, audio: torch.Tensor) -> torch.Tensor:
        """(B, 2, N) -> (B * 2, c2, n2): the paper's front end, each ear a row, left first."""
        b = audio.shape[0]
        x = audio[:, :, : self.samples].float()
        x = x.reshape(b * 2, 1, -1, self.decimation).mean(dim=3)  # the paper's averaging
        return self.conv(x)

    def forward(self, audio: torch.Tensor) -> torch.Tensor:
        """(B, 2, N) float in [-1, 1] -> (B, code_size)."""
        return self.fc(self.front(audio)).reshape(audio.shape[0], -1)


class VectorEncoder(nn.Module):
    """A vector observation (the game features, the objective) divided by its typical scales,
    then one layer to a normalised code."""

    def __init__(self, n: int, code_size: int, scales: tuple[float, ...] | None, norm: str):
        super().__init__()
        self.register_buffer("scales", torch.tensor(scales or (1.0,) * n, dtype=torch.float32))
        self.fc = code_layer(n, code_size, norm)
        self.code_size = code_size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(x.float() / self.scales)


def make_encoder(key: str, cfg: NetworkConfig) -> nn.Module:
    """The encoder of observation ``key`` (``ENCODERS``' table) for a network of ``cfg``."""
    return ENCODERS[key](cfg)


# One encoder per observation key: a new input is a new row here (and a key in NetworkConfig.keys).
ENCODERS = {
    "rgb": ImageEncoder.of,
    "audio": AudioEncoder,
    "features": lambda c: VectorEncoder(c.n_features, c.features_code, c.feature_scales, c.norm),
    "objective": lambda c: VectorEncoder(
        c.n_objective, c.objective_code, c.objective_scales, c.norm
    ),
}


@dataclass
class Output:
    """What one forward pass gives: per-branch logits, the value, and the memory after it."""

    logits: list[torch.Tensor]  # one (B, n) tensor per head
    value: torch.Tensor  # (B,)
    memory: torch.Tensor  # (B, span, code) the past codes, newest last


class MemoryDecisionNetwork(nn.Module):
    """The whole MDSL-A network. ``initial_memory(batch)`` is an episode's empty memory (zeros,
    "padded until it fills"); ``forward(obs, memory)`` acts and returns the memory with this
    step's image and audio codes pushed in. The codes of past frames are kept, never
    recomputed."""

    def __init__(self, cfg: NetworkConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or NetworkConfig()
        self.encoders = nn.ModuleDict({key: make_encoder(key, cfg) for key in cfg.keys})
        widths = {key: enc.code_size for key, enc in self.encoders.items()}
        self.remembered = tuple(key for key in REMEMBERED if key in widths)
        self.code_widths = tuple(widths[key] for key in self.remembered)
        self.code_size = sum(self.code_widths)  # one remembered step
        k = cfg.memory_steps
        units = {"rgb": cfg.image_memory_units, "audio": cfg.audio_memory_units}
        self.memories = nn.ModuleDict(
            {key: code_layer(k * widths[key], units[key], cfg.norm) for key in self.remembered}
            if k
            else {}
        )
        parts = {f"memory_{key}": units[key] for key in self.memories} | widths
        # One block per part, summed: one linear layer over their concatenation, split by input.
        self.decision = nn.ModuleDict(
            {part: nn.Linear(n, cfg.decision_units, bias=False) for part, n in parts.items()}
        )
        self.decision_bias = nn.Parameter(torch.zeros(cfg.decision_units))
        sizes = cfg.head_sizes
        # Not saved with the weights: the config rebuilds it.
        mask = torch.tensor(cfg.action_mask or (True,) * sum(sizes))
        self.register_buffer("masked_out", ~mask, persistent=False)
        self.policy = nn.ModuleList(nn.Linear(cfg.decision_units, n) for n in sizes)
        self.value = nn.Linear(cfg.decision_units, 1)
        if cfg.init == "orthogonal":
            self.apply(_orthogonal(math.sqrt(2.0)))
            for head in self.policy:
                _orthogonal(0.01)(head)
            _orthogonal(1.0)(self.value)

    @property
    def image(self) -> ImageEncoder:
        return self.encoders["rgb"]

    @property
    def audio(self) -> AudioEncoder | None:
        return self.encoders["audio"] if "audio" in self.encoders else None  # noqa: SIM401 (a ModuleDict has no get)

    def initial_memory(self, batch: int = 1) -> torch.Tensor:
        return torch.zeros(batch, self.cfg.memory_span, self.code_size)

    def encode(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """This step's codes, one (B, width) per key the network reads and ``obs`` has."""
        return {key: enc(obs[key]) for key, enc in self.encoders.items() if key in obs}

    def memory_step(self, codes: dict[str, torch.Tensor], batch: int) -> torch.Tensor:
        """One remembered step, (B, code_size): the remembered keys' codes of ``codes``
        (``encode``'s), detached, in their order; zeros for a key the observation lacked."""
        return torch.cat([
            codes[key].detach() if key in codes else torch.zeros(batch, width)
            for key, width in zip(self.remembered, self.code_widths, strict=True)
        ], dim=1)  # fmt: skip

    def forward(self, obs: dict[str, torch.Tensor], memory: torch.Tensor) -> Output:
        cfg = self.cfg
        codes = self.encode(obs)
        batch = memory.shape[0]
        h = self.decision_bias.expand(batch, -1)
        if self.memories:
            # The K kept steps, ``memory_stride`` apart, in time order.
            kept = memory[:, cfg.memory_stride - 1 :: cfg.memory_stride]
            for key, past in zip(self.remembered, kept.split(self.code_widths, dim=2), strict=True):
                h = h + self.decision[f"memory_{key}"](self.memories[key](past.flatten(1)))
        for key, code in codes.items():  # an input the observation lacks adds nothing
            h = h + self.decision[key](code)
        h = torch.relu(h)
        if cfg.memory_span:
            now = self.memory_step(codes, batch).unsqueeze(1)
            new_memory = torch.cat([memory[:, 1:], now], dim=1)
        else:
            new_memory = memory
        logits = [head(h) for head in self.policy]
        if cfg.action_mask:
            out = self.masked_out.split(cfg.head_sizes)
            logits = [x.masked_fill(m, -1e9) for x, m in zip(logits, out, strict=True)]
        return Output(logits, self.value(h).squeeze(1), new_memory)


def _orthogonal(gain: float):
    """A module initialiser: orthogonal weights of ``gain`` and zero biases on linear and
    convolution layers (cleanrl's ``layer_init``)."""

    def init(module: nn.Module) -> None:
        if isinstance(module, nn.Linear | nn.Conv1d | nn.Conv2d):
            nn.init.orthogonal_(module.weight, gain)
            if module.bias is not None:
                nn.init.zeros_(module.bias)

    return init


def load_matching(net: MemoryDecisionNetwork, state: dict[str, torch.Tensor]) -> list[str]:
    """Loads the weights of ``state`` (another network's, maybe of another key set) that
    ``net`` has, key by key: the parameters of an encoder or decision block both have are
    taken; those only ``net`` has are fresh (returned, by module): an encoder keeps its fresh
    values and a decision block is zeroed, so that an input ``state`` did not read has no say
    (the loaded policy acts as it did) until training gives it one; those only ``state`` has
    are left out. ValueError when a shared weight has another shape."""
    ours = net.state_dict()
    for name, value in state.items():
        if name in ours and ours[name].shape != value.shape:
            raise ValueError(
                f"weight '{name}' has shape {tuple(value.shape)}, this network's "
                f"{tuple(ours[name].shape)}"
            )
    fresh = sorted({".".join(name.split(".")[:2]) for name in ours if name not in state})
    net.load_state_dict({k: v for k, v in state.items() if k in ours} | {
        k: torch.zeros_like(v) if k.startswith("decision.") else v
        for k, v in ours.items() if k not in state}, strict=True)  # fmt: skip
    return fresh


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def expected_image_parameters(image_size: int = 84, norm: bool = True) -> int:
    """Table 1's layers counted by hand: weights and biases of each (and the LayerNorm's gain
    and bias on the 512 code)."""
    s = conv_out(conv_out(conv_out(image_size, 8, 4), 4, 2), 3, 1)
    convs = (3 * 32 * 64 + 32) + (32 * 64 * 16 + 64) + (64 * 64 * 9 + 64)
    return convs + 64 * s * s * 512 + 512 + (2 * 512 if norm else 0)


__all__ = [
    "ENCODERS",
    "AudioEncoder",
    "ImageEncoder",
    "MemoryDecisionNetwork",
    "NetworkConfig",
    "Output",
    "VectorEncoder",
    "conv_out",
    "expected_image_parameters",
    "load_matching",
    "parameter_count",
]
