"""What a training run is made of: its environments, its network, and the evaluation episodes
that pick ``best.pt``.

A run's environments play its scenario and its mix's, in turn (``make_env``, ``run_envs``,
which refuses a mix whose spaces or frame skip differ from the scenario's; ``scenario_env``, one
scenario's). Its network takes its shape from the environment's spaces and the run's choices,
a ``NetworkSpec`` (``network_config``), its weights from an init checkpoint and pretrained
encoders where the spec names them (``initial_network``); a worker's copy is ``local_network``.
Nothing here depends on how the workers run or on the algorithm that trains them.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig, load_matching
from hpsp.agents.mdsl.policy import load_network
from hpsp.training.a3c.config import A3CConfig, run_scenarios, stage_scenarios

# Greedy evaluation episodes for best.pt are seeded here; training episodes draw theirs at random.
EVAL_SEED = 2_000_000_000


def make_env(cfg: A3CConfig, index: int = 0, stage: int | None = None):
    """A worker's environment ``index``: it plays the index-th of the run's scenarios, in turn
    (the scenario, then its mix's), or the curriculum's ``stage`` (None: the run's scenario,
    as evaluations play it)."""
    scenarios = run_scenarios(cfg) if stage is None else stage_scenarios(cfg, stage)
    return scenario_env(scenarios[index % len(scenarios)], render=cfg.render, audio=cfg.use_audio,
                        policies=cfg.slots, rewards=cfg.rewards,
                        regenerate_every=cfg.regenerate_every)  # fmt: skip


def scenario_env(
    scenario: str,
    *,
    render: bool = True,
    audio: bool = True,
    policies: dict | None = None,
    rewards: dict | None = None,
    regenerate_every: int | None = None,
):
    """The Gymnasium environment of ``scenario`` (a name or a .toml path) as a run plays it:
    the other slots' ``policies`` and the ``rewards`` weights over the scenario's own, a new
    layout every ``regenerate_every`` episodes (None: the scenario's own)."""
    from hpsp.platform.env.gym_env import HpspEnv

    return HpspEnv(scenario, render=render, audio=audio, policies=policies or {},
                   rewards=rewards or {},
                   **({} if regenerate_every is None
                      else {"regenerate_every": regenerate_every}))  # fmt: skip


@contextlib.contextmanager
def run_envs(cfg: A3CConfig) -> Iterator[list]:
    """One environment of each of the run's scenarios, the scenario's first (then its mix's, or
    each of its curriculum's stages), closed on leaving; ValueError, naming 'mix' or
    'curriculum', where a scenario's spaces or frame skip are not the scenario's (one network
    acts in all of them, and the frames are counted alike)."""
    envs = [make_env(cfg, k) for k in range(len(run_scenarios(cfg)))]
    try:
        if cfg.curriculum:
            from hpsp.training.a3c.curriculum import load_curriculum

            for stage in range(len(load_curriculum(cfg.curriculum).stages)):
                envs.append(make_env(cfg, 0, stage))
        _check_mix(envs, "curriculum" if cfg.curriculum else "mix")
        yield envs
    finally:
        for env in envs:
            env.close()


def _check_mix(envs: list, field: str) -> None:
    first = envs[0].unwrapped
    for env in envs[1:]:
        env = env.unwrapped
        for what, a, b in (
            ("observation space", first.observation_space, env.observation_space),
            ("action space", first.action_space, env.action_space),
            ("frame skip", first.scenario.frame_skip, env.scenario.frame_skip),
            # The same keys everywhere, but the network reads the objective only with the hint.
            (
                "route hint (objective)",
                first.scenario.observation.objective,
                env.scenario.observation.objective,
            ),
        ):
            if a != b:
                differ = (
                    sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
                    if hasattr(a, "keys") and hasattr(b, "keys")
                    else f"{b} against {a}"
                )
                raise ValueError(
                    f"A3CConfig: parameter '{field}': scenario '{env.scenario.name}' has another "
                    f"{what} than '{first.scenario.name}' (differing: {differ})"
                )


@dataclass(frozen=True)
class NetworkSpec:
    """A run's choices for its network, besides what the environment's spaces give: how it
    acts ("combos", one head over the paper's combinations, or "branches", a head per action
    branch), its memory, the inputs it reads (one switched off is left out), and where its
    weights start: ``init``, a checkpoint; ``encoders``, an hpsp pretrain folder or its
    encoders.pt, kept as they are with ``freeze_encoders``. The defaults are ``A3CConfig``'s."""

    actions: str = "combos"
    image_encoder: str = "paper"
    memory_steps: int = 5
    memory_stride: int = 1
    use_audio: bool = True
    use_features: bool = True
    use_objective: bool = True
    init: str = ""
    encoders: str = ""
    freeze_encoders: bool = False

    @classmethod
    def of(cls, cfg: Any) -> NetworkSpec:
        """The spec a run's config (``A3CConfig``) gives: its fields of the same names."""
        return cls(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cls)})


