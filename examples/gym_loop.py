"""The plain Gymnasium loop: make an hpsp env, step it with random actions, read its metrics.

    python examples/gym_loop.py
    python examples/gym_loop.py --id hpsp/Basic-v0 --episodes 3 --time-limit 10

Importing ``hpsp.platform.env`` registers the ``hpsp/...`` ids; naming the module before the
colon (``"hpsp.platform.env:hpsp/ArenaDeathmatch-v0"``) has ``gymnasium.make`` import it, so
no ``import hpsp`` is needed. Keyword arguments of ``gymnasium.make`` override the scenario's
keys (``time_limit_s``, ``width``, ``height``, ``policies={"red": "random"}``, ...).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import gymnasium as gym

# The registered ids (README "Environments"); the two ViZDoom ones need the vizdoom extra.
DEFAULT_ID = "hpsp/ArenaDeathmatch-v0"


def describe_space(space: gym.spaces.Space) -> str:
    """One line per observation key: its shape and dtype."""
    return "\n".join(
        f"  {key:<10} shape {sub.shape!s:<14} {sub.dtype}" for key, sub in space.spaces.items()
    )


def play(
    env_id: str = DEFAULT_ID,
    episodes: int = 1,
    seed: int = 0,
    log=print,
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Plays ``episodes`` episodes with uniformly random actions; returns each one's
    ``info["metrics"]`` (given on the episode's last step) with its step count and return."""
    env = gym.make(f"hpsp.platform.env:{env_id}", **overrides)
    try:
        log(f"{env_id}: scenario '{env.unwrapped.scenario.name}'")
        log("observation (a Dict space):")
        log(describe_space(env.observation_space))
        # MultiDiscrete: one choice per branch (move, strafe, turn, look, stance, zoom, weapon).
        names = env.unwrapped.action_names
        log(f"action: MultiDiscrete {list(env.action_space.nvec)} over {list(names)}")
        env.action_space.seed(seed)  # the random actions are reproducible too
        results = []
        for k in range(episodes):
            env.reset(seed=seed + k)
            steps, ret, done = 0, 0.0, False
            while not done:
                action = env.action_space.sample()  # your agent goes here
                _, reward, terminated, truncated, info = env.step(action)
                steps, ret = steps + 1, ret + float(reward)
                done = terminated or truncated
            # Terminated: the goal was reached or the agent died for good; truncated: the time
            # ran out. Either way the last step's info holds the episode's metrics.
            metrics = dict(info["metrics"], steps=steps, episode_return=ret)
            results.append(metrics)
            log(f"\nepisode {k} (seed {seed + k}): {steps} steps, return {ret:.3f}")
            for key, value in info["metrics"].items():
                shown = f"{value:.3f}" if isinstance(value, float) else value
                log(f"  {key:<14} {shown}")
        return results
    finally:
        env.close()


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--id", default=DEFAULT_ID, help=f"a registered id (default {DEFAULT_ID})")
    parser.add_argument("--episodes", type=int, default=1, help="episodes to play (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="the first episode's seed")
    parser.add_argument(
        "--time-limit", type=float, default=None, help="override the scenario's time limit (s)"
    )
    parser.add_argument("--width", type=int, default=None, help="override the image width")
    parser.add_argument("--height", type=int, default=None, help="override the image height")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    overrides = {
        key: value
        for key, value in (
            ("time_limit_s", args.time_limit),
            ("width", args.width),
            ("height", args.height),
        )
        if value is not None
    }
    play(args.id, args.episodes, args.seed, **overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
