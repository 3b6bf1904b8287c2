"""The A3C run's hyperparameters: one typed config, checked before any process starts."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated, Any

from hpsp.platform.world.validation import Check, Where, build, validate_fields


@dataclass(frozen=True)
class A3CConfig:
    """Everything a training run is made of; saved with the run and printed at its start.

    ``frames`` count simulation ticks (frame skip included), as the paper's figures do. The
    defaults are what learned fastest here (docs/learning/README.md): Adam 3e-4 warmed up over
    200 updates (RMSProp's first steps, with its statistics starting at zero, are ten times its
    learning rate, and wrecked arena runs within 30 updates), 8 environments per worker
    inferred together, 5-step rollouts, gradients clipped at 40, one head over the paper's
    action combinations.
    """

    scenario: str = "basic"
    # Scenarios whose episodes are mixed with the scenario's ("" none; comma separated names or
    # .toml paths): a worker's environment k plays the k-th of [scenario, *mix], in turn, so
    # every worker plays each. They share the scenario's spaces and frame skip; the
    # evaluations for best.pt play the scenario alone.
    mix: str = ""
    workers: Annotated[int, Check(1, 64)] = 2
    envs_per_worker: Annotated[int, Check(1, 64)] = 8  # stepped side by side, inferred together
    frames: Annotated[int, Check(1, 10**10)] = 1_000_000
    seed: Annotated[int, Check(0, 2**31 - 1)] = 0
    n_steps: Annotated[int, Check(1, 1000)] = 5
    gamma: Annotated[float, Check(0.0, 1.0)] = 0.99
    optimizer: Annotated[str, Check(choices=("rmsprop", "adam"))] = "adam"
    lr: Annotated[float, Check(0.0, 1.0, low_open=True)] = 3e-4
    # The learning rate rises linearly over the first updates: Adam's and RMSProp's first
    # steps, before their statistics settle, are about the learning rate on every weight
    # whatever its gradient (ten times it for RMSProp), and collapsed the policy within 6.
    lr_warmup_updates: Annotated[int, Check(0, 10**6)] = 200
    value_coef: Annotated[float, Check(0.0, 100.0)] = 0.5
    entropy_coef: Annotated[float, Check(0.0, 10.0)] = 0.01
    # 40, the paper's: at 0.5 the updates whose batch held a kill (its value error dominating
    # the norm) were scaled down 14 to 57 times, and basic was not learnt in 400k frames; at 40
    # it was by 250k (the learning rate's warm-up keeps the first steps small).
    max_grad_norm: Annotated[float, Check(0.0, 1e6, low_open=True)] = 40.0
    # How the policy acts: "combos", one categorical head over the paper's action combinations
    # (MDSL-A Table 5, spaces.DEFAULT_COMBOS), each played as its MultiDiscrete action; or
    # "branches", a head per branch of the MultiDiscrete action (every combination). Uniform
    # over the combinations, random play kills 0.25 targets an episode in basic, three times
    # what uniform branches kill (0.08: they look away, turn around and reload as often as
    # they fire), and the learner starts from there.
    actions: Annotated[str, Check(choices=("combos", "branches"))] = "combos"
    memory_steps: Annotated[int, Check(0, 32)] = 5
    memory_stride: Annotated[int, Check(1, 64)] = 1
    use_audio: bool = True
    use_features: bool = True
    # Off: the scenario's route hint (its [observation] objective) left out of the inputs, the
    # objective lever's ablation. On, the inputs have it where the scenario gives it.
    use_objective: bool = True
    # A new layout every so many episodes, 0 the scenario's layout_seed for all (the varied
    # layouts lever's ablation); None: the scenario's own regenerate_every.
    regenerate_every: Annotated[int, Check(0, 100_000)] | None = None
    render: bool = True  # off: zero images (fast smoke runs)
    init: str = ""  # a checkpoint whose weights the run starts from (arena -> building)
    encoders: str = ""  # an hpsp pretrain folder (or its encoders.pt) the encoders start from
    freeze_encoders: bool = False  # pretrained encoders kept as they are (else fine-tuned)
    checkpoint_every_frames: Annotated[int, Check(1, 10**10)] = 100_000
    # best.pt: episodes on seeds of their own every so many frames and at the end, the policy
    # acting as eval_mode says: "sample" draws each action from the policy, as it was trained
    # to act; "greedy" takes each head's likeliest, which for a policy not yet sure of itself
    # can be one action over and over (standing still where "none" is likeliest).
    eval_every_frames: Annotated[int, Check(1, 10**10)] = 250_000
    eval_episodes: Annotated[int, Check(0, 1000)] = 3
    eval_mode: Annotated[str, Check(choices=("sample", "greedy"))] = "sample"
    # Kickstarting (a warm start that fades out): a teacher policy (a policy name, such as the
    # FSM clearer, which reads its own Perception) is asked what it would do in every state the
    # learner visits, and the learner's loss gets the cross-entropy of that action, weighted
    # kickstart_coef at the start and fading linearly to kickstart_floor over kickstart_frames,
    # where it stays. "" is off. kickstart_balance names action branches ("weapon", comma
    # separated) whose teacher's labels are class-balanced in the term: each value the teacher
    # took in a batch counts as much as any other, so a rare one (attack) is not outvoted.
    # kickstart_branches names the branches the teacher teaches ("" all of them): the others
    # are left to the return alone.
    kickstart_teacher: str = ""
    kickstart_coef: Annotated[float, Check(0.0, 100.0)] = 1.0
    kickstart_frames: Annotated[int, Check(1, 10**10)] = 2_000_000
    kickstart_floor: Annotated[float, Check(0.0, 100.0)] = 0.0
    kickstart_balance: str = ""
    kickstart_branches: str = ""
    # The other slots' policies, as `hpsp run --slot` gives them ({"red": "fsm-defender:normal"}):
    # the opponents the learner trains against where the scenario's own are not the ones wanted.
    policies: dict = dataclasses.field(default_factory=dict)
    # Reward weights over the scenario's [rewards] table ({"timeout": -2.0}): reward shaping
    # without a scenario file of its own.
    rewards: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        validate_fields(self, Where("A3CConfig"))
        if self.kickstart_floor > self.kickstart_coef:
            raise ValueError(
                f"A3CConfig: parameter 'kickstart_floor' ({self.kickstart_floor:g}) must not "
                f"exceed kickstart_coef ({self.kickstart_coef:g})"
            )
        _check_rewards(self.rewards)
        if self.kickstart_teacher and self.actions == "combos":
            raise ValueError(
                "A3CConfig: parameter 'kickstart_teacher' needs actions 'branches': a teacher's "
                "actions are MultiDiscrete, not one of the paper's combinations"
            )
        kickstart_balanced_branches(self)
        kickstart_taught_branches(self)
        scenarios = run_scenarios(self)
        if len(scenarios) > self.envs_per_worker:
            raise ValueError(
                f"A3CConfig: parameter 'mix' gives {len(scenarios)} scenarios for "
                f"envs_per_worker {self.envs_per_worker}: a worker plays each in an environment "
                "of its own"
            )
        named = [("kickstart_teacher", self.kickstart_teacher)] if self.kickstart_teacher else []
        check_policy_names("A3CConfig", named + [("policies", p) for p in self.policies.values()])

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def check_policy_names(owner: str, named: list[tuple[str, Any]]) -> None:
    """Refuses a (parameter, policy) pair whose policy is no policy kind, naming the parameter."""
    if not named:
        return
    from hpsp.platform.env.policies import available_policies

    kinds = available_policies()
    for key, policy in named:
        if not isinstance(policy, str) or policy.partition(":")[0] not in kinds:
            raise ValueError(f"{owner}: parameter '{key}' must be a policy of {kinds}, got "
                             f"'{policy}'")  # fmt: skip


def _check_rewards(rewards: dict) -> None:
    """Refuses a reward override as a scenario's [rewards] table is refused: an unknown term,
    a weight that is no finite number."""
    from hpsp.platform.env.scenario import RewardWeights

    try:
        build(RewardWeights, rewards, Where("rewards", "term"))
    except ValueError as e:
        raise ValueError(f"A3CConfig: parameter 'rewards' takes {{term: weight}}: {e}") from None


PRESETS: dict[str, dict[str, Any]] = {
    # MDSL-A section 5: RMSProp, learning rate 1e-5 (chosen there by grid search), with the
    # A3C paper's 20-step rollouts on one environment per worker and clipping at 40.
    "paper": {
        "optimizer": "rmsprop",
        "lr": 1e-5,
        "n_steps": 20,
        "envs_per_worker": 1,
        "max_grad_norm": 40.0,
    },
}


def kickstart_balanced_branches(cfg: A3CConfig) -> tuple[int, ...]:
    """The indices of the action branches kickstart_balance names; ValueError names an unknown
    one."""
    return branch_indices(cfg.kickstart_balance, "A3CConfig: parameter 'kickstart_balance'")


def run_scenarios(cfg: A3CConfig) -> tuple[str, ...]:
    """The scenarios a run's environments play, in turn: its scenario, then its mix's;
    ValueError, naming 'mix', for an empty or repeated entry."""
    if not cfg.mix.strip():
        return (cfg.scenario,)
    mixed = [m.strip() for m in cfg.mix.split(",")]
    scenarios = (cfg.scenario, *mixed)
    if "" in mixed or len(set(scenarios)) < len(scenarios):
        raise ValueError(
            f"A3CConfig: parameter 'mix' must name scenarios other than '{cfg.scenario}', each "
            f"once, comma separated; got '{cfg.mix}'"
        )
    return scenarios


def kickstart_taught_branches(cfg: A3CConfig) -> tuple[int, ...] | None:
    """The indices of the action branches the teacher teaches (None: every branch);
    ValueError names an unknown one."""
    taught = branch_indices(cfg.kickstart_branches, "A3CConfig: parameter 'kickstart_branches'")
    return taught or None


def branch_indices(names: str, parameter: str) -> tuple[int, ...]:
    """The indices of comma-separated action branch names ("weapon,move"); ValueError, naming
    ``parameter``, for an unknown one."""
    from hpsp.platform.env.spaces import ACTION_NAMES

    listed = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in listed if n not in ACTION_NAMES]
    if unknown:
        raise ValueError(
            f"{parameter} names no action branch: {unknown}; branches: {list(ACTION_NAMES)}"
        )
    return tuple(ACTION_NAMES.index(n) for n in listed)


def kickstart_weight(cfg: A3CConfig, frames: int) -> float:
    """The teacher's weight in the loss after ``frames``: kickstart_coef fading linearly to
    kickstart_floor over kickstart_frames (0 without a teacher)."""
    if not cfg.kickstart_teacher:
        return 0.0
    faded = min(1.0, frames / cfg.kickstart_frames)
    return cfg.kickstart_coef + (cfg.kickstart_floor - cfg.kickstart_coef) * faded


def make_config(preset: str | None = None, **values: Any) -> A3CConfig:
    """A config from an optional named preset and explicit values (which win)."""
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}'; presets: {sorted(PRESETS)}")
    return A3CConfig(**(PRESETS.get(preset, {}) | values))