def network_config(spec: NetworkSpec, env) -> NetworkConfig:
    """The network's shape from the environment's spaces and the run's choices: it reads
    every key the observation has but those switched off, and the objective only where the
    scenario gives the route hint (elsewhere it is "no room left" at every step: no input)."""
    from hpsp.platform.env.features import FEATURE_SCALES
    from hpsp.platform.env.spaces import DEFAULT_COMBOS, OBJECTIVE_SCALES, combo_table

    space = env.observation_space
    # Off, the objective's fields keep their defaults: older checkpoints compare equal (--init).
    objective = (
        {"use_objective": True, "n_objective": space["objective"].shape[0],
         "objective_scales": tuple(float(s) for s in OBJECTIVE_SCALES)}
        if spec.use_objective and "objective" in space.spaces and _route_hint(env)
        else {}
    )  # fmt: skip
    return NetworkConfig(
        image_size=space["rgb"].shape[0],
        image_encoder=spec.image_encoder,
        audio_samples=space["audio"].shape[1],
        memory_steps=spec.memory_steps,
        memory_stride=spec.memory_stride,
        use_audio=spec.use_audio,
        use_features=spec.use_features,
        n_features=space["features"].shape[0],
        feature_scales=tuple(float(s) for s in FEATURE_SCALES),
        action_sizes=tuple(int(n) for n in env.action_space.nvec),
        categorical_actions=len(DEFAULT_COMBOS) if spec.actions == "combos" else 0,
        combos=tuple(map(tuple, combo_table().tolist())) if spec.actions == "combos" else (),
        action_mask=action_mask(spec.actions, _scenario_actions(env)),
        **objective,
    )


def _scenario(env):
    """An hpsp environment's scenario; None for anything that only has the spaces (RLlib hands
    its module the spaces alone)."""
    return getattr(getattr(env, "unwrapped", None), "scenario", None)


def _route_hint(env) -> bool:
    """Whether the environment's scenario gives the route hint (True without a scenario)."""
    scenario = _scenario(env)
    return scenario is None or scenario.observation.objective


def _scenario_actions(env) -> dict:
    """The ``[actions]`` table of the environment's scenario ({} without one)."""
    scenario = _scenario(env)
    return scenario.actions if scenario is not None else {}


def action_mask(actions: str, available: dict) -> tuple[bool, ...]:
    """Which of the policy's outputs may be picked in a scenario whose ``[actions]`` table is
    ``available`` (empty: every one): a combination whose every value acts; a branch's value
    that acts. ``actions`` is the config's, "combos" or "branches"."""
    from hpsp.platform.env.spaces import available_values, combo_table

    acting = available_values(available)
    if acting is None:
        return ()
    if actions == "branches":
        return tuple(bool(ok) for branch in acting for ok in branch)
    return tuple(all(acting[b][v] for b, v in enumerate(row)) for row in combo_table().tolist())


def encoders_file(encoders: str | Path) -> Path:
    """The encoders.pt that ``encoders`` (an hpsp pretrain folder, or the file) names."""
    path = Path(encoders)
    return path / "encoders.pt" if path.is_dir() else path


