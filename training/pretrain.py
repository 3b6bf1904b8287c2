"""Pretraining the encoders as autoencoders on random-traversal observations (paper Algorithm 1).

A random walk (``RandomWalk``) drives a scenario's learned slot through several layouts of its
world; its first-person images and audio are kept, and an ``Autoencoder`` of the network's shape
is trained on them with Adam. The last part of each layout's walk is held out: its frames are
not the neighbours of training frames, so its loss says how well the codes generalise. A run
folder gets ``config.json``, ``encoders.pt`` (``load_encoders`` puts them into a network),
``loss.csv``, ``loss.png``/``loss.svg`` and ``reconstructions.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import torch

from hpsp.agents.mdsl.autoencoder import (
    Autoencoder,
    decimated,
    encoder_config,
    image_target,
    save_encoders,
    undecimated,
)
from hpsp.platform.env.features import FEATURE_INDEX
from hpsp.platform.env.spaces import ACTION_NAMES
from hpsp.platform.fileio import atomic_write_text
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.figures import save_figure
from hpsp.training.specs import POSITIONAL, SCENARIO_HELP

# A collection lives in memory, about 22 kB an observation at 84x84: a million ticks at frame
# skip 4 is 250,000 observations, 5.4 GB.
MAX_FRAMES = 1_000_000
MIN_OBSERVATIONS_PER_LAYOUT = 10  # so that each layout has frames to train on and to hold out
LOSS_FIELDS = ("step", "epoch", "split", "image_mse", "audio_mse")
EVAL_BATCH = 256
BRANCH = {name: k for k, name in enumerate(ACTION_NAMES)}
DPI = 150


@dataclass(frozen=True)
class PretrainConfig:
    """Everything a pretraining run is made of; saved with it in ``config.json``.

    ``frames`` count simulation ticks, frame skip included, as ``hpsp train`` counts them: one
    observation is kept every ``frame_skip`` ticks. ``seeds`` layouts are walked, the scenario's
    own layout first (``layout_seed``, ``layout_seed + 1``, ...), ``frames / seeds`` each.
    ``seed`` seeds the walk, the initial weights and the minibatch order.
    """

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP + " with one learned slot"] = "basic"
    frames: Annotated[int, Check(1, MAX_FRAMES),
                      "ticks of random walk to collect, frame skip counted as hpsp train counts "
                      "them, shared out over the layouts"] = 40_000  # fmt: skip
    seeds: Annotated[int, Check(1, 1000), "layouts walked: the scenario's layout_seed and the "
                     "ones after it"] = 4  # fmt: skip
    epochs: Annotated[int, Check(1, 10_000), "passes over the observations"] = 10
    batch_size: Annotated[int, Check(1, 4096), "observations a minibatch"] = 64
    lr: Annotated[float, Check(0.0, 1.0, low_open=True), "Adam's learning rate"] = 1e-3
    seed: Annotated[
        int, Check(0, 2**31 - 1), "seeds the walk, the initial weights and the minibatch order"
    ] = 0
    heldout_fraction: Annotated[
        float, Check(0.0, 0.5, low_open=True), "the end of each layout's walk held out"
    ] = 0.1

    def __post_init__(self):
        validate_fields(self, Where("PretrainConfig"))

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class RandomWalk:
    """Random traversal that covers ground, for observations of the whole world.

    Uniform random buttons mostly jitter on the spot and let the view drift to the floor or the
    sky. This walks forward for a while, drifting into a random turn, turns away on the spot when
    blocked, keeps the view near level, and now and then strafes, jumps, crouches, fires and
    reloads (so that there is sound to hear). Measured over 600 steps at layout seed 3 (two walk
    seeds): 41 and 70 cells of 2 m visited in the arena and 58 and 41 in the building, against
    22-30 for uniform random actions.
    """

    reads = "observation"
    STUCK_SPEED_MPS = 0.3  # walking slower than this for two steps: blocked
    LEVEL_PITCH_RAD = 0.35  # beyond this the walk looks back towards level
    WALK_STEPS = (5, 20)
    TURN_AWAY_STEPS = (3, 9)  # turned on the spot when blocked: about 70-200 degrees
    CURVES = (0.0, 0.15, 0.4)  # chance a step of a walk turns too

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.steps_left, self.blocked_steps, self.turn, self.curve = 0, 0, 0, 0.0
        self.walking = False

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        rng, f = self.rng, observation["features"]
        speed_mps = math.hypot(f[FEATURE_INDEX["vel_x"]], f[FEATURE_INDEX["vel_y"]])
        blocked = self.walking and speed_mps < self.STUCK_SPEED_MPS
        self.blocked_steps = self.blocked_steps + 1 if blocked else 0
        self.steps_left -= 1
        if self.blocked_steps >= 2:
            self.walking, self.blocked_steps, self.turn = False, 0, int(rng.integers(1, 3))
            self.steps_left = int(rng.integers(*self.TURN_AWAY_STEPS))
        elif self.steps_left <= 0:
            self.walking, self.turn = True, int(rng.integers(1, 3))
            self.curve = float(rng.choice(self.CURVES))
            self.steps_left = int(rng.integers(*self.WALK_STEPS))
        # Values by index (spaces.ACTION_BRANCHES): forward 1; left 1, right 2; up 1, down 2.
        a = np.zeros(len(ACTION_NAMES), dtype=np.int64)
        if self.walking:
            a[BRANCH["move"]] = 1
            a[BRANCH["turn"]] = self.turn if rng.random() < self.curve else 0
        else:
            a[BRANCH["turn"]] = self.turn
        a[BRANCH["strafe"]] = rng.integers(1, 3) if rng.random() < 0.1 else 0
        pitch_rad = f[FEATURE_INDEX["pitch"]]
        if abs(pitch_rad) > self.LEVEL_PITCH_RAD:
            a[BRANCH["look"]] = 2 if pitch_rad > 0 else 1
        elif rng.random() < 0.2:
            a[BRANCH["look"]] = rng.integers(1, 3)
        a[BRANCH["stance"]] = rng.choice(3, p=(0.96, 0.02, 0.02))  # none, jump, crouch
        a[BRANCH["weapon"]] = rng.choice(3, p=(0.88, 0.1, 0.02))  # none, attack, reload
        return a  # never zoomed: the trainer's agent mostly sees the plain view


@dataclass
class Collection:
    """Observations of a random traversal: images, the decimated audio, where each came from."""

    rgb: np.ndarray  # (n, H, W, 3) uint8
    audio: np.ndarray  # (n, 2, N / decimation) float32, what the audio encoder's convolutions see
    layout: np.ndarray  # (n,) the layout seed of each observation
    heldout: np.ndarray  # (n,) bool: the end of each layout's walk, never trained on

    def __len__(self) -> int:
        return len(self.rgb)


def layout_steps(cfg: PretrainConfig, frame_skip: int) -> list[int]:
    """Observations walked in each layout: ``frames`` ticks shared out, frame skip counted."""
    steps = -(-cfg.frames // frame_skip)
    per = [steps // cfg.seeds + (k < steps % cfg.seeds) for k in range(cfg.seeds)]
    if per[-1] < MIN_OBSERVATIONS_PER_LAYOUT:
        need = MIN_OBSERVATIONS_PER_LAYOUT * cfg.seeds * frame_skip
        raise ValueError(
            f"parameter 'frames' must be at least {need} for {cfg.seeds} layouts at frame skip "
            f"{frame_skip} ({MIN_OBSERVATIONS_PER_LAYOUT} observations each), got {cfg.frames}"
        )
    return per


def make_env(scenario: str, layout_seed: int | None = None):
    """The scenario's single-agent env, at ``layout_seed`` (None: the scenario's own)."""
    from hpsp.platform.env.gym_env import HpspEnv

    if layout_seed is None:
        return HpspEnv(scenario)
    return HpspEnv(scenario, layout_seed=layout_seed)


def check_config(cfg: PretrainConfig) -> None:
    """Refuses, naming the field, a scenario that cannot be loaded or walked, or too few
    frames for its layouts."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.specs import refuse

    with refuse("scenario", ScenarioError):
        scenario = load_scenario(cfg.scenario)
    with refuse("scenario", ValueError):
        check_scenario(scenario)
    with refuse("frames", ValueError):
        layout_steps(cfg, scenario.frame_skip)


