"""Stable-Baselines3's PPO on an hpsp id: train a little, then evaluate the policy.

    pip install -e '.[sb3]'
    python examples/sb3_ppo.py                                # hpsp/Basic-v0, 2048 steps
    python examples/sb3_ppo.py --timesteps 200000 --save runs/sb3/basic.zip

hpsp's observation is a Dict (``rgb`` image, ``audio`` stereo samples, ``features`` game
state, ``objective`` route hint), which SB3 takes with its ``MultiInputPolicy``: a CNN (SB3's
NatureCNN) over each image key and a flatten over each vector key, concatenated. Only the keys
given by ``--keys`` are kept (a ``FilterObservation`` wrapper): by default the image and the
features, since a flattened 2 x 2520 waveform is a poor input for an MLP and costs the most to
compute (without ``audio`` among the keys the scenario's audio is turned off too). Give
``--keys rgb`` to train on pixels alone, or ``--keys audio,features,objective,rgb`` for all.
The action space, a MultiDiscrete over seven branches, is one SB3 PPO supports as it is.
NatureCNN needs images of at least 36 x 36 pixels.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import gymnasium as gym
from gymnasium.wrappers import FilterObservation
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

DEFAULT_ID = "hpsp/Basic-v0"
DEFAULT_KEYS = ("features", "rgb")
OBSERVATION_KEYS = ("audio", "features", "objective", "rgb")


def make_env(env_id: str = DEFAULT_ID, keys=DEFAULT_KEYS, **overrides: Any) -> gym.Env:
    """The hpsp env with only ``keys`` in its observation, in SB3's ``Monitor`` (which records
    each episode's return and length for SB3's logs and for ``evaluate_policy``)."""
    unknown = sorted(set(keys) - set(OBSERVATION_KEYS))
    if unknown or not keys:
        raise ValueError(f"--keys must name some of {list(OBSERVATION_KEYS)}, got {list(keys)}")
    if "audio" not in keys:
        overrides.setdefault("audio", False)  # no sound mixed for an input nobody reads
    env = gym.make(f"hpsp.platform.env:{env_id}", **overrides)
    return Monitor(FilterObservation(env, list(keys)))


def train(
    env_id: str = DEFAULT_ID,
    timesteps: int = 2048,
    seed: int = 0,
    keys=DEFAULT_KEYS,
    n_steps: int = 512,
    batch_size: int = 64,
    n_epochs: int = 4,
    device: str = "auto",
    verbose: int = 1,
    **overrides: Any,
) -> PPO:
    """A PPO model trained for ``timesteps`` agent steps (a whole number of ``n_steps``
    rollouts: SB3 finishes the rollout under way)."""
    env = make_env(env_id, keys, **overrides)
    model = PPO(
        "MultiInputPolicy",  # the Dict observation: a CNN per image key, the rest flattened
        env,
        n_steps=n_steps,
        batch_size=batch_size,
        n_epochs=n_epochs,
        learning_rate=3e-4,
        ent_coef=0.01,  # keep exploring the 7 branches (most of Basic's actions do nothing)
        seed=seed,
        device=device,
        verbose=verbose,
    )
    model.learn(total_timesteps=timesteps)
    return model


def evaluate(
    model: PPO,
    env_id: str = DEFAULT_ID,
    episodes: int = 5,
    seed: int = 10_000,
    keys=DEFAULT_KEYS,
    deterministic: bool = True,
    **overrides: Any,
) -> tuple[float, float, list[float]]:
    """Mean and standard deviation of the return over ``episodes`` episodes on fresh seeds,
    and the returns."""
    env = make_env(env_id, keys, **overrides)
    env.reset(seed=seed)  # seeds the env's generator: the following resets draw from it
    try:
        returns, _ = evaluate_policy(
            model,
            env,
            n_eval_episodes=episodes,
            deterministic=deterministic,
            return_episode_rewards=True,
        )
    finally:
        env.close()
    mean = sum(returns) / len(returns)
    std = (sum((r - mean) ** 2 for r in returns) / len(returns)) ** 0.5
    return mean, std, [float(r) for r in returns]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--id", default=DEFAULT_ID, help=f"a registered id (default {DEFAULT_ID})")
    parser.add_argument("--timesteps", type=int, default=2048, help="agent steps to train")
    parser.add_argument("--n-steps", type=int, default=512, help="steps per PPO rollout")
    parser.add_argument("--batch-size", type=int, default=64, help="PPO minibatch size")
    parser.add_argument("--epochs", type=int, default=4, help="PPO epochs per rollout")
    parser.add_argument(
        "--keys",
        default=",".join(DEFAULT_KEYS),
        help=f"observation keys to keep, comma-separated, of {','.join(OBSERVATION_KEYS)}",
    )
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes to evaluate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, default=None, help="image width and height (>= 36)")
    parser.add_argument("--time-limit", type=float, default=None, help="episode time limit (s)")
    parser.add_argument("--device", default="auto", help="torch device (auto, cpu, cuda)")
    parser.add_argument("--save", default=None, help="write the model to this .zip")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    keys = tuple(k for k in args.keys.split(",") if k)
    overrides: dict[str, Any] = {}
    if args.size is not None:
        overrides.update(width=args.size, height=args.size)
    if args.time_limit is not None:
        overrides["time_limit_s"] = args.time_limit
    model = train(
        args.id,
        args.timesteps,
        args.seed,
        keys,
        args.n_steps,
        args.batch_size,
        args.epochs,
        args.device,
        **overrides,
    )
    print(f"trained {model.num_timesteps} steps on {args.id} (observation keys {list(keys)})")
    if args.save:
        model.save(args.save)
        print(f"saved the model to {args.save} (PPO.load reads it back)")
    mean, std, returns = evaluate(model, args.id, args.eval_episodes, keys=keys, **overrides)
    print(f"evaluation over {len(returns)} episodes: mean reward {mean:.3f} +- {std:.3f}")
    print("returns: " + ", ".join(f"{r:.2f}" for r in returns))
    return 0


if __name__ == "__main__":
    sys.exit(main())
