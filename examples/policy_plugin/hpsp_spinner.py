"""An hpsp policy plugin: ``spinner`` turns left on the spot and fires every N steps.

Installed (``pip install -e examples/policy_plugin``), its ``pyproject.toml`` adds the entry
point ``spinner = "hpsp_spinner:make_policy"`` to the ``hpsp.policies`` group, and every slot
of every scenario can name it: ``hpsp run arena-deathmatch --slot blue_0=spinner:4``, a scenario
file's ``policy = "spinner"``, ``gymnasium.make(id, policies={"red": "spinner"})``.

    python examples/policy_plugin/hpsp_spinner.py --every 4 --time-limit 20

plays an episode with it in blue_0 of arena-deathmatch and prints its metrics; it works
installed or not (not installed, it hands the policy object to the match itself).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from hpsp.platform.env.perception import Perception
from hpsp.platform.env.policies import PolicyContext
from hpsp.platform.env.spaces import action_from_names

DEFAULT_EVERY = 4  # agent steps between shots


class SpinnerPolicy:
    """The hpsp ``Policy`` protocol: a ``reads`` attribute, ``reset(seed)`` and ``act``.

    ``reads = "perception"`` has ``act`` given a ``Perception`` (the slot's own state and what
    it sees and hears, as FSM agents get it; nothing is rendered for it); ``"observation"``
    would give it the observation dict a learner gets (image, audio, features, objective).
    """

    reads = "perception"

    def __init__(self, every: int = DEFAULT_EVERY):
        self.every = every
        self.steps = 0  # agent steps acted this episode

    def reset(self, seed: int | None = None) -> None:
        """Called at the start of every episode (a random policy would seed itself here)."""
        self.steps = 0

    def act(self, p: Perception) -> np.ndarray:
        """One MultiDiscrete action a step; ``action_from_names`` builds it by branch names."""
        if not p.alive:  # dead, waiting to respawn: nothing to do
            return action_from_names()
        self.steps += 1
        if p.magazine == 0 and not p.reloading:
            return action_from_names(turn="left", weapon="reload")
        fire = self.steps % self.every == 0
        return action_from_names(turn="left", weapon="attack" if fire else "none")

    # Optional hooks the match calls when a policy has them: on_death(), on_respawn(),
    # on_episode_end(metrics); and a shared ``batch`` to be asked with other slots at once.
    def on_episode_end(self, metrics: dict) -> None:
        self.last_metrics = metrics


def make_policy(argument: str | None, context: PolicyContext) -> SpinnerPolicy:
    """The entry point's factory: ``argument`` is what follows "spinner:" (None without one),
    ``context`` names the slot, its team, the scenario, the frame skip and the spaces."""
    if argument is None:
        return SpinnerPolicy()
    try:
        every = int(argument)
    except ValueError:
        every = 0
    if every < 1:  # a ValueError names the problem: hpsp shows it before anything runs
        raise ValueError(
            f"policy 'spinner' for slot '{context.slot}' takes a whole number of steps "
            f"between shots (spinner:4), got 'spinner:{argument}'"
        )
    return SpinnerPolicy(every)


def play(every: int = DEFAULT_EVERY, seed: int = 0, **overrides) -> dict:
    """One episode of arena-deathmatch with the spinner in blue_0; blue_0's metrics."""
    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.env.policies import available_policies
    from hpsp.platform.env.scenario import load_scenario

    if "spinner" in available_policies():  # installed: hpsp finds it by name
        scenario = load_scenario(
            "arena-deathmatch", policies={"blue_0": f"spinner:{every}"}, **overrides
        )
        match = make_backend(scenario)
    else:  # not installed: the policy object given to the match for blue_0 directly
        print("(hpsp-spinner is not installed: pip install -e examples/policy_plugin)")
        scenario = load_scenario("arena-deathmatch", policies={"blue_0": "idle"}, **overrides)
        match = make_backend(scenario, policies={"blue_0": SpinnerPolicy(every)})
    try:
        match.reset(seed)
        while not match.done:
            match.step({})  # no learned slot: every slot acts on its policy
        return match.metrics("blue_0")
    finally:
        match.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--every", type=int, default=DEFAULT_EVERY, help="steps between shots")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=20.0, help="episode seconds")
    args = parser.parse_args(argv)
    m = play(args.every, args.seed, time_limit_s=args.time_limit)
    print(f"spinner in blue_0 of arena-deathmatch, {args.time_limit:g} s (seed {args.seed}):")
    print(f"  shots {m['shots']}, hits {m['hits']}, kills {m['kills']}, deaths {m['deaths']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
