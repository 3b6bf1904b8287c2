"""Learned policies from checkpoints: ``ckpt:PATH`` (greedy), ``ckpt:PATH?sample`` (actions
drawn from the policy) or ``ckpt:PATH?sample=T`` (drawn at temperature T: the logits divided by
T, so T < 1 sharpens the policy towards its greedy action and T > 1 flattens it).

``&hold=K`` after a sampling mode (``ckpt:PATH?sample&hold=8``) draws with noise held for K
steps: each branch's action is the argmax of its logits / T plus Gumbel noise, and the noise is
drawn afresh every K steps (and at every episode start, death and respawn). At every step the
action is still a draw from that step's policy, as with ``?sample``; but while the policy stays
about the same the draws agree with each other, so a policy torn between two courses (walk on,
or wait at a corner) follows one of them for K steps instead of mixing them step by step.
``&branches=move,strafe`` after it holds only the named action branches' noise; the others
are drawn afresh every step (``ckpt:PATH?sample&hold=8&branches=move,strafe``).

A ``MemoryPolicy`` drives one slot and keeps that slot's memory of past codes; it forgets at
every episode start, death and respawn. Policies loaded from the same file in one process share
one ``NetworkActor`` (their ``batch``), so a match asks the network once a step for all of them.
Checkpoints hold tensors and plain values only: ``torch.load(weights_only=True)`` reads them.
"""

from __future__ import annotations

import dataclasses
import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from hpsp.agents.mdsl.network import DEFAULT_ACTION_NAMES, MemoryDecisionNetwork, NetworkConfig
from hpsp.platform.fileio import atomic_write_bytes

# 2: the balanced inputs (an encoder per key, normalised codes, the audio bottleneck). Format 1
# files (a 2,048-wide audio code beside the image's 512) are refused, not converted.
CHECKPOINT_FORMAT = 2
FORMAT_CHANGES = {
    1: "format 1, the network before balanced inputs (its 2,048-wide audio code drowned the "
    "image's 512): this hpsp reads format 2 (an encoder per observation key, normalised codes, "
    "a 64-wide audio bottleneck); train it again with hpsp train",
}
MODES = ("greedy", "sample")  # and "sample=T"; either sampling mode with "&hold=K[&branches=...]"
MAX_HOLD = 10_000


def temperature_of(mode: str) -> float:
    """A ckpt mode as the temperature its actions are drawn at: "greedy" 0 (the most likely
    action), "sample" 1, "sample=T" T; ValueError for anything else or T not above 0."""
    if mode in MODES:
        return float(mode == "sample")
    name, _, value = mode.partition("=")
    try:
        t = float(value)
    except ValueError:
        t = float("nan")
    if name != "sample" or not 0 < t < float("inf"):
        raise ValueError(
            "ckpt mode must be 'greedy', 'sample' or 'sample=T' with a temperature T > 0 "
            f"(ckpt:PATH?MODE), got '{mode}'"
        )
    return t


class Draw(NamedTuple):
    """How a ckpt mode draws: at ``temperature`` (0 greedy), its noise held ``hold`` steps on
    the action branches ``held`` (their indices; every branch unless "&branches=" names some)."""

    temperature: float
    hold: int = 1
    held: tuple[int, ...] = tuple(range(len(DEFAULT_ACTION_NAMES)))


def mode_of(mode: str) -> Draw:
    """A ckpt mode as its ``Draw``: ``temperature_of`` its draw, the steps its noise is held (1
    unless "&hold=K" follows) and on which branches ("&branches=move,strafe" after the hold);
    ValueError naming the mode for anything else."""
    draw, sep, rest = mode.partition("&")
    t = temperature_of(draw)
    if not sep:
        return Draw(t)
    held, _, branches = rest.partition("&")
    name, _, value = held.partition("=")
    if t == 0 or name != "hold" or not value.isdigit() or not 1 <= int(value) <= MAX_HOLD:
        raise ValueError(
            f"ckpt mode '&hold=K' follows a sampling mode ('sample&hold=8', 'sample=0.5&hold=8') "
            f"with K a whole number of steps in [1, {MAX_HOLD}], got '{mode}'"
        )
    if not branches:
        return Draw(t, int(value))
    name, _, value_b = branches.partition("=")
    names = value_b.split(",")
    if (
        name != "branches"
        or not set(names) <= set(DEFAULT_ACTION_NAMES)
        or len(set(names)) < len(names)
    ):
        raise ValueError(
            f"ckpt mode '&branches=' follows '&hold=K' and names action branches once each, "
            f"comma separated, of {', '.join(DEFAULT_ACTION_NAMES)} "
            f"('sample&hold=8&branches=move,strafe'), got '{mode}'"
        )
    return Draw(t, int(value), tuple(sorted(DEFAULT_ACTION_NAMES.index(n) for n in names)))


