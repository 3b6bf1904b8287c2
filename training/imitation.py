"""A warm start by imitation: the MDSL-A network learns to act as an FSM agent does (behaviour
cloning), from the learner's own inputs only.

The teacher (an FSM policy, reading its ``Perception`` as FSM agents do) drives the scenario's
learned slot; every step keeps what the *student* would see there (first-person image, audio,
game features), the teacher's action, the reward and the episode and death boundaries. The
network is then trained to give the teacher's action the highest probability (cross-entropy
summed over the action branches) and its value head to predict the teacher's discounted return,
on windows of consecutive steps whose memory is built as acting builds it (detached codes of
the steps before, cleared at episode starts and deaths), empty at a window's start or, with
``warm_memory``, filled from the steps before it. The last episodes are held out: their
action agreement says how well the imitation generalises. The result, ``imitation.pt``, is a
checkpoint as ``hpsp train`` writes: a policy (``ckpt:``) and a start (``--init``).

The demonstrations are written to disk as they are played, a raw file per input, and read back
memory-mapped: 600 one-storey episodes (128,648 steps) held 9.5 GB in memory before, and the
four-storey building's episodes are ten times longer.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np

from hpsp.platform.env.spaces import ACTION_BRANCHES, ACTION_NAMES, ACTION_SIZES
from hpsp.platform.fileio import atomic_write_text
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.a3c.config import BRANCHES
from hpsp.training.specs import POSITIONAL, SCENARIO_HELP, SLOTS_HELP, Arg, SpecError, refuse

if TYPE_CHECKING:
    import torch

DPI = 110


class ShortEpisodesError(ValueError):
    """The demonstrations hold no window of ``window_steps`` steps to train or to test on."""


@dataclass(frozen=True)
class ImitationConfig:
    """Everything an imitation run is made of; saved beside its weights."""

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP + " with one learned slot"] = (
        "arena-deathmatch"
    )
    teacher: Annotated[
        str, Arg(metavar="POLICY"), "the policy imitated in the learned slot (it reads Perception)"
    ] = "fsm"
    episodes: Annotated[
        int, Check(2, 100_000), "episodes the teacher plays, the last sixth held out"
    ] = 24
    time_limit_s: (
        Annotated[
            float,
            Check(0.0, 3600.0, low_open=True),
            "episode length, seconds (none: the scenario's)",
        ]
        | None
    ) = None
    seed: Annotated[
        int, Check(0, 2**31 - 1), "episode k plays seed + k; also the minibatch order"
    ] = 500_000
    epochs: Annotated[int, Check(1, 1000), "passes over the demonstrations"] = 8
    batch_windows: Annotated[int, Check(1, 4096), "windows of consecutive steps a minibatch"] = 16
    window_steps: Annotated[
        int, Check(1, 1000), "steps a window, its memory built as acting builds it"
    ] = 8
    lr: Annotated[float, Check(0.0, 1.0, low_open=True), "Adam's learning rate"] = 3e-4
    value_coef: Annotated[float, Check(0.0, 100.0), "value loss weight"] = 0.5
    gamma: Annotated[float, Check(0.0, 1.0), "discount of the teacher's returns"] = 0.99
    memory_steps: Annotated[int, Check(0, 32), "K, the steps remembered"] = 5
    memory_stride: Annotated[
        int, Check(1, 64), "steps between remembered ones (4: K = 5 spans 20 steps)"
    ] = 1
    # A window's memory first filled from the memory's span of steps before it in its episode
    # (their codes computed, no loss on them), as acting has it. Off, a window starts with an
    # empty memory: with K = 5 and 8-step windows, 5 of a window's 8 steps are learnt with a
    # memory partly empty, which acting sees only in an episode's first K steps.
    warm_memory: Annotated[bool, "each window's memory first filled from the steps before it "
                           "in its episode, as acting has it"] = False  # fmt: skip
    use_audio: Annotated[bool, "ablation: the student reads no audio"] = True
    use_features: Annotated[bool, "ablation: the student reads no game features"] = True
    use_objective: Annotated[bool, "ablation: the student reads no route hint where the "
                             "scenario gives one (the teacher plays as ever)"] = True  # fmt: skip
    # A new layout every so many episodes, 0 one layout for all; None: the scenario's own.
    regenerate_every: (
        Annotated[
            int,
            Check(0, 100_000),
            "the demonstrations' layouts: a new one every N episodes, 0 the "
            "scenario's one for all (none: the scenario's own)",
        ]
        | None
    ) = None
    # Action branches (weapon) whose teacher's labels are class-balanced in each minibatch, as
    # kickstart_balance does: the FSM clearer attacks on 2% of its steps.
    balance: Annotated[tuple[str, ...], BRANCHES, Arg(metavar="BRANCH[,BRANCH]"),
                       "action branches whose teacher's labels are class-balanced in each "
                       "minibatch (weapon: the teacher's rare attacks weigh as much as its other "
                       "steps)"] = ()  # fmt: skip
    init: Annotated[
        str, Arg(metavar="CKPT"), "a checkpoint the student starts from (none: fresh weights)"
    ] = ""
    # The other slots' policies, as `hpsp run --slot` gives them ({"red": "fsm-defender:normal"}).
    slots: Annotated[dict[str, str], Arg(metavar="SLOT=POLICY"), SLOTS_HELP] = field(
        default_factory=dict
    )
    # DAgger: a policy (the student so far, "ckpt:PATH?sample") that plays rollout_share of the
    # demonstrations' steps while the teacher labels every state, so that the student learns
    # the teacher's action in the states it reaches itself (an empty magazine, say), which the
    # teacher's own episodes seldom visit. "" is off: the teacher plays every step.
    rollout: Annotated[
        str,
        Arg(metavar="POLICY"),
        "DAgger: a policy (the student so far, ckpt:PATH?sample) that plays the "
        "demonstrations while the teacher labels every state it reaches",
    ] = ""
    rollout_share: Annotated[float, Check(0.0, 1.0),
                             "with rollout: the share of steps it plays, the rest the "
                             "teacher's"] = 1.0  # fmt: skip
    # The first episode the rollout plays: the ones before are the teacher's own (DAgger's
    # aggregate, the teacher's demonstrations beside the student's labelled states).
    rollout_from: Annotated[int, Check(0, 100_000),
                            "with rollout: the first episode it plays, the ones before the "
                            "teacher's own"] = 0  # fmt: skip
    # The share of each minibatch's windows drawn from those where the teacher had an enemy in
    # view on some step (its Perception, kept beside the labels to weigh them, never an input):
    # the FSM clearer has an enemy in view on about 2% of its steps in the headline's building,
    # so fighting is 2% of what it shows. 0 draws every window alike.
    engaged_share: Annotated[float, Check(0.0, 1.0),
                             "the share of each minibatch's windows drawn from those where the "
                             "teacher had an enemy in view"] = 0.0  # fmt: skip
    # Logit adjustment after training: each balanced branch's logits are moved by
    # prior_correction * log(the share of each of its labels in the training episodes), so that
    # the attacks the balance taught as often as "none" come back to the teacher's rate (1: all
    # the way; 0: the balanced student as it learnt).
    prior_correction: Annotated[float, Check(0.0, 2.0),
                                "with balance: after training, move the balanced branches' "
                                "logits by T * log(each label's share)"] = 0.0  # fmt: skip
    # The held-out figures after each epoch read the window starting every so many steps of
    # each held-out episode (spaced_windows): 1 every window, window_steps each step once, at
    # a window_steps-th of the cost (with the memory warmed, the evaluation can take longer
    # than the training). Spaced, the figures move by about 0.02 nats.
    held_out_every: Annotated[int, Check(1, 1000),
                              "the held-out figures from the window starting every N steps of "
                              "each held-out episode"] = 1  # fmt: skip

    def __post_init__(self):
        from hpsp.training.a3c.config import check_policy_names

        validate_fields(self, Where("ImitationConfig"))
        if self.prior_correction and not self.balance:
            raise ValueError("ImitationConfig: parameter 'prior_correction' corrects the balanced "
                             "branches, and there are none (give balance)")  # fmt: skip
        named = [("slots", p) for p in self.slots.values()]
        named += [("rollout", self.rollout)] if self.rollout else []
        check_policy_names("ImitationConfig", named)

    def parts(self) -> list[range]:
        """The episodes in one part, or in two for an aggregate: the teacher's, then the
        rollout's from ``rollout_from``."""
        if self.rollout and 0 < self.rollout_from < self.episodes:
            return [range(self.rollout_from), range(self.rollout_from, self.episodes)]
        return [range(self.episodes)]

    def held_out(self) -> list[int]:
        """The episodes held out: the last sixth of each part (at least one in all), so that
        an aggregate's student trains on its own labelled states and is tested on them."""
        held = [k for part in self.parts() for k in part[len(part) - len(part) // 6 :]]
        return held or [self.episodes - 1]


@dataclass
class Demonstrations:
    """Steps of the teacher's episodes, in order: the student's observations and the labels
    (``demonstrate`` gives them memory-mapped from its folder)."""

    rgb: np.ndarray  # (N, H, W, 3) uint8
    audio: np.ndarray  # (N, 2, S) float16
    features: np.ndarray  # (N, F) float32
    actions: np.ndarray  # (N, branches) int64
    returns: np.ndarray  # (N,) discounted return from the step on, within its episode
    starts: np.ndarray  # (N,) bool: memory cleared before this step (episode start, respawn)
    episode: np.ndarray  # (N,) int: the episode each step belongs to
    kills: list[int]  # the teacher's kills per episode (how good the example was)
    objective: np.ndarray | None = None  # (N, O) float32: the route hint, where the scenario has it
    # (N,) bool: the teacher had an enemy in view (weighs windows; the student never reads it)
    engaged: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.actions)


def student(cfg: ImitationConfig):
    """The network that learns: of the scenario's shape, with ``cfg.init``'s weights where it
    names a checkpoint (ValueError for one of another shape)."""
    import torch

    from hpsp.training.a3c.setup import NetworkSpec, initial_network, scenario_env

    # A head per branch: the teacher's actions are MultiDiscrete, learnt branch by branch.
    spec = NetworkSpec(actions="branches", memory_steps=cfg.memory_steps,
                       memory_stride=cfg.memory_stride, use_audio=cfg.use_audio,
                       use_features=cfg.use_features, use_objective=cfg.use_objective,
                       init=cfg.init)  # fmt: skip
    env = scenario_env(cfg.scenario, audio=cfg.use_audio, policies=cfg.slots,
                       regenerate_every=cfg.regenerate_every)  # fmt: skip
    try:
        torch.manual_seed(cfg.seed)  # the initial weights: the same config gives the same run
        return initial_network(spec, env)
    finally:
        env.close()


def make_teacher_env(cfg: ImitationConfig):
    """The scenario with its learned slot open, and the teacher made for that slot."""
    from hpsp.platform.env.gym_env import HpspEnv
    from hpsp.training.a3c.worker import learned_slot_policy

    overrides = {} if cfg.time_limit_s is None else {"time_limit_s": cfg.time_limit_s}
    if cfg.regenerate_every is not None:  # the demonstrations' layouts
        overrides["regenerate_every"] = cfg.regenerate_every
    env = HpspEnv(cfg.scenario, policies=cfg.slots, **overrides)
    return env, learned_slot_policy(env, cfg.teacher)


def make_rollout(cfg: ImitationConfig, env):
    """The policy that plays the demonstrations' steps beside the teacher (DAgger); None off."""
    from hpsp.training.a3c.worker import learned_slot_policy

    return learned_slot_policy(env, cfg.rollout) if cfg.rollout else None


def check_teacher(cfg: ImitationConfig) -> None:
    """Refuses an unknown scenario, teacher or rollout policy (ValueError naming it) before
    anything runs."""
    env, _ = make_teacher_env(dataclasses.replace(cfg, time_limit_s=1.0))
    try:
        make_rollout(cfg, env)
    finally:
        env.close()


def check_config(cfg: ImitationConfig) -> None:
    """Refuses, naming the field, what only the scenario can tell: an unknown scenario, a slot
    it lacks, a teacher or rollout that cannot play, an init checkpoint of another shape."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario

    with refuse("scenario", ScenarioError):
        load_scenario(cfg.scenario)
    with refuse("slots", ScenarioError):
        load_scenario(cfg.scenario, policies=cfg.slots)
    with refuse("teacher", ValueError):  # make_policy's error lists the policies
        check_teacher(cfg)
    if cfg.init:
        if not Path(cfg.init).is_file():
            raise SpecError("init", f"no checkpoint at '{cfg.init}'")
        with refuse("init", ValueError):  # another network's shape
            student(cfg)


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


class Columns:
    """Rows of named arrays appended to one raw file each in ``folder``, read back memory-mapped
    (each column's dtype and row shape are those of its first row)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, Any] = {}
        self._rows: dict[str, tuple[np.dtype, tuple[int, ...], int]] = {}

    def append(self, key: str, rows: np.ndarray, many: bool = False) -> None:
        """Appends one row (or, ``many``, the rows of ``rows``) to column ``key``."""
        rows = np.asarray(rows)
        shape = rows.shape[1:] if many else rows.shape
        if key not in self._files:
            self._files[key] = open(self.folder / f"{key}.raw", "wb")  # noqa: SIM115 (map())
            self._rows[key] = (rows.dtype, shape, 0)
        dtype, first, n = self._rows[key]
        if rows.dtype != dtype or shape != first:
            raise ValueError(f"column '{key}': a row of {rows.dtype}{shape}, not {dtype}{first}")
        self._files[key].write(rows.tobytes())
        self._rows[key] = (dtype, first, n + (len(rows) if many else 1))

    def __len__(self) -> int:
        return max((n for _, _, n in self._rows.values()), default=0)

    def map(self) -> dict[str, np.ndarray]:
        """Closes the files; each column as a read-only memory map of (rows, *row shape)."""
        for f in self._files.values():
            f.close()
        return {key: np.memmap(self.folder / f"{key}.raw", dtype, "r", shape=(n, *shape))
                for key, (dtype, shape, n) in self._rows.items()}  # fmt: skip


def demonstrate(cfg: ImitationConfig, folder: str | Path, progress: bool = False) -> Demonstrations:
    """Plays ``cfg.episodes`` episodes with the teacher in the learned slot, keeping what the
    student would have seen and the teacher's action, written to ``folder`` as it plays and
    returned memory-mapped. With ``cfg.rollout``, that policy plays ``cfg.rollout_share`` of
    the steps (drawn from the seed) of the episodes from ``cfg.rollout_from`` on, and the
    teacher is only asked there."""
    from hpsp.training.progress import progress_bar

    env, teacher = make_teacher_env(cfg)
    rollout = make_rollout(cfg, env)
    players = [teacher] + ([rollout] if rollout else [])
    columns = Columns(folder)
    kills = []
    share = np.random.default_rng(cfg.seed)
    bar = progress_bar(total=cfg.episodes, unit="episode", desc="demonstrate", progress=progress)
    for k in range(cfg.episodes):  # the teacher's own episodes first, then the rollout's
        obs, _ = env.reset(seed=cfg.seed + k)
        for player in players:
            player.reset(cfg.seed + k)
        rewards, start, done = [], True, False
        while not done:
            perception = env.perception()
            seen = perception if teacher.reads == "perception" else obs
            action = np.asarray(teacher.act(seen), dtype=np.int64)
            played = action
            if rollout is not None and k >= cfg.rollout_from:  # asked every step: its memory
                proposed = np.asarray(rollout.act(obs), dtype=np.int64)
                played = proposed if share.random() < cfg.rollout_share else action
            columns.append("rgb", obs["rgb"])
            columns.append("audio", obs["audio"].astype(np.float16))
            columns.append("features", obs["features"].astype(np.float32))
            if "objective" in obs:
                columns.append("objective", obs["objective"].astype(np.float32))
            columns.append("actions", action)
            columns.append("starts", np.bool_(start))
            columns.append("episode", np.int64(k))
            columns.append("engaged", np.bool_(bool(perception.enemies_in_view)))
            obs, reward, terminated, truncated, info = env.step(played)
            rewards.append(float(reward))
            start = bool(info.get("died") or info.get("respawned"))
            for event, hook in (("died", "on_death"), ("respawned", "on_respawn")):
                for player in players:
                    if info.get(event) and hasattr(player, hook):
                        getattr(player, hook)()
            done = terminated or truncated
        columns.append("returns", discounted(np.array(rewards), cfg.gamma).astype(np.float32),
                       many=True)  # fmt: skip
        kills.append(int(info.get("metrics", {}).get("kills", 0)))
        bar.update(1)
        bar.set_postfix(steps=len(columns), kills=f"{np.mean(kills):.2f}", refresh=False)
    bar.close()
    env.close()
    c = columns.map()
    return Demonstrations(c["rgb"], c["audio"], c["features"], c["actions"], c["returns"],
                          c["starts"], c["episode"], kills, c.get("objective"),
                          c.get("engaged"))  # fmt: skip


def windows(data: Demonstrations, episodes: set[int], length: int) -> np.ndarray:
    """First steps of the windows of ``length`` consecutive steps within one episode."""
    index = np.flatnonzero(np.isin(data.episode, list(episodes)))
    ends = index + length - 1
    ok = ends < len(data)
    index, ends = index[ok], ends[ok]
    return index[data.episode[ends] == data.episode[index]]


def spaced_windows(data: Demonstrations, firsts: np.ndarray, every: int) -> np.ndarray:
    """Those of the windows starting at ``firsts`` that start 0, ``every``, 2 ``every``...
    steps into their episode."""
    start = np.searchsorted(data.episode, data.episode[firsts])  # each window's episode start
    return firsts[(firsts - start) % every == 0]


def engaged_windows(data: Demonstrations, firsts: np.ndarray, length: int) -> np.ndarray:
    """Those of the windows starting at ``firsts`` with a step where the teacher had an enemy
    in view (none where the demonstrations do not say)."""
    if data.engaged is None:
        return firsts[:0]
    count = np.concatenate([[0], np.cumsum(data.engaged, dtype=np.int64)])
    return firsts[count[firsts + length] > count[firsts]]


def _observations(data: Demonstrations, rows: np.ndarray) -> dict[str, torch.Tensor]:
    import torch

    obs = {
        "rgb": torch.from_numpy(data.rgb[rows]),
        "audio": torch.from_numpy(data.audio[rows].astype(np.float32)),
        "features": torch.from_numpy(data.features[rows]),
    }
    if data.objective is not None:
        obs["objective"] = torch.from_numpy(data.objective[rows])
    return obs


def window_memories(
    net, data: Demonstrations, firsts: np.ndarray, length: int, burn: int = 0
) -> torch.Tensor:
    """The memory each step of each window is acted on, built as acting builds it: (length *
    windows, span, code), time-major. Slot j of step t's memory (newest last) holds the detached
    code of the step ``span - j`` before it, or zeros where that step is before the window's
    ``burn`` steps of burn-in, before the episode or before the last memory clearing (episode
    start, respawn). ``burn = 0``: a window starts with an empty memory; ``burn = span``: with
    the memory acting had there. The codes are computed in one batch."""
    import torch

    span, n = net.cfg.memory_span, len(firsts)
    memory = net.initial_memory(n * length)
    encoded = np.arange(-burn, length - 1)  # offsets from a window's first step a memory holds
    if not span or not n or not len(encoded):
        return memory
    # The last clearing at or before each window step t, as an offset (-burn - 1: none seen).
    seen = np.arange(-burn, length)[:, None]
    region = firsts[None, :] + seen
    cleared = data.starts[np.maximum(region, 0)] & (region >= 0)
    last = np.maximum.accumulate(np.where(cleared, seen, -burn - 1), axis=0)[burn:]
    held = np.arange(length)[:, None] - span + np.arange(span)[None, :]  # (length, span)
    valid = (held[:, None, :] >= -burn) & (held[:, None, :] >= last[:, :, None])
    valid &= firsts[None, :, None] + held[:, None, :] >= 0
    rows = np.maximum(firsts[None, :] + encoded[:, None], 0).reshape(-1)
    with torch.no_grad():
        codes = net.memory_step(net.encode(_observations(data, rows)), len(rows))
        codes = codes.view(len(encoded), n, -1)
    index = torch.from_numpy(np.clip(held + burn, 0, len(encoded) - 1))
    past = codes[index].permute(0, 2, 1, 3)  # (length, windows, span, code)
    past = torch.where(torch.from_numpy(valid).unsqueeze(-1), past, 0.0)
    return past.reshape(length * n, span, -1)


def losses(net, data: Demonstrations, firsts: np.ndarray, cfg: ImitationConfig):
    """Cross-entropy of the teacher's actions (summed over branches, ``cfg.balance``'s
    class-balanced), value loss, the share of steps where the greedy action equals the
    teacher's on every branch, and each branch's plain cross-entropy."""
    import torch

    from hpsp.training.a3c.config import branch_indices
    from hpsp.training.a3c.losses import teacher_cross_entropy

    length = cfg.window_steps
    burn = net.cfg.memory_span if cfg.warm_memory else 0
    memory = window_memories(net, data, firsts, length, burn)
    rows = (firsts[None, :] + np.arange(length)[:, None]).reshape(-1)  # time-major
    out = net(_observations(data, rows), memory)
    actions = torch.from_numpy(data.actions[rows])
    ce = teacher_cross_entropy(out.logits, actions, branch_indices(cfg.balance))
    value = torch.nn.functional.mse_loss(out.value, torch.from_numpy(data.returns[rows]))
    greedy = torch.stack([logits.argmax(-1) for logits in out.logits], dim=1)
    agree = float((greedy == actions).all(dim=1).float().mean())
    with torch.no_grad():
        branches = [float(torch.nn.functional.cross_entropy(logits, actions[:, b]))
                    for b, logits in enumerate(out.logits)]  # fmt: skip
    return ce, value, agree, branches


def fit(net, data: Demonstrations, cfg: ImitationConfig, progress: bool = False) -> list[dict]:
    """Trains ``net`` on the demonstrations; one row of losses per epoch."""
    import torch

    from hpsp.training.progress import progress_bar

    episodes = sorted(set(data.episode.tolist()))
    held = set(cfg.held_out()) & set(episodes)
    train = windows(data, set(episodes) - held, cfg.window_steps)
    test = spaced_windows(data, windows(data, held, cfg.window_steps), cfg.held_out_every)
    if not len(train) or not len(test):
        raise ShortEpisodesError(
            f"the teacher's episodes ({len(data)} steps in {len(episodes)}) hold no window of "
            f"{cfg.window_steps} steps in both the training and the held-out ones: give more "
            "or longer episodes, or shorter windows"
        )
    # An aggregate's held-out rollout episodes alone too: the teacher's action in the states the
    # student reaches (an empty magazine, say) is what DAgger is for.
    parts = cfg.parts()
    own = held & set(parts[-1]) if len(parts) == 2 else set()
    own_test = windows(data, own, cfg.window_steps) if own != held else test[:0]
    own_test = spaced_windows(data, own_test, cfg.held_out_every)
    tests = {"held_out": test} | ({"held_out_rollout": own_test} if len(own_test) else {})
    # And the windows where the teacher saw an enemy: its aim, a percent of its steps.
    fights = engaged_windows(data, test, cfg.window_steps)
    tests |= {"held_out_engaged": fights} if len(fights) else {}
    engaged = engaged_windows(data, train, cfg.window_steps)
    focused = round(cfg.engaged_share * cfg.batch_windows) if len(engaged) else 0
    rng = np.random.default_rng(cfg.seed)
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.lr, eps=1e-5)
    per_epoch = max(1, len(train) // (cfg.batch_windows * cfg.window_steps))
    bar = progress_bar(
        total=cfg.epochs * per_epoch, unit="batch", desc="imitate", progress=progress
    )
    rows = []
    for epoch in range(cfg.epochs):
        net.train()
        sums = np.zeros(3)
        for _ in range(per_epoch):
            firsts = rng.choice(train, size=cfg.batch_windows - focused)
            if focused:
                firsts = np.concatenate([rng.choice(engaged, size=focused), firsts])
            ce, value, agree, _ = losses(net, data, firsts, cfg)
            optimizer.zero_grad()
            (ce + cfg.value_coef * value).backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            optimizer.step()
            sums += (float(ce.detach()), float(value.detach()), agree)
            bar.update(1)
            bar.set_postfix(ce=f"{float(ce.detach()):.3f}", agree=f"{agree:.2f}", refresh=False)
        net.eval()
        mean = sums / per_epoch
        row = {"epoch": epoch + 1, "train_cross_entropy": mean[0],
               "train_value_loss": mean[1], "train_agreement": mean[2],
               "train_engaged_windows": len(engaged)}  # fmt: skip
        for prefix, firsts in tests.items():
            row |= {f"{prefix}_{k}": v for k, v in evaluate_windows(net, data, firsts, cfg).items()}
        rows.append(row)
    bar.close()
    return rows


def evaluate_windows(net, data: Demonstrations, firsts: np.ndarray, cfg: ImitationConfig) -> dict:
    """The mean cross-entropy, whole-action agreement and each branch's cross-entropy over the
    windows starting at ``firsts``, without gradients."""
    import torch

    with torch.no_grad():
        chunks = [losses(net, data, chunk, cfg)
                  for chunk in np.array_split(firsts, max(1, len(firsts) // 64))]  # fmt: skip
    branches = np.mean([h[3] for h in chunks], axis=0)
    return {"cross_entropy": float(np.mean([float(h[0]) for h in chunks])),
            "agreement": float(np.mean([h[2] for h in chunks]))} | {
        name: float(v) for name, v in zip(ACTION_NAMES, branches, strict=True)}  # fmt: skip


def label_shares(data: Demonstrations, episodes: set[int], branches: list[int]) -> dict:
    """Each branch's share of each of its values among the teacher's labels in ``episodes``."""
    rows = np.isin(data.episode, list(episodes))
    return {b: np.bincount(data.actions[rows, b], minlength=ACTION_SIZES[b]) / max(rows.sum(), 1)
            for b in branches}  # fmt: skip


def correct_priors(net, shares: dict[int, np.ndarray], strength: float) -> None:
    """Logit adjustment (Menon et al., 2021): adds ``strength * log(share / largest share)`` to
    the policy head's bias of each branch in ``shares``, for the values the teacher took. A
    student trained class-balanced has learnt each value as if they were equally common; this
    gives back the teacher's base rates. A value the teacher never took is left as it is."""
    import torch

    with torch.no_grad():
        for b, share in shares.items():
            took = share > 0
            shift = np.zeros(len(share))
            shift[took] = strength * np.log(share[took] / share.max())
            net.policy[b].bias += torch.as_tensor(shift, dtype=net.policy[b].bias.dtype)


def plot_losses(rows: list[dict], path: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hpsp.training.figures import save_figure

    epochs = [r["epoch"] for r in rows]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4))
    left.plot(epochs, [r["train_cross_entropy"] for r in rows], label="training")
    left.plot(epochs, [r["held_out_cross_entropy"] for r in rows], label="held-out episodes")
    left.set(xlabel="epoch", ylabel="cross-entropy (sum over branches)")
    right.plot(epochs, [r["train_agreement"] for r in rows], label="training")
    right.plot(epochs, [r["held_out_agreement"] for r in rows], label="held-out episodes")
    right.set(xlabel="epoch", ylabel="greedy action = teacher's", ylim=(0, 1))
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, ("png", "svg"), DPI)


def imitate(cfg: ImitationConfig, out: str | Path, progress: bool = True) -> dict[str, Any]:
    """Demonstrates, trains, and writes ``out/``: config.json, imitation.pt, loss.csv and
    loss.png/svg. Returns the summary (steps, teacher kills, the last epoch's figures)."""
    from hpsp.agents.mdsl.policy import save_weights

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    net = student(cfg)
    # The demonstrations live on disk beside the run only while it trains on them.
    with tempfile.TemporaryDirectory(prefix=".demonstrations-", dir=out) as folder:
        data = demonstrate(cfg, folder, progress)
        rows = fit(net, data, cfg, progress)
        steps, kills = len(data), float(np.mean(data.kills))
        shares = {}
        if cfg.prior_correction:
            from hpsp.training.a3c.config import branch_indices

            trained = set(data.episode.tolist()) - set(cfg.held_out())
            shares = label_shares(data, trained, branch_indices(cfg.balance))
            correct_priors(net, shares, cfg.prior_correction)
        del data  # the memory maps, before their files go
    atomic_write_text(out / "config.json", json.dumps(dataclasses.asdict(cfg), indent=2) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(out / "loss.csv", buf.getvalue())
    plot_losses(rows, out / "loss.png")
    summary = {"steps": steps, "teacher_kills": kills} | rows[-1]
    summary |= {f"label_share_{ACTION_NAMES[b]}_{value}": float(v)
                for b, share in shares.items()
                for value, v in zip(ACTION_BRANCHES[b][1], share, strict=True)}  # fmt: skip
    save_weights(out / "imitation.pt", net, imitation=dataclasses.asdict(cfg),
                 summary={k: float(v) for k, v in summary.items()})  # fmt: skip
    return summary | {"weights": str(out / "imitation.pt")}
