"""Where a learned policy goes in one episode, and what it was about to do there (docs/results.md).

    python examples/policy_trace.py models/clearer-ground.pt building-clearance --seed 810000 \\
        --slot red=fsm-defender:normal --view 1000:doorway.png

Plays one episode with the checkpoint in the scenario's learned slot and prints, every few
steps, where its feet are (and in which room), the room the objective leads to, the action it
took and its probabilities of standing, moving forward and going back. It ends with the longest
stretch it stood within half a metre of one spot: a greedy policy whose most probable choice on
every branch is "none" stands there for good, as nothing it sees changes.
"""

from __future__ import annotations

import argparse
import math

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import numpy as np
import torch

from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor, load_network
from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import ACTION_BRANCHES
from hpsp.training.commands import UsageError
from hpsp.training.commands.run import parse_slots

INPUTS = ("rgb", "audio", "features", "objective")
STILL_M = 0.5  # a stretch "stands still" while the feet stay this close to where it began
SHOWN = ("move", "strafe", "turn", "weapon")


def probabilities(policy: MemoryPolicy, observation: dict) -> list[np.ndarray]:
    """Each branch's action probabilities for ``observation``, from the policy's own memory."""
    batch = {k: torch.from_numpy(np.asarray(v))[None] for k, v in observation.items()
             if k in INPUTS}  # fmt: skip
    with torch.no_grad():
        out = policy.batch.net(batch, policy.memory)
    return [torch.softmax(logits[0], -1).numpy() for logits in out.logits]


def longest_still(positions: np.ndarray) -> tuple[int, int]:
    """(first step, steps) of the longest stretch whose feet stay within ``STILL_M`` of its
    first step's."""
    best, start = (0, 1), 0
    for t in range(1, len(positions) + 1):
        if t == len(positions) or np.linalg.norm(positions[t, :2] - positions[start, :2]) > STILL_M:
            if t - start > best[1]:
                best = (start, t - start)
            start = t
    return best


def save_views(match: Match, slot: str, rgb: np.ndarray, path: str) -> None:
    """The first-person image (4x, nearest) beside a chase view of the slot."""
    import cv2

    from hpsp.platform.fileio import atomic_write_bytes

    first = cv2.resize(rgb, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
    chase = match.render_view(448, first.shape[0], slot)
    gap = np.full((first.shape[0], 6, 3), 255, np.uint8)
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.concatenate([first, gap, chase], 1),
                                                cv2.COLOR_RGB2BGR))  # fmt: skip
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    atomic_write_bytes(path, png.tobytes())


def trace(checkpoint: str, scenario: str, seed: int, mode: str = "greedy",
          slots: dict[str, str] | None = None, every: int = 50,
          view: tuple[int, str] | None = None) -> list[dict]:  # fmt: skip
    """Plays the episode; one row per step (step, time, feet, room, target, action, the
    probabilities), printing every ``every``-th."""
    match = Match(load_scenario(scenario, policies=slots or {}))
    slot = match.learned[0]
    policy = MemoryPolicy(NetworkActor(load_network(checkpoint), mode))
    observations = match.reset(seed=seed)
    policy.reset(seed)
    objective = match.observer.objective
    step_s = match.step_s
    rows = []
    print(f"{'step':>5} {'time_s':>6}  {'feet (x, y, z)':17s} {'room':12s} {'target':10s} "
          f"{'path_m':>6}  {'p(move none/fwd/back)':22s} action")  # fmt: skip
    while not match.done:
        observation = observations[slot]
        probs = probabilities(policy, observation)
        action = policy.act(observation)
        feet = match.position(slot)
        room = match.plan.room_at(feet)
        route = objective.route(feet) if objective is not None else None
        row = {"step": match.steps, "time_s": match.steps * step_s, "feet": feet,
               "room": room.name if room else "-", "target": route.room if route else "-",
               "path_m": route.path_m if route else math.nan, "probs": probs,
               "action": {name: values[a] for (name, values), a in
                          zip(ACTION_BRANCHES, action, strict=True)}}  # fmt: skip
        rows.append(row)
        if view is not None and match.steps == view[0]:
            save_views(match, slot, observation["rgb"], view[1])
        if match.steps % every == 0:
            taken = " ".join(f"{k}={row['action'][k]}" for k in SHOWN)
            move = " ".join(f"{p:.2f}" for p in probs[0])
            print(f"{row['step']:5d} {row['time_s']:6.1f}  "
                  f"{'{:.1f}, {:.1f}, {:.1f}'.format(*feet):17s} {row['room']:12s} "
                  f"{row['target']:10s} {row['path_m']:6.1f}  {move:22s} {taken}")  # fmt: skip
        observations = match.step({slot: action})[0]
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a policy checkpoint (models/clearer-ground.pt)")
    p.add_argument("scenario", help="a scenario name or TOML file (building-clearance)")
    p.add_argument("--seed", type=int, default=810000, help="the episode's seed")
    p.add_argument("--sample", type=float, nargs="?", const=1.0, metavar="T",
                   help="sample actions, at temperature T if given (default greedy)")  # fmt: skip
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help="another slot's policy, as hpsp run takes it (repeatable)")  # fmt: skip
    p.add_argument("--every", type=int, default=50, metavar="N", help="print every N-th step")
    p.add_argument("--view", metavar="STEP:PNG",
                   help="write the first-person image and a chase view at that step")  # fmt: skip
    args = p.parse_args(argv)
    if args.every < 1:
        p.error(f"--every: must be at least 1, got {args.every}")
    if args.sample is not None and not 0 < args.sample < float("inf"):
        p.error(f"--sample: the temperature must be above 0, got {args.sample}")
    view = None
    if args.view:
        step, sep, path = args.view.partition(":")
        if not sep or not step.isdigit() or not path.endswith(".png"):
            p.error(f"--view: give STEP:FILE.png, got '{args.view}'")
        view = (int(step), path)
    try:
        rows = trace(args.checkpoint, args.scenario, args.seed,
                     "greedy" if args.sample is None else f"sample={args.sample}",
                     parse_slots(args.slot), args.every,
                     view)  # fmt: skip
    except (UsageError, ValueError) as e:
        p.error(str(e))
    feet = np.array([r["feet"] for r in rows])
    start, steps = longest_still(feet)
    there = rows[start]
    move = ", ".join(f"{v} {p:.2f}" for v, p in zip(ACTION_BRANCHES[0][1], there["probs"][0],
                                                      strict=True))  # fmt: skip
    print(f"\n{len(rows)} steps ({rows[-1]['time_s']:.1f} s). Longest stretch standing still "
          f"(within {STILL_M} m): {steps} steps ({steps / len(rows):.0%}) from step {start} "
          f"({there['time_s']:.1f} s) in {there['room']}, on the way to {there['target']} "
          f"({there['path_m']:.1f} m on); move there: {move}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
