"""A scenario file of your own: load it, see what it holds, play an episode of it.

    python examples/custom_scenario.py                         # examples/my_arena.toml
    python examples/custom_scenario.py path/to/yours.toml --time-limit 10

``load_scenario(path)`` reads a TOML file (``extends`` a shipped scenario, or another file
beside it, and changes what it names) and checks every key, naming a bad one. The same path
goes to ``gymnasium.make(id, scenario=path)``: any registered id, since ``scenario`` replaces
the id's own; or to ``hpsp run path/to/yours.toml --slot blue_0=scripted`` on the command
line (a learned slot needs a policy there).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

from hpsp.platform.env.scenario import Scenario, ScenarioError, load_scenario

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = HERE / "my_arena.toml"


def describe(s: Scenario) -> str:
    """What a loaded scenario holds, a few lines."""
    slots = ", ".join(f"{name} ({spec.team}: {spec.policy})" for name, spec in s.slot_specs())
    weights = {k: v for k, v in vars(s.rewards).items() if v}  # the terms that count
    return "\n".join(
        [
            f"scenario '{s.name}': {s.description}",
            f"  world {s.world} {s.world_params}, time limit {s.time_limit_s:g} s, "
            f"respawn {s.respawn}",
            f"  image {s.observation.width}x{s.observation.height}, audio {s.observation.audio}",
            f"  slots: {slots}",
            f"  rewards: {weights}",
        ]
    )


def play(path: str | Path, seed: int = 0, log=print, **overrides: Any) -> dict[str, Any]:
    """One episode of the scenario file, the learned slot on random actions; its metrics."""
    env = gym.make("hpsp.platform.env:hpsp/ArenaDeathmatch-v0", scenario=path, **overrides)
    try:
        env.action_space.seed(seed)
        env.reset(seed=seed)
        done, steps, terms = False, 0, {}
        while not done:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            done = terminated or truncated
            # info has every weighted reward term of the step as reward_<term>
            for key, value in info.items():
                if key.startswith("reward_"):
                    terms[key] = terms.get(key, 0.0) + value
        played = env.unwrapped  # the HpspEnv under gymnasium's wrappers
        metrics = dict(
            info["metrics"],
            steps=steps,
            reward_terms=terms,
            scenario=played.scenario.name,
            slots=list(played.match.slot_names),
        )
    finally:
        env.close()
    log(f"\none episode of '{metrics['scenario']}' (seed {seed}), {steps} steps:")
    for key in ("outcome", "kills", "deaths", "shots", "hits", "survival_s", "return"):
        value = metrics[key]
        log(f"  {key:<11} {value:.3f}" if isinstance(value, float) else f"  {key:<11} {value}")
    log("  reward terms: " + ", ".join(f"{k[7:]} {v:+.3f}" for k, v in terms.items() if v))
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "scenario", nargs="?", default=str(DEFAULT_SCENARIO), help="a scenario .toml file"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=None, help="override its time limit")
    args = parser.parse_args(argv)
    overrides = {} if args.time_limit is None else {"time_limit_s": args.time_limit}
    try:
        scenario = load_scenario(args.scenario, **overrides)
    except ScenarioError as e:  # names the file, the key, what it takes and what it got
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(describe(scenario))
    play(args.scenario, args.seed, **overrides)
    return 0


if __name__ == "__main__":
    sys.exit(main())
