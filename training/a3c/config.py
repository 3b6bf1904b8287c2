"""The A3C run's hyperparameters: one typed config, checked before any process starts."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated, Any

from hpsp.platform.env.spaces import ACTION_NAMES
from hpsp.platform.world.validation import Check, Where, build, validate_fields
from hpsp.training.specs import POSITIONAL, SCENARIO_HELP, SLOTS_HELP, Arg, SpecError

BRANCHES = Check(choices=ACTION_NAMES)  # a list of action branch names
ALGOS = ("a3c", "ppo")
ROLLOUT_STEPS = {"a3c": 5, "ppo": 32}  # n_steps where a run gives none
PPO_ONLY = ("epochs", "minibatches", "clip_ratio", "gae_lambda", "value_clip")


@dataclass(frozen=True)
class A3CConfig:
    """Everything a training run is made of, A3C's or PPO's (one table: the fields one
    algorithm alone reads are refused for the other); saved with the run and printed at its
    start.

    ``frames`` count simulation ticks (frame skip included), as the paper's figures do. The
    defaults are what learned fastest here (docs/learning/README.md): PPO (sooner than A3C at
    equal wall time on basic and ViZDoom's basic), 2 epochs of 4 minibatches over 32-step
    rollouts (A3C: 5 steps); Adam 3e-4 warmed up over 200 updates (RMSProp's first steps, with
    its statistics starting at zero, are ten times its learning rate, and wrecked arena runs
    within 30 updates), 8 environments per worker inferred together, gradients clipped at 40,
    one head over the paper's action combinations.
    """

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP + " with one learned slot"] = "basic"
    # Scenarios whose episodes are mixed with the scenario's (names or .toml paths): a worker's
    # environment k plays the k-th of [scenario, *mix], in turn, so every worker plays each.
    # They share the scenario's spaces and frame skip; the evaluations for best.pt play the
    # scenario alone.
    mix: Annotated[tuple[str, ...], Arg(metavar="SCENARIO[,SCENARIO]"),
                   "scenarios whose episodes a worker's environments play in turn with the "
                   "scenario's; best.pt's evaluations play the scenario"] = ()  # fmt: skip
    # A curriculum (assets/curricula/<name>.toml or a path): the scenarios the run trains in,
    # in stages, each until the learner's kills earn the next (training/a3c/curriculum.py); the
    # scenario is the one best.pt's evaluations play (the task the stages lead to).
    curriculum: Annotated[str, Arg(metavar="NAME"),
                          "train in a curriculum's stages (assets/curricula), each until its "
                          "kill rate earns the next; best.pt's evaluations play the "
                          "scenario"] = ""  # fmt: skip
    workers: Annotated[int, Check(1, 64), "worker processes"] = 2
    envs_per_worker: Annotated[int, Check(1, 64),
                               "environments each worker steps side by side, inferred "
                               "together"] = 8  # fmt: skip
    frames: Annotated[int, Check(1, 10**10), "ticks to train, frame skip counted"] = 1_000_000
    # A budget of wall time: runs compared per CPU-hour are given the same time, not frames.
    wall_time_s: Annotated[float, Check(0.0, 1e8),
                           "stop once the run has trained this many seconds of wall time, its "
                           "resumed sessions counted (0: the frames alone decide)"
                           ] = 0.0  # fmt: skip
    seed: Annotated[int, Check(0, 2**31 - 1), "the run's seed"] = 0
    # The learner: "a3c", the paper's (Algorithm 2: each worker's n-step rollout is one gradient
    # pushed into the shared model); "ppo", each worker's rollout learnt over several epochs of
    # minibatches with the clipped surrogate and GAE, every minibatch's gradient pushed as A3C
    # pushes its one. The options under "PPO" below are read by ppo only.
    # PPO by default: at equal wall time on two cores it learnt basic and ViZDoom's basic sooner
    # than A3C (docs/learning/README.md, the algo experiment).
    algo: Annotated[str, Check(choices=ALGOS), "the learner: ppo, or a3c (the paper's)"] = "ppo"
    n_steps: Annotated[int, Check(1, 1000),
                       "steps per rollout and environment (none: "
                       f"{', '.join(f'{v} for {k}' for k, v in ROLLOUT_STEPS.items())})"
                       ] | None = None  # fmt: skip
    gamma: Annotated[float, Check(0.0, 1.0), "discount"] = 0.99
    optimizer: Annotated[str, Check(choices=("rmsprop", "adam")), "the optimiser"] = "adam"
    lr: Annotated[float, Check(0.0, 1.0, low_open=True), "learning rate"] = 3e-4
    # The learning rate rises linearly over the first updates: Adam's and RMSProp's first
    # steps, before their statistics settle, are about the learning rate on every weight
    # whatever its gradient (ten times it for RMSProp), and collapsed the policy within 6.
    lr_warmup_updates: Annotated[
        int, Check(0, 10**6), "updates over which the learning rate rises to lr"
    ] = 200
    value_coef: Annotated[float, Check(0.0, 100.0), "value loss weight"] = 0.5
    entropy_coef: Annotated[float, Check(0.0, 10.0), "entropy bonus weight"] = 0.01
    # 40, the paper's: at 0.5 the updates whose batch held a kill (its value error dominating
    # the norm) were scaled down 14 to 57 times, and basic was not learnt in 400k frames; at 40
    # it was by 250k (the learning rate's warm-up keeps the first steps small).
    max_grad_norm: Annotated[
        float, Check(0.0, 1e6, low_open=True), "gradients clipped to this norm"
    ] = 40.0
    # PPO (algo "ppo" only; refused by name for a3c): each worker's rollout of n_steps steps
    # of its environments is learnt over `epochs` passes, each pass in `minibatches` random
    # minibatches; each sample keeps the memory it was acted on, so a minibatch needs no
    # sequence of its own.
    epochs: Annotated[int, Check(1, 100), "PPO: passes over each rollout"] = 2
    minibatches: Annotated[int, Check(1, 4096), "PPO: minibatches of each pass"] = 4
    clip_ratio: Annotated[float, Check(0.0, 1.0, low_open=True),
                          "PPO: the surrogate's clip, epsilon"] = 0.2  # fmt: skip
    gae_lambda: Annotated[float, Check(0.0, 1.0), "PPO: GAE's lambda"] = 0.95
    value_clip: Annotated[
        float, Check(0.0, 1e6), "PPO: the value kept within this of the old one (0 off)"
    ] = 0.0
    # How the policy acts: "combos", one categorical head over the paper's action combinations
    # (MDSL-A Table 5, spaces.DEFAULT_COMBOS), each played as its MultiDiscrete action; or
    # "branches", a head per branch of the MultiDiscrete action (every combination). Uniform
    # over the combinations, random play kills 0.25 targets an episode in basic, three times
    # what uniform branches kill (0.08: they look away, turn around and reload as often as
    # they fire), and the learner starts from there.
    actions: Annotated[str, Check(choices=("combos", "branches")),
                       "combos: one head over the paper's action combinations (Table 5); "
                       "branches: a head per action branch (kickstarting and init from an "
                       "imitation need it)"] = "combos"  # fmt: skip
    # The image encoder's convolutions (network.IMAGE_ENCODERS): the paper's, or IMPALA's
    # shallow one, a third of the multiply-adds (benchmarks/RESULTS.md has the frames it buys).
    image_encoder: Annotated[str, Check(choices=("paper", "small")),
                             "paper: MDSL-A Table 1's convolutions; small: IMPALA's shallow "
                             "ones, a third of the work"] = "paper"  # fmt: skip
    memory_steps: Annotated[int, Check(0, 32), "K, the steps remembered"] = 5
    memory_stride: Annotated[
        int, Check(1, 64), "steps between remembered ones (9: about a second apart)"
    ] = 1
    use_audio: Annotated[bool, "ablation: no audio input"] = True
    use_features: Annotated[bool, "ablation: no game features"] = True
    # Off: the scenario's route hint (its [observation] objective) left out of the inputs, the
    # objective lever's ablation. On, the inputs have it where the scenario gives it.
    use_objective: Annotated[bool, "ablation: no route hint where the scenario gives one"] = True
    # A new layout every so many episodes, 0 the scenario's layout_seed for all (the varied
    # layouts lever's ablation); None: the scenario's own regenerate_every.
    regenerate_every: Annotated[int, Check(0, 100_000),
                                "a new layout every N episodes, 0 the scenario's one for all "
                                "(none: the scenario's own)"] | None = None  # fmt: skip
    render: Annotated[bool, "zero images (smoke runs)"] = True
    init: Annotated[str, Arg(metavar="CKPT"),
                    "a checkpoint whose weights the run starts from (arena -> building; one "
                    "without the objective fits a run with it)"] = ""  # fmt: skip
    encoders: Annotated[
        str, Arg(metavar="DIR"), "encoders from an hpsp pretrain folder (Algorithm 1)"
    ] = ""
    freeze_encoders: Annotated[bool, "keep the pretrained encoders as they are (else "
                               "fine-tuned)"] = False  # fmt: skip
    checkpoint_every_frames: Annotated[int, Check(1, 10**10), "frames between checkpoints"] = (
        100_000
    )
    # Kept snapshots, weights only, one every so many frames in snapshots/ (latest.pt and
    # previous.pt are overwritten): a policy of any point of the run can be evaluated later.
    keep_every_frames: Annotated[int, Check(0, 10**10), "frames between snapshots kept in "
                                 "snapshots/frames-N.pt, weights only (0: none)"] = 0  # fmt: skip
    # best.pt: episodes on seeds of their own every so many frames and at the end, the policy
    # acting as eval_mode says: "sample" draws each action from the policy, as it was trained
    # to act; "greedy" takes each head's likeliest, which for a policy not yet sure of itself
    # can be one action over and over (standing still where "none" is likeliest).
    eval_every_frames: Annotated[
        int, Check(1, 10**10), "frames between evaluations for best.pt"
    ] = 250_000
    eval_episodes: Annotated[int, Check(0, 1000), "episodes an evaluation plays, 0 none"] = 3
    eval_mode: Annotated[
        str, Check(choices=("sample", "greedy")), "how the policy acts in evaluations"
    ] = "sample"
    # Kickstarting (a warm start that fades out): a teacher policy (a policy name, such as the
    # FSM clearer, which reads its own Perception) is asked what it would do in every state the
    # learner visits, and the learner's loss gets the cross-entropy of that action, weighted
    # kickstart_coef at the start and fading linearly to kickstart_floor over kickstart_frames,
    # where it stays. "" is off. kickstart_balance names action branches (weapon) whose
    # teacher's labels are class-balanced in the term: each value the teacher took in a batch
    # counts as much as any other, so a rare one (attack) is not outvoted. kickstart_branches
    # names the branches the teacher teaches (none named: all of them): the others are left to
    # the return alone.
    kickstart_teacher: Annotated[
        str,
        Arg(metavar="POLICY"),
        "kickstarting: a policy (fsm-clearer) whose action in each "
        "state the learner visits is learnt alongside the return",
    ] = ""
    kickstart_coef: Annotated[
        float, Check(0.0, 100.0), "kickstarting: the teacher's weight in the loss at the start"
    ] = 1.0
    kickstart_frames: Annotated[int, Check(1, 10**10),
                                "kickstarting: frames over which that weight fades to the "
                                "floor"] = 2_000_000  # fmt: skip
    kickstart_floor: Annotated[
        float, Check(0.0, 100.0), "kickstarting: the weight it fades to and keeps"
    ] = 0.0
    kickstart_balance: Annotated[tuple[str, ...], BRANCHES, Arg(metavar="BRANCH[,BRANCH]"),
                                 "kickstarting: action branches (weapon) whose teacher's values "
                                 "count alike however rare"] = ()  # fmt: skip
    kickstart_branches: Annotated[tuple[str, ...], BRANCHES, Arg(metavar="BRANCH[,BRANCH]"),
                                  "kickstarting: the action branches the teacher teaches "
                                  "(move,turn; the others are left to the return; none named: "
                                  "all)"] = ()  # fmt: skip
    # The other slots' policies, as `hpsp run --slot` gives them ({"red": "fsm-defender:normal"}):
    # the opponents the learner trains against where the scenario's own are not the ones wanted.
    slots: Annotated[dict[str, str], Arg(metavar="SLOT=POLICY"),
                     SLOTS_HELP + ": the opponents to train against"] = dataclasses.field(
                         default_factory=dict)  # fmt: skip
    # Reward weights over the scenario's [rewards] table ({"timeout": -2.0}): reward shaping
    # without a scenario file of its own.
    rewards: Annotated[dict[str, float], Arg(metavar="TERM=WEIGHT"),
                       "weigh a reward term other than the scenario's [rewards] table does "
                       "(timeout=-2: running out of time charged as a failed mission; "
                       "repeatable)"] = dataclasses.field(default_factory=dict)  # fmt: skip

    def __post_init__(self):
        validate_fields(self, Where("A3CConfig"))
        if self.freeze_encoders and not self.encoders:
            raise SpecError("freeze_encoders", "give the pretrained encoders (encoders DIR)")
        if self.encoders and self.image_encoder != "paper":
            raise SpecError(
                "image_encoder",
                "pretrained encoders (encoders DIR) are the "
                f"paper's; this run's image_encoder is '{self.image_encoder}'",
            )
        if self.kickstart_floor > self.kickstart_coef:
            raise ValueError(
                f"A3CConfig: parameter 'kickstart_floor' ({self.kickstart_floor:g}) must not "
                f"exceed kickstart_coef ({self.kickstart_coef:g})"
            )
        _check_rewards(self.rewards)
        if self.curriculum and self.mix:
            raise SpecError("curriculum", "a run trains in a curriculum's stages or in a mix of "
                            "scenarios, not both")  # fmt: skip
        if self.algo != "ppo":
            for name in PPO_ONLY:
                if getattr(self, name) != _DEFAULTS[name]:
                    raise SpecError(name, f"is read by algo ppo only; this run's algo is "
                                    f"'{self.algo}'")  # fmt: skip
        elif self.minibatches > rollout_steps(self) * self.envs_per_worker:
            raise SpecError("minibatches", f"{self.minibatches} minibatches of a rollout of "
                            f"{rollout_steps(self)} steps of {self.envs_per_worker} "
                            "environments leave some empty")  # fmt: skip
        if self.kickstart_teacher and self.actions == "combos":
            raise ValueError(
                "A3CConfig: parameter 'kickstart_teacher' needs actions 'branches': a teacher's "
                "actions are MultiDiscrete, not one of the paper's combinations"
            )
        scenarios = run_scenarios(self)
        if len(scenarios) > self.envs_per_worker:
            raise ValueError(
                f"A3CConfig: parameter 'mix' gives {len(scenarios)} scenarios for "
                f"envs_per_worker {self.envs_per_worker}: a worker plays each in an environment "
                "of its own"
            )
        named = [("kickstart_teacher", self.kickstart_teacher)] if self.kickstart_teacher else []
        check_policy_names("A3CConfig", named + [("slots", p) for p in self.slots.values()])

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(A3CConfig)}


def rollout_steps(cfg: A3CConfig) -> int:
    """The steps of a rollout of each environment: n_steps, or the algorithm's own."""
    return cfg.n_steps or ROLLOUT_STEPS[cfg.algo]


def check_scenarios(cfg: A3CConfig) -> None:
    """Refuses, naming the field, a scenario (or a mixed one) that cannot be loaded with the
    run's slots or that has other than one learned slot: the checks that need the scenario."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.specs import SpecError, refuse

    with refuse("scenario", ScenarioError):
        load_scenario(cfg.scenario)
    stages = ()
    if cfg.curriculum:
        from hpsp.training.a3c.curriculum import load_curriculum

        with refuse("curriculum", ValueError):
            stages = load_curriculum(cfg.curriculum).scenarios
    named = [("scenario", cfg.scenario)] + [("mix", m) for m in cfg.mix]
    for field, name in named + [("curriculum", s) for s in stages]:
        with refuse("slots" if field == "scenario" else field, ScenarioError):
            learned = load_scenario(name, policies=cfg.slots).learned_slots
        if len(learned) != 1:
            raise SpecError(field, f"'{name}' has {len(learned)} learned slots; training drives "
                            "exactly one")  # fmt: skip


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
        "algo": "a3c",
        "optimizer": "rmsprop",
        "lr": 1e-5,
        "n_steps": 20,
        "envs_per_worker": 1,
        "max_grad_norm": 40.0,
    },
}


def kickstart_balanced_branches(cfg: A3CConfig) -> tuple[int, ...]:
    """The indices of the action branches kickstart_balance names."""
    return branch_indices(cfg.kickstart_balance)


def stage_scenarios(cfg: A3CConfig, stage: int = 0) -> tuple[str, ...]:
    """The scenarios a worker's environments play, in turn, in the curriculum's ``stage``
    (its one scenario), or without a curriculum the run's (``run_scenarios``)."""
    if not cfg.curriculum:
        return run_scenarios(cfg)
    from hpsp.training.a3c.curriculum import load_curriculum

    return (load_curriculum(cfg.curriculum).stages[stage].scenario,)


def run_scenarios(cfg: A3CConfig) -> tuple[str, ...]:
    """The scenarios a run's environments play, in turn: its scenario, then its mix's;
    ValueError, naming 'mix', for an empty or repeated entry."""
    scenarios = (cfg.scenario, *cfg.mix)
    if "" in cfg.mix or len(set(scenarios)) < len(scenarios):
        raise ValueError(
            f"A3CConfig: parameter 'mix' must name scenarios other than '{cfg.scenario}', each "
            f"once; got {list(cfg.mix)}"
        )
    return scenarios


def kickstart_taught_branches(cfg: A3CConfig) -> tuple[int, ...] | None:
    """The indices of the action branches the teacher teaches (None: every branch)."""
    return branch_indices(cfg.kickstart_branches) or None


def branch_indices(names: tuple[str, ...]) -> tuple[int, ...]:
    """The indices of action branch names (("weapon", "move")), which a spec's Check has
    checked."""
    return tuple(ACTION_NAMES.index(n) for n in names)


def kickstart_weight(cfg: A3CConfig, frames: int) -> float:
    """The teacher's weight in the loss after ``frames``: kickstart_coef fading linearly to
    kickstart_floor over kickstart_frames (0 without a teacher)."""
    if not cfg.kickstart_teacher:
        return 0.0
    faded = min(1.0, frames / cfg.kickstart_frames)
    return cfg.kickstart_coef + (cfg.kickstart_floor - cfg.kickstart_coef) * faded


# Fields renamed since runs began: a run saved before is resumed under the new names.
FORMER_FIELDS = {"policies": "slots"}
LISTS = ("mix", "kickstart_balance", "kickstart_branches")  # once comma separated strings


def saved_config(values: dict[str, Any]) -> A3CConfig:
    """The config a run saved (its config.json, its checkpoints'), in today's fields."""
    values = {FORMER_FIELDS.get(k, k): v for k, v in values.items()}
    values.setdefault("algo", "a3c")  # saved before there was a choice: A3C's
    for key in LISTS:
        if isinstance(values.get(key), str):
            values[key] = tuple(n.strip() for n in values[key].split(",") if n.strip())
    return A3CConfig(**values)


def make_config(preset: str | None = None, **values: Any) -> A3CConfig:
    """A config from an optional named preset and explicit values (which win)."""
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}'; presets: {sorted(PRESETS)}")
    return A3CConfig(**(PRESETS.get(preset, {}) | values))
