"""A custom FSM skill profile: write one, load it, and play it against the scripted bots.

    python examples/custom_fsm_profile.py                       # examples/cautious.toml
    python examples/custom_fsm_profile.py my_profile.toml --episodes 3 --time-limit 60

An FSM policy's argument is a shipped profile's name (``fsm:easy``, ``fsm:normal``,
``fsm:hard``: ``assets/fsm/``) or the path of a profile ``.toml`` file (``fsm:PATH``): in
``hpsp run arena-deathmatch --slot blue_0=fsm:examples/cautious.toml``, in a scenario file's
``policy = "fsm:..."`` or in ``policies={...}``. From Python, the same policy object is
``FsmPolicy("auto", load_profile(path))`` (``hpsp.agents.fsm``), which a backend takes as
``make_backend(scenario, policies={"blue_0": policy})``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from hpsp.agents.fsm import load_profile
from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.world.tables import TableError

HERE = Path(__file__).resolve().parent
DEFAULT_PROFILE = HERE / "cautious.toml"
SLOT = "blue_0"  # the arena's first slot (learned in the scenario; here the FSM drives it)


def play(
    profile_path: str | Path, episodes: int = 1, seed: int = 0, log=print, **overrides: Any
) -> list[dict[str, Any]]:
    """``episodes`` episodes of arena-deathmatch, the FSM agent with the profile in blue_0
    against the scenario's four scripted bots; blue_0's metrics of each."""
    # An absolute path: a relative one would be read from wherever the match is made.
    policy = f"fsm:{Path(profile_path).resolve()}"
    scenario = load_scenario("arena-deathmatch", policies={SLOT: policy}, **overrides)
    match = make_backend(scenario)  # no learned slot left: every slot acts on its policy
    results = []
    try:
        for k in range(episodes):
            match.reset(seed + k, episode=k)
            while not match.done:
                match.step({})
            m = match.metrics(SLOT)
            bots = [match.metrics(n) for n in match.slot_names if n != SLOT]
            m["bot_kills"] = sum(b["kills"] for b in bots)
            results.append(m)
            log(
                f"episode {k} (seed {seed + k}): kills {m['kills']}, deaths {m['deaths']}, "
                f"hits {m['hits']}/{m['shots']} rounds; the bots killed {m['bot_kills']}"
            )
        return results
    finally:
        match.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("profile", nargs="?", default=str(DEFAULT_PROFILE), help="a profile .toml")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=30.0, help="episode seconds")
    args = parser.parse_args(argv)
    try:  # checks every field: a missing, unknown or out-of-range one is named
        profile = load_profile(args.profile)
    except (TableError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"profile '{profile.name}':")
    for key, value in dataclasses.asdict(profile).items():
        if key != "name":
            print(f"  {key:<16} {value}")
    print(
        f"fsm:{args.profile} in {SLOT} of arena-deathmatch against four scripted bots, "
        f"{args.time_limit:g} s episodes"
    )
    results = play(args.profile, args.episodes, args.seed, time_limit_s=args.time_limit)
    kills = sum(m["kills"] for m in results)
    deaths = sum(m["deaths"] for m in results)
    print(f"total over {len(results)} episodes: kills {kills}, deaths {deaths}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