def check_scenario(scenario) -> None:
    """Refuses a scenario whose observations hold nothing to pretrain on."""
    if len(scenario.learned_slots) != 1:
        raise ValueError(
            f"scenario '{scenario.name}' has {len(scenario.learned_slots)} learned slots; "
            "pretraining walks exactly one"
        )
    if not (scenario.observation.render and scenario.observation.audio):
        raise ValueError(
            f"scenario '{scenario.name}' has its first-person image or audio off: pretraining "
            "needs both ([observation] render and audio true)"
        )


def collect(cfg: PretrainConfig, ae: Autoencoder, env=None, progress: bool = False) -> Collection:
    """Walks ``cfg.seeds`` layouts of the scenario and keeps every step's observation.

    ``env`` is the first layout's environment when the caller has it open (it is closed here).
    """
    from hpsp.training.progress import progress_bar

    env = env or make_env(cfg.scenario)
    first_layout = env.scenario.layout_seed
    frame_skip = env.scenario.frame_skip
    per = layout_steps(cfg, frame_skip)
    n, size = sum(per), env.observation_space["rgb"].shape
    audio_size = ae.audio.samples // ae.audio.decimation
    out = Collection(
        np.zeros((n, *size), np.uint8),
        np.zeros((n, 2, audio_size), np.float32),
        np.zeros(n, np.int64),
        np.zeros(n, bool),
    )
    rng = np.random.default_rng(cfg.seed)
    walk = RandomWalk(rng)
    bar = progress_bar(total=n * frame_skip, unit="frame", desc="collect", progress=progress)
    i = 0
    for k, steps in enumerate(per):
        layout = first_layout + k
        if k:
            env = make_env(cfg.scenario, layout)
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        walk.reset()
        held = max(1, math.ceil(cfg.heldout_fraction * steps))
        for t in range(steps):
            out.rgb[i] = obs["rgb"]
            audio = torch.from_numpy(obs["audio"][None])
            out.audio[i] = decimated(ae.audio, audio)[0].numpy()
            out.layout[i], out.heldout[i] = layout, t >= steps - held
            i += 1
            obs, _, terminated, truncated, _ = env.step(walk.act(obs))
            if terminated or truncated:
                obs, _ = env.reset(seed=int(rng.integers(2**31)))
                walk.reset()
            bar.update(frame_skip)
        env.close()
    bar.close()
    return out


