"""RLlib's PPO trains hpsp's learned slots against the scenario's FSM agents (docs/rllib.md).

    pip install -e '.[rllib]'
    python examples/rllib_ppo.py --scenario arena-easy --iterations 5 --out runs/rllib-ppo

hpsp's PettingZoo ParallelEnv is registered with RLlib through its ``ParallelPettingZooEnv``
wrapper. Every learned slot of the scenario maps to one RLlib policy (``learner``); the other
slots (FSM opponents, scripted or random bots) keep running inside the env on their own
policies, so RLlib never sees them. The policy is the paper's network without its memory
(``MemoryDecisionNetwork`` with K = 0) wrapped as an RLModule: it sees what hpsp's own agent
sees (pixels, stereo sound, game features) and nothing of the simulator's state. The local
cluster is hpsp's ``init_ray`` (loopback only, no dashboard).
"""

from __future__ import annotations

# Before ray: RLlib imports mujoco (through dm_control), and MUJOCO_GL must be set before that.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import argparse
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.columns import Columns
from ray.rllib.core.distribution.torch.torch_distribution import TorchMultiCategorical
from ray.rllib.core.rl_module.apis import ValueFunctionAPI
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.core.rl_module.torch import TorchRLModule
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from hpsp.agents.mdsl.network import MemoryDecisionNetwork
from hpsp.platform.env.parallel import parallel_env
from hpsp.platform.env.remote import init_ray
from hpsp.platform.env.scenario import ScenarioError, load_scenario
from hpsp.platform.world.validation import check_number
from hpsp.training.a3c.setup import NetworkSpec, network_config
from hpsp.training.specs import new_output_folder

ENV_NAME = "hpsp_parallel"
POLICY = "learner"  # the one RLlib policy every learned slot maps to
CHECKPOINT = "checkpoint"  # the folder under --out that Algorithm.save_to_path writes
# The episode means are over this many of the latest episodes (RLlib's default, 100, would
# average over the whole of a short run and hide its progress).
SMOOTHING_EPISODES = 4
TABLE = (  # (column, width, format) of the per-iteration table
    ("iter", 4, "d"),
    ("timesteps", 9, "d"),
    ("episodes", 8, "d"),
    ("return_mean", 11, ".3f"),
    ("length_mean", 11, ".1f"),
    ("policy_loss", 11, ".4f"),
    ("vf_loss", 9, ".4f"),
    ("entropy", 7, ".3f"),
    ("seconds", 7, ".1f"),
)


def make_env(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """The RLlib env of ``env_config = {"scenario": NAME_OR_PATH, "overrides": {...}}``: hpsp's
    PettingZoo ParallelEnv, the scenario's non-learned slots driven inside it."""
    env = parallel_env(env_config["scenario"], **env_config.get("overrides", {}))
    return ParallelPettingZooEnv(env)


class MdslModule(TorchRLModule, ValueFunctionAPI):
    """The MDSL-A network with no memory (K = 0) as an RLlib module: image and audio encoders,
    normalised features, FC 128, a policy head per action branch and a value head (RLlib's
    MultiDiscrete distribution; the scenario's [actions] are not masked here).

    Stateless on purpose: RLlib's stateful modules train on sequences, which the paper's memory
    of past codes is not; hpsp's own A3C trains the network with its memory.
    """

    def setup(self) -> None:
        # Shaped from the spaces as hpsp's trainer shapes it (the objective read where the
        # scenario observes it), with the memory off.
        spaces = SimpleNamespace(
            observation_space=self.observation_space, action_space=self.action_space
        )
        cfg = network_config(NetworkSpec(memory_steps=0, actions="branches"), spaces)
        self.net = MemoryDecisionNetwork(cfg)
        self.action_dist_cls = TorchMultiCategorical.get_partial_dist_cls(
            input_lens=list(cfg.action_sizes)
        )

    def _logits_and_values(self, batch: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        obs = batch[Columns.OBS]
        out = self.net(obs, self.net.initial_memory(obs["features"].shape[0]))
        return torch.cat(out.logits, dim=-1), out.value

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        logits, _ = self._logits_and_values(batch)
        return {Columns.ACTION_DIST_INPUTS: logits}

    def _forward_train(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        logits, values = self._logits_and_values(batch)
        # The network gives its value in the same pass as its logits: handed to the learner's
        # compute_values as the "embeddings", so the encoders do not run twice on the batch.
        return {Columns.ACTION_DIST_INPUTS: logits, Columns.EMBEDDINGS: values}

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        if embeddings is not None:
            return embeddings
        return self._logits_and_values(batch)[1]


def ppo_config(
    *,
    scenario: str,
    overrides: dict[str, Any],
    seed: int,
    train_batch: int,
    minibatch: int,
    epochs: int,
    lr: float,
    env_runners: int,
) -> PPOConfig:
    """PPO on RLlib's new API stack, small enough for two CPUs: ``env_runners`` 0 samples in
    this process, one learner in this process, ``train_batch`` env steps an iteration."""
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"scenario": scenario, "overrides": overrides})
        .framework("torch")
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=1,
            num_cpus_per_env_runner=1,
            rollout_fragment_length="auto",
        )
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=train_batch,
            minibatch_size=minibatch,
            num_epochs=epochs,
            lr=lr,
        )
        .multi_agent(
            policies={POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kwargs: POLICY,
            policies_to_train=[POLICY],
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={POLICY: RLModuleSpec(module_class=MdslModule)}
            )
        )
        .debugging(seed=seed)
        .reporting(metrics_num_episodes_for_smoothing=SMOOTHING_EPISODES)
    )