def gumbel(size: int, generator: torch.Generator) -> torch.Tensor:
    """``size`` standard Gumbel draws: argmax(logits + these) is a draw from softmax(logits)."""
    return -torch.log(-torch.log(torch.rand(size, generator=generator)))


def atomic_torch_save(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """Writes ``payload`` with ``torch.save`` atomically (``platform.fileio``: an interrupted
    write leaves the old file)."""
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def save_weights(
    path: str | os.PathLike, net: MemoryDecisionNetwork, half: bool = False, **extra: Any
) -> Path:
    """Writes the network's config and weights (and plain ``extra`` values) atomically;
    ``half``: the floating-point tensors in 16 bits (half the file; loaded back as 32)."""
    config = dataclasses.asdict(net.cfg)
    model = net.state_dict()
    if half:
        model = {k: v.half() if v.is_floating_point() else v for k, v in model.items()}
    payload = {"format": CHECKPOINT_FORMAT, "network": config, "model": model} | extra
    return atomic_torch_save(path, payload)


def read_torch_file(path: str | os.PathLike, what: str) -> Any:
    """What ``torch.load(weights_only=True)`` reads from ``path``; ValueError naming the file
    (as ``what``) when it is missing or cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} '{path}' does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated file, another format, not a torch file
        raise ValueError(f"{what} '{path}' cannot be read: {e}") from e


def load_network(path: str | os.PathLike) -> MemoryDecisionNetwork:
    """The network a checkpoint holds, in evaluation mode; ValueError naming the file when it
    cannot be read or holds another format (format 1, the network before balanced inputs, says
    what changed)."""
    path = Path(path)
    payload = read_torch_file(path, "checkpoint")
    fmt = payload.get("format") if isinstance(payload, dict) else None
    if fmt in FORMAT_CHANGES:
        raise ValueError(f"checkpoint '{path}' is of {FORMAT_CHANGES[fmt]}")
    if fmt != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint '{path}' is not an hpsp checkpoint (format "
                         f"{CHECKPOINT_FORMAT})")  # fmt: skip
    fields = {f.name for f in dataclasses.fields(NetworkConfig)}
    config = {k: _tuples(v) for k, v in payload["network"].items()}
    net = MemoryDecisionNetwork(NetworkConfig(**{k: v for k, v in config.items() if k in fields}))
    net.load_state_dict(payload["model"])
    return net.eval()


def action_table(cfg: NetworkConfig) -> np.ndarray | None:
    """For a network with a categorical head, the MultiDiscrete action each of its outputs
    stands for (``cfg.combos``: the paper's combinations, MDSL-A Table 5, as training wrote
    them), one row each; None for a head per branch, whose picks are the action.

    Raises:
        ValueError: a categorical head without its combinations.
    """
    if not cfg.categorical_actions:
        return None
    if not cfg.combos:
        raise ValueError(f"a categorical head of {cfg.categorical_actions} actions and no "
                         "combinations to play them as")  # fmt: skip
    return np.array(cfg.combos, dtype=np.int64)


def env_actions(table: np.ndarray | None, picks: np.ndarray) -> np.ndarray:
    """The MultiDiscrete actions (one row each) of the heads' ``picks`` (one row each)."""
    return picks if table is None else table[picks[:, 0]]


def _tuples(value: Any) -> Any:
    """A config value as saved (JSON-like lists) back as the tuples NetworkConfig holds."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list | tuple) else value


class NetworkActor:
    """Acts for every ``MemoryPolicy`` that shares it, in one forward pass (a ``BatchActor``);
    a categorical head's picks are played as their combinations (``action_table``)."""

    def __init__(self, net: MemoryDecisionNetwork, mode: str = "greedy"):
        self.net, self.mode = net, mode
        self.temperature, self.hold, self.held = mode_of(mode)
        self.table = action_table(net.cfg)

    @torch.no_grad()
    def act_batch(self, requests: Sequence[tuple[Any, Any]]) -> list[np.ndarray]:
        policies = [p for p, _ in requests]
        obs = {  # the keys the network reads that the scenario gives (a missing one: zero code)
            key: torch.as_tensor(np.stack([o[key] for _, o in requests]))
            for key in self.net.cfg.keys
            if key in requests[0][1]
        }
        memory = torch.cat([p.memory for p in policies])
        out = self.net(obs, memory)
        picks = []
        if self.hold > 1:
            sizes = [logits.shape[1] for logits in out.logits]
            noise = [p.held_noise(sizes, self.hold, self.held) for p in policies]
        for b, logits in enumerate(out.logits):
            if self.temperature == 0:
                picks.append(logits.argmax(dim=1))
            elif self.hold > 1:
                held = torch.stack([n[b] for n in noise])
                picks.append((logits / self.temperature + held).argmax(dim=1))
            else:
                probs = (logits / self.temperature).softmax(dim=1)
                picks.append(
                    torch.cat([torch.multinomial(probs[k], 1, generator=p.generator)
                               for k, p in enumerate(policies)])
                )  # fmt: skip
        actions = env_actions(self.table, torch.stack(picks, dim=1).numpy().astype(np.int64))
        for k, p in enumerate(policies):
            p.memory = out.memory[k : k + 1]
        return list(actions)


class MemoryPolicy:
    """One slot driven by a learned network; its memory is its own."""

    reads = "observation"

    def __init__(self, actor: NetworkActor):
        self.batch = actor
        self.generator = torch.Generator().manual_seed(0)
        self.memory = actor.net.initial_memory(1)
        self.noise: list[torch.Tensor] | None = None  # a held draw's Gumbel noise, per branch
        self.noise_age = 0  # the steps it has been used for

    def forget(self) -> None:
        self.memory = self.batch.net.initial_memory(1)
        self.noise = None

    def held_noise(
        self, sizes: Sequence[int], hold: int, held: Sequence[int]
    ) -> list[torch.Tensor]:
        """This step's Gumbel noise for branches of ``sizes`` actions: on the ``held`` branches
        the last step's, drawn afresh once it has served ``hold`` steps or the policy forgot; on
        the others new at every step."""
        if self.noise is None or self.noise_age >= hold:
            self.noise, self.noise_age = [gumbel(n, self.generator) for n in sizes], 0
        self.noise_age += 1
        return [
            noise if b in held else gumbel(sizes[b], self.generator)
            for b, noise in enumerate(self.noise)
        ]

    def reset(self, seed: int | None = None) -> None:
        self.forget()
        self.generator.manual_seed(0 if seed is None else int(seed))

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.batch.act_batch([(self, observation)])[0]

    def on_death(self) -> None:
        self.forget()

    def on_respawn(self) -> None:
        self.forget()


_ACTORS: dict[tuple[str, str, float], NetworkActor] = {}


def parse(argument: str | None) -> tuple[Path, str]:
    """``PATH`` or ``PATH?MODE`` (``greedy``, ``sample``, ``sample=T``, either of the last two
    with ``&hold=K`` and after it ``&branches=NAMES``) -> (path, mode)."""
    if not argument:
        raise ValueError("policy 'ckpt' needs a checkpoint: ckpt:PATH or ckpt:PATH?sample")
    path, _, mode = argument.partition("?")
    mode = mode or "greedy"
    mode_of(mode)
    return Path(path), mode


def make_policy(argument: str | None, context: Any) -> MemoryPolicy:
    """The ``ckpt`` entry of ``hpsp.policies``; slots naming the same file and mode share one
    actor (reloaded when the file changes)."""
    path, mode = parse(argument)
    stamp = path.stat().st_mtime if path.is_file() else -1.0
    key = (str(path.resolve()), mode, stamp)
    actor = _ACTORS.get(key)
    if actor is None:
        net = load_network(path)
        try:
            action_table(net.cfg)
        except ValueError as e:
            raise ValueError(f"checkpoint '{path}' has {e}") from None
        space = getattr(context, "action_space", None)
        if space is not None:
            sizes = tuple(int(n) for n in space.nvec)
            if sizes != tuple(net.cfg.action_sizes):
                raise ValueError(
                    f"checkpoint '{path}' acts on branches {net.cfg.action_sizes}, the slot's "
                    f"action space has {sizes}"
                )
        actor = _ACTORS[key] = NetworkActor(net, mode)
    return MemoryPolicy(actor)