def _batch(data: Collection, ae: Autoencoder, index: np.ndarray):
    rgb = torch.from_numpy(data.rgb[index])
    return rgb, undecimated(ae.audio, torch.from_numpy(data.audio[index]))


@torch.no_grad()
def evaluate(ae: Autoencoder, data: Collection, index: np.ndarray) -> tuple[float, float]:
    """The image and audio mean squared errors over the observations ``index``."""
    image_sum = audio_sum = 0.0
    for start in range(0, len(index), EVAL_BATCH):
        part = index[start : start + EVAL_BATCH]
        image_mse, audio_mse = ae.losses(*_batch(data, ae, part))
        image_sum += image_mse.item() * len(part)
        audio_sum += audio_mse.item() * len(part)
    return image_sum / len(index), audio_sum / len(index)


def fit(
    ae: Autoencoder,
    data: Collection,
    cfg: PretrainConfig,
    on_epoch=None,
    progress: bool = False,
) -> tuple[list[dict[str, Any]], bool]:
    """Trains ``ae`` on the collection's training part (Adam, shuffled minibatches), the held-out
    part measured before the first step and after every epoch.

    ``on_epoch(rows, epoch)`` is called after each epoch. Returns the loss rows (``LOSS_FIELDS``)
    and whether Ctrl-C stopped it early (the rows and weights are then those reached).
    """
    from hpsp.training.progress import progress_bar

    train_index = np.flatnonzero(~data.heldout)
    heldout_index = np.flatnonzero(data.heldout)
    optimizer = torch.optim.Adam(ae.parameters(), lr=cfg.lr)
    order = torch.Generator().manual_seed(cfg.seed)
    batches = -(-len(train_index) // cfg.batch_size)

    def heldout_row(step: int, epoch: int) -> dict[str, Any]:
        image_mse, audio_mse = evaluate(ae, data, heldout_index)
        return {"step": step, "epoch": epoch, "split": "heldout", "image_mse": image_mse,
                "audio_mse": audio_mse}  # fmt: skip

    rows = [heldout_row(0, 0)]
    bar = progress_bar(total=cfg.epochs * batches, unit="batch", desc="train", progress=progress)
    step, interrupted = 0, False
    shown = np.array([rows[0]["image_mse"], rows[0]["audio_mse"]])
    try:
        for epoch in range(1, cfg.epochs + 1):
            shuffled = train_index[torch.randperm(len(train_index), generator=order).numpy()]
            for start in range(0, len(shuffled), cfg.batch_size):
                image_mse, audio_mse = ae.losses(
                    *_batch(data, ae, shuffled[start : start + cfg.batch_size])
                )
                optimizer.zero_grad()
                (image_mse + audio_mse).backward()  # the two share no weight: each as if alone
                optimizer.step()
                step += 1
                image, audio = image_mse.item(), audio_mse.item()
                rows.append({"step": step, "epoch": epoch, "split": "train",
                             "image_mse": image, "audio_mse": audio})  # fmt: skip
                bar.update()
                # The bar shows a running mean: single batches are too noisy to see the fall.
                shown = 0.9 * shown + 0.1 * np.array([image, audio])
                bar.set_postfix(image=f"{shown[0]:.4f}", audio=f"{shown[1]:.5f}", refresh=False)
            rows.append(heldout_row(step, epoch))
            if on_epoch is not None:
                on_epoch(rows, epoch)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return rows, interrupted


def write_losses(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=LOSS_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return atomic_write_text(path, text.getvalue())


def plot_losses(rows: Sequence[dict[str, Any]], path: Path) -> list[Path]:
    """Image and audio loss against step, training batches faint, held-out frames marked."""
    from matplotlib.figure import Figure  # no pyplot: no display, no global figure state

    fig = Figure(figsize=(9.0, 3.4), layout="constrained")
    for ax, key, title in zip(fig.subplots(1, 2), ("image_mse", "audio_mse"),
                              ("image", "audio (decimated)"), strict=True):  # fmt: skip
        for split, style in (("train", {"alpha": 0.35, "lw": 0.8}),
                             ("heldout", {"marker": "o", "lw": 1.5, "ms": 3})):  # fmt: skip
            part = [r for r in rows if r["split"] == split]
            if part:
                steps = [r["step"] for r in part]
                values = [max(r[key], 1e-12) for r in part]  # a log axis takes no zero
                ax.plot(steps, values, label=split.replace("heldout", "held out"), **style)
        ax.set_yscale("log")
        ax.set_xlabel("step (minibatch)")
        ax.set_ylabel("mean squared error")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    return save_figure(fig, path, ("png", "svg"), DPI)


@torch.no_grad()
def plot_reconstructions(
    ae: Autoencoder, data: Collection, path: Path, audio_rate_hz: int, count: int = 4
) -> list[Path]:
    """Held-out inputs beside their reconstructions: images above, the decimated audio below
    (left and right, input solid, reconstruction dashed). Half the samples are the loudest."""
    from matplotlib.figure import Figure

    heldout = np.flatnonzero(data.heldout)
    energy = np.square(data.audio[heldout]).mean(axis=(1, 2))
    loud = heldout[np.argsort(energy)[::-1][: count // 2]]
    spread = heldout[np.linspace(0, len(heldout) - 1, count).astype(int)]
    picks = np.array(list(dict.fromkeys([*loud.tolist(), *spread.tolist()]))[:count])
    rgb, audio = _batch(data, ae, picks)
    out = ae(rgb, audio)
    target = decimated(ae.audio, audio)
    t_ms = (np.arange(target.shape[2]) + 0.5) * ae.audio.decimation / audio_rate_hz * 1000
    fig = Figure(figsize=(2.6 * len(picks), 7.2), layout="constrained")
    axes = fig.subplots(3, len(picks), squeeze=False)
    for j, k in enumerate(picks):
        axes[0, j].imshow(image_target(rgb[j]).numpy())
        axes[0, j].set_title(f"input (layout {data.layout[k]})", fontsize=8)
        axes[1, j].imshow(out.rgb[j].numpy())
        axes[1, j].set_title("reconstruction", fontsize=8)
        for ax in axes[:2, j]:
            ax.set_axis_off()
        ax = axes[2, j]
        for ch, (name, colour) in enumerate((("left", "tab:blue"), ("right", "tab:red"))):
            ax.plot(t_ms, target[j, ch].numpy(), color=colour, lw=1.0, label=f"{name}")
            ax.plot(t_ms, out.audio[j, ch].numpy(), color=colour, lw=1.0, ls="--",
                    label=f"{name}, reconstructed")  # fmt: skip
        ax.set_xlabel("ms")
        ax.set_ylim(-1.0, 1.0)
        ax.tick_params(labelsize=7)
    axes[2, 0].legend(fontsize=6, loc="lower left")
    axes[2, 0].set_ylabel("audio, averaged")
    return save_figure(fig, path, ("png",), DPI)


def pretrain(cfg: PretrainConfig, out: str | Path, progress: bool = True) -> dict[str, Any]:
    """Collects, trains and writes the run folder ``out``; returns the summary.

    Raises:
        ValueError: the scenario has no single learned slot, lacks rgb or audio, or ``frames``
            is too few for ``seeds`` layouts (before anything is written).
    """
    from hpsp.platform.env.scenario import load_scenario
    from hpsp.training.a3c.setup import NetworkSpec, network_config

    out = Path(out)
    scenario = load_scenario(cfg.scenario)
    check_scenario(scenario)
    per = layout_steps(cfg, scenario.frame_skip)
    env = make_env(cfg.scenario, scenario.layout_seed)
    # The shape hpsp train builds for this scenario, so that load_encoders fits its network.
    net_cfg = network_config(NetworkSpec(), env)
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        ae = Autoencoder(net_cfg)
    layouts = [scenario.layout_seed + k for k in range(cfg.seeds)]
    run_info = {"pretrain": cfg.as_dict(), "encoders": encoder_config(net_cfg),
                "layout_seeds": layouts, "observations_per_layout": per,
                "frame_skip": scenario.frame_skip}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "config.json", json.dumps(run_info, indent=2) + "\n")
    data = collect(cfg, ae, env, progress=progress)

    def save(rows: list[dict[str, Any]], epoch: int) -> None:
        write_losses(out / "loss.csv", rows)
        held = [r for r in rows if r["split"] == "heldout"][-1]
        save_encoders(out / "encoders.pt", ae, epoch=epoch, scenario=cfg.scenario,
                      frames=cfg.frames, config=cfg.as_dict(), heldout_step=held["step"],
                      heldout_image_mse=held["image_mse"],
                      heldout_audio_mse=held["audio_mse"])  # fmt: skip

    rows, interrupted = fit(ae, data, cfg, on_epoch=save, progress=progress)
    if interrupted:
        save(rows, max(r["epoch"] for r in rows))
    plot_losses(rows, out / "loss.png")
    plot_reconstructions(ae, data, out / "reconstructions.png", scenario.observation.audio_rate)
    held = [r for r in rows if r["split"] == "heldout"]
    return {
        "observations": len(data),
        "heldout": int(data.heldout.sum()),
        "steps": max(r["step"] for r in rows),
        "initial": {k: held[0][k] for k in ("image_mse", "audio_mse")},
        "final": {k: held[-1][k] for k in ("image_mse", "audio_mse")},
        "interrupted": interrupted,
    }