def summary(result: dict[str, Any], iteration: int) -> dict[str, float]:
    """One row of the table from an RLlib result (NaN where no episode has ended yet)."""
    runners = result.get("env_runners", {})
    learner = result.get("learners", {}).get(POLICY, {})
    return {
        "iter": iteration,
        "timesteps": int(result.get("num_env_steps_sampled_lifetime", 0)),
        "episodes": int(runners.get("num_episodes_lifetime", 0)),
        "return_mean": float(runners.get("episode_return_mean", math.nan)),
        "length_mean": float(runners.get("episode_len_mean", math.nan)),
        "policy_loss": float(learner.get("policy_loss", math.nan)),
        "vf_loss": float(learner.get("vf_loss", math.nan)),
        "entropy": float(learner.get("entropy", math.nan)),
        "seconds": float(result.get("time_this_iter_s", math.nan)),
    }


def header() -> str:
    return "  ".join(f"{name:>{width}}" for name, width, _ in TABLE)


def row(values: dict[str, float]) -> str:
    """A row of the table; a NaN (no episode ended yet) shows as "-"."""

    def cell(v: float, width: int, fmt: str) -> str:
        return f"{'-':>{width}}" if math.isnan(v) else f"{v:>{width}{fmt}}"

    return "  ".join(cell(values[name], width, fmt) for name, width, fmt in TABLE)


def build(config: PPOConfig) -> Algorithm:
    """The PPO algorithm of ``config``, with hpsp's env registered under ``ENV_NAME``."""
    register_env(ENV_NAME, make_env)
    return config.build_algo()


def train(algo: Algorithm, iterations: int, out: Path, log=print) -> list[dict[str, float]]:
    """Trains ``iterations`` iterations, logging the table a row at a time, then saves the
    algorithm under ``out/checkpoint``; returns the rows."""
    rows = []
    log(header())
    for k in range(1, iterations + 1):
        rows.append(summary(algo.train(), k))
        log(row(rows[-1]))
    algo.save_to_path((out / CHECKPOINT).resolve())
    return rows


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", default="arena-easy", help="a shipped scenario or a TOML path")
    p.add_argument("--iterations", type=int, default=5, help="PPO iterations (1-10000)")
    p.add_argument("--seed", type=int, default=0, help="RLlib's seed of envs and torch (0-2**31-1)")
    p.add_argument(
        "--out", type=Path, default=Path("runs/rllib-ppo"), help="new or empty output folder"
    )
    p.add_argument(
        "--train-batch", type=int, default=1000, help="env steps an iteration (32-1000000)"
    )
    p.add_argument("--minibatch", type=int, default=125, help="SGD minibatch (<= --train-batch)")
    p.add_argument("--epochs", type=int, default=4, help="passes over each batch (1-100)")
    p.add_argument("--lr", type=float, default=3e-4, help="Adam's learning rate (0-1]")
    p.add_argument(
        "--env-runners",
        type=int,
        default=0,
        choices=(0, 1),
        help="0: sample in this process; 1: in one Ray actor",
    )
    p.add_argument(
        "--time-limit-s", type=float, default=None, help="episode length (scenario's if unset)"
    )
    p.add_argument(
        "--size", type=int, default=None, help="square image side in pixels, 36-512 (scenario's)"
    )
    return p.parse_args(argv)


def checked(args: argparse.Namespace) -> dict[str, Any]:
    """The scenario overrides the options ask for, or ValueError naming the option; nothing
    is started or written before this passes (the output folder is created empty)."""
    check_number("--iterations", args.iterations, 1, 10_000, integer=True)
    check_number("--seed", args.seed, 0, 2**31 - 1, integer=True)
    check_number("--train-batch", args.train_batch, 32, 1_000_000, integer=True)
    check_number("--minibatch", args.minibatch, 1, args.train_batch, integer=True)
    check_number("--epochs", args.epochs, 1, 100, integer=True)
    if not 0.0 < args.lr <= 1.0:  # also refuses NaN
        raise ValueError(f"--lr must be in (0, 1], got {args.lr:g}")
    overrides: dict[str, Any] = {}
    if args.time_limit_s is not None:
        check_number("--time-limit-s", args.time_limit_s, 1.0, 3600.0)
        overrides["time_limit_s"] = args.time_limit_s
    if args.size is not None:
        check_number("--size", args.size, 36, 512, integer=True)
        overrides |= {"width": args.size, "height": args.size}
    try:
        scenario = load_scenario(args.scenario, **overrides)
    except ScenarioError as e:
        raise ValueError(f"--scenario: {e}") from e
    if not scenario.learned_slots:
        raise ValueError(f"--scenario '{scenario.name}' has no learned slot for PPO to train")
    obs = scenario.observation
    if obs.width != obs.height:
        raise ValueError(
            f"--scenario: the network needs square images, not {obs.width}x{obs.height}"
        )
    new_output_folder(args.out, "--out")
    return overrides


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        overrides = checked(args)
    except ValueError as e:
        print(f"rllib_ppo.py: error: {e}", file=sys.stderr)
        return 2
    config = ppo_config(
        scenario=args.scenario,
        overrides=overrides,
        seed=args.seed,
        train_batch=args.train_batch,
        minibatch=args.minibatch,
        epochs=args.epochs,
        lr=args.lr,
        env_runners=args.env_runners,
    )
    started = init_ray(num_cpus=2)
    t0 = time.perf_counter()
    try:
        algo = build(config)
        rows = train(algo, args.iterations, args.out)
        algo.stop()
    finally:
        if started:
            import ray

            ray.shutdown()
    print(
        f"{args.iterations} iterations, {rows[-1]['timesteps']} env steps in "
        f"{time.perf_counter() - t0:.0f} s; checkpoint: {args.out / CHECKPOINT}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