# Network fields a run may change from its init checkpoint's: the key set (the weights load key by
# key, ``load_matching``: an extra encoder starts fresh), the memory's stride (every weight
# keeps its shape; the memory layer then reads steps further apart, and learns to) and the
# actions the scenario has (``action_mask``: the run's own scenario's).
KEY_FIELDS = ("use_audio", "use_features", "use_objective", "n_objective", "objective_scales")
FREE_FIELDS = (*KEY_FIELDS, "memory_stride", "action_mask")


def initial_network(spec: NetworkSpec, env) -> MemoryDecisionNetwork:
    """A fresh network of the run's shape, with the weights of ``spec.init`` when it names a
    checkpoint (one of another key set or ``memory_stride`` fits: ``FREE_FIELDS``), then the
    pretrained encoders of ``spec.encoders`` (ValueError when either was made for another
    shape)."""
    from hpsp.agents.mdsl.autoencoder import freeze_encoders, load_encoders

    net = MemoryDecisionNetwork(network_config(spec, env))
    if spec.init:
        source = load_network(spec.init)
        theirs, ours = dataclasses.asdict(source.cfg), dataclasses.asdict(net.cfg)
        theirs |= {k: ours[k] for k in FREE_FIELDS}
        if bool(theirs["categorical_actions"]) != bool(ours["categorical_actions"]):
            heads = "combos" if theirs["categorical_actions"] else "branches"
            raise ValueError(f"init checkpoint '{spec.init}' acts with actions '{heads}', this "
                             f"run with '{spec.actions}': give actions '{heads}'")  # fmt: skip
        if theirs != ours:
            diff = ", ".join(f"{k} {theirs[k]} (this run {ours[k]})"
                             for k in ours if theirs[k] != ours[k])  # fmt: skip
            raise ValueError(f"init checkpoint '{spec.init}' has another network: {diff}")
        load_matching(net, source.state_dict())
    if spec.encoders:
        load_encoders(net, encoders_file(spec.encoders))
    return freeze_encoders(net) if spec.freeze_encoders else net


def local_network(net_cfg: NetworkConfig, *, freeze_encoders: bool) -> MemoryDecisionNetwork:
    """A worker's copy: the global model's shape, its encoders frozen when the run's are (a
    pulled state dict does not carry ``requires_grad``)."""
    from hpsp.agents.mdsl.autoencoder import freeze_encoders as freeze

    net = MemoryDecisionNetwork(net_cfg)
    return freeze(net) if freeze_encoders else net


def worker_seed(seed: int, rank: int, incarnation: int) -> int:
    """The seed of a worker's ``incarnation``-th process: apart for every rank and restart."""
    return int(np.random.SeedSequence([seed, rank, incarnation]).generate_state(1)[0])


def evaluate(net: MemoryDecisionNetwork, cfg: A3CConfig, episodes: int) -> dict[str, Any]:
    """Mean return and kills of ``episodes`` episodes on the evaluation seeds, the policy acting
    as ``cfg.eval_mode`` says (each sampled episode's draws seeded by its seed)."""
    from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor

    local = MemoryDecisionNetwork(net.cfg)
    local.load_state_dict(net.state_dict())
    policy = MemoryPolicy(NetworkActor(local.eval(), cfg.eval_mode))
    env = make_env(cfg)
    returns, kills = [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=EVAL_SEED + k)
            policy.reset(EVAL_SEED + k)
            total, done, info = 0.0, False, {}
            while not done:
                obs, reward, term, trunc, info = env.step(policy.act(obs))
                total += float(reward)
                done = term or trunc
                if info.get("died") or info.get("respawned"):
                    policy.forget()
            returns.append(total)
            kills.append(float(info.get("metrics", {}).get("kills", 0)))
    finally:
        env.close()
    return {"return": float(np.mean(returns)), "kills": float(np.mean(kills)),
            "mode": cfg.eval_mode}  # fmt: skip
