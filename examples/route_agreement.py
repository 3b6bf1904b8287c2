"""How often the route hint names the room the FSM clearer is making for (docs/objective.md).

    python examples/route_agreement.py building-one-defender --episodes 5 --seed 500000

Plays the FSM clearer in the scenario's learned slot, the scenario's other slots as it posts
them (or as ``--slot`` gives them), and at every step compares the target room of the route
hint (``[observation] objective``) with the clearer's own target room (``Clearer.target_room``,
read for the analysis only). It does so twice on the same seeds: with the hint's target the
nearest room left at every step ("nearest", the scenarios' default) and kept until it is
cleared ("kept"). The clearer's play is the same both times: the hint is not among its inputs.
It prints, for each rule, the share of steps on which the two rooms are the same, on which the
hint names a room on another floor, and how often each changed room.
"""

from __future__ import annotations

import argparse

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
from tqdm import tqdm

from hpsp.platform.env.gym_env import HpspEnv
from hpsp.platform.env.scenario import OBJECTIVE_TARGETS
from hpsp.training.a3c.worker import learned_slot_policy
from hpsp.training.commands import UsageError
from hpsp.training.commands.run import parse_slots


def agreement(scenario: str, target: str, seeds: list[int], policies: dict) -> dict:
    """The FSM clearer's steps in ``scenario`` on ``seeds``, its hint's target picked by the
    rule ``target``: steps, the same room, another floor's room, and the room changes of each."""
    env = HpspEnv(scenario, policies=policies, objective=True, objective_target=target,
                  render=False)  # fmt: skip
    policy = learned_slot_policy(env, "fsm-clearer")
    match, slot = env.match, env.slot
    out = {"steps": 0, "same": 0, "other_floor": 0, "hint_changes": 0, "teacher_changes": 0}
    for seed in tqdm(seeds, desc=target, unit="episode"):
        env.reset(seed=seed)
        policy.reset(seed)
        floor = {r.name: r.floor for r in match.plan.rooms}
        last, done = None, False
        while not done:
            p = match.perception(slot)
            action = policy.act(p)
            route = match.observer.objective.route(p.pos, p.index)
            pair = (route.room if route else "", policy.behaviour.target_room)
            if all(pair):
                out["steps"] += 1
                out["same"] += pair[0] == pair[1]
                out["other_floor"] += floor[pair[0]] != floor[pair[1]]
            if last is not None:
                out["hint_changes"] += pair[0] != last[0]
                out["teacher_changes"] += pair[1] != last[1]
            last = pair
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", help="a scenario name or TOML file (building-one-defender)")
    p.add_argument("--episodes", type=int, default=5, help="episodes per rule (default 5)")
    p.add_argument("--seed", type=int, default=500000, help="the first episode's seed")
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help="another slot's policy, as hpsp run takes it (repeatable)")  # fmt: skip
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes: must be at least 1, got {args.episodes}")
    seeds = list(range(args.seed, args.seed + args.episodes))
    try:
        rows = {t: agreement(args.scenario, t, seeds, parse_slots(args.slot))
                for t in OBJECTIVE_TARGETS}  # fmt: skip
    except (UsageError, ValueError) as e:
        p.error(str(e))
    print(f"\n{args.scenario}, the FSM clearer, seeds {seeds[0]}-{seeds[-1]}")
    print(
        "| hint's target | steps | the clearer's room | a room on another floor | "
        "hint's room changes | the clearer's |"
    )
    print("|---|---|---|---|---|---|")
    for target, r in rows.items():
        n = max(r["steps"], 1)
        print(
            f"| {target} | {r['steps']} | {r['same'] / n:.0%} | {r['other_floor'] / n:.0%} | "
            f"{r['hint_changes']} | {r['teacher_changes']} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
