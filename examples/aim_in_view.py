"""What a clearer sees of the defenders it fights, and how far off its aim is when it fires
(docs/results.md, "Where the learned clearer's rounds go").

    python examples/aim_in_view.py ckpt:models/clearer-bc-one-defender.pt?sample fsm-clearer \\
        --scenario building-clearance --slot red=fsm-defender:normal --episodes 10

Plays each policy in the scenario's learned slot on the same seeds and, at every step, reads
the slot's ``Perception`` for the analysis only (the learned policy is given nothing of it):
whether an enemy is in view and with a clear line of sight, how far off the centre of view the
nearest one is (its azimuth; the weapon fires at the centre) and how many pixels wide its body
is in the camera image. It prints one table: the share of steps with an enemy in view, the
distances and image widths then, the steps fired (with none in view, and of those how many
followed one seen in the last second) and how far off the fired shots' nearest enemy was, and
the hits per round from the episode metrics. ``--frames DIR`` keeps, as PNG files, what each
policy saw on its first 12 steps fired blind: what it was shooting at.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import cv2
import numpy as np
from tqdm import tqdm

from hpsp.platform.env.gym_env import HpspEnv
from hpsp.platform.env.spaces import ACTION_BRANCHES
from hpsp.platform.world import body
from hpsp.training.a3c.worker import learned_slot_policy
from hpsp.training.commands import UsageError
from hpsp.training.commands.run import parse_slots

WEAPON = [name for name, _ in ACTION_BRANCHES].index("weapon")
ATTACK = 1
RECENT = 8  # agent steps, about 0.9 s


def image_width_px(distance_m: float, width_px: int, fovy_deg: float) -> float:
    """How many pixels wide a body (``body.RADIUS_M`` round) is at the image centre, at
    ``distance_m``, in a square image of ``width_px`` with vertical field of view ``fovy_deg``."""
    focal_px = (width_px / 2) / math.tan(math.radians(fovy_deg) / 2)
    return 2 * focal_px * math.atan(body.RADIUS_M / max(distance_m, body.RADIUS_M))


def play(
    name: str,
    scenario: str,
    policies: dict,
    seeds: list[int],
    frames: Path | None = None,
    most: int = 12,
) -> dict:
    """Per-step records of ``name`` playing ``seeds``: the nearest enemy in view (distance,
    azimuth) or None, whether it fired and the episode's seed; and the episodes' shots and
    hits. With ``frames``, the image the policy saw on its first ``most`` steps fired blind (no
    enemy in view, none in the last RECENT steps) goes there as PNG files."""
    env = HpspEnv(scenario, policies=policies)
    policy = learned_slot_policy(env, name)
    match, slot = env.match, env.slot
    steps, shots, hits, saved, fallen = [], 0, 0, 0, 0
    for seed in tqdm(seeds, desc=name, unit="episode"):
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        done = False
        while not done:
            p = match.perception(slot)
            action = policy.act(p if policy.reads == "perception" else obs)
            near = min(p.enemies_in_view, key=lambda s: s.distance_m, default=None)
            fired = int(action[WEAPON]) == ATTACK and p.magazine > 0 and not p.reloading
            steps.append((near and (near.distance_m, near.azimuth_rad), fired, seed))
            fallen += fired and not near and fallen_in_sight(match, p.index)
            if frames is not None and saved < most and fired and blind(steps):
                frames.mkdir(parents=True, exist_ok=True)
                png = frames / f"{safe(name)}-{seed}-{p.tick}.png"
                cv2.imwrite(str(png), cv2.cvtColor(obs["rgb"], cv2.COLOR_RGB2BGR))
                saved += 1
            obs, _, terminated, truncated, info = env.step(action)
            for event, hook in (("died", "on_death"), ("respawned", "on_respawn")):
                if info.get(event) and hasattr(policy, hook):
                    getattr(policy, hook)()
            done = terminated or truncated
        metrics = info.get("metrics", {})
        shots, hits = shots + metrics.get("shots", 0), hits + metrics.get("hits", 0)
    width = env.observation_space["rgb"].shape[1]
    env.close()
    return {"steps": steps, "shots": shots, "hits": hits, "width": width, "fallen": fallen}


def fallen_in_sight(match, observer: int) -> bool:
    """Whether an enemy killed earlier is in the observer's view with a clear line of sight
    (``Perception`` shows the living only; the body lies where it fell)."""
    sim = match.sim
    everyone = np.ones(len(sim.alive), dtype=bool)
    seen = match.sight.matrix(sim.data, everyone)[observer]
    team = match.teams
    return any(seen[i] >= 0 and not sim.alive[i] and team[i] != team[observer]
               for i in range(len(seen)))  # fmt: skip


def blind(steps: list) -> bool:
    """Whether none of the last RECENT + 1 steps of this episode had an enemy in view."""
    episode = steps[-1][2]
    return not any(s for s, _, e in steps[-RECENT - 1 :] if e == episode)


def safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[-60:]


def summary(rec: dict) -> dict:
    steps, width = rec["steps"], rec["width"]
    seen = [s for s, _, _ in steps if s]
    fired = [s for s, f, _ in steps if f]
    # Fired with none in view, but one was within the last RECENT steps of the same episode
    # (a burst that goes on after the enemy fell or stepped out of sight).
    last_seen, after = {}, 0
    for t, (s, f, episode) in enumerate(steps):
        if s:
            last_seen[episode] = t
        elif f and t - last_seen.get(episode, -RECENT - 1) <= RECENT:
            after += 1
    fired_seen = [s for s in fired if s]
    dist = np.array([d for d, _ in seen]) if seen else np.zeros(0)
    px = np.array([image_width_px(d, width, body.FOVY_DEG) for d in dist])
    off = np.degrees(np.abs([a for _, a in fired_seen])) if fired_seen else np.zeros(0)
    # Off the body: the azimuth is further off the centre than half the body's angular width.
    half = [math.degrees(math.atan(body.RADIUS_M / max(d, body.RADIUS_M))) for d, _ in fired_seen]
    return {
        "steps": len(steps),
        "in view": len(seen) / max(len(steps), 1),
        "distance m (median)": float(np.median(dist)) if len(dist) else math.nan,
        "width px (median)": float(np.median(px)) if len(px) else math.nan,
        "width px <= 4": float(np.mean(px <= 4)) if len(px) else math.nan,
        "steps fired": len(fired),
        "fired, none in view": 1 - len(fired_seen) / max(len(fired), 1),
        f"  of them, one in the last {RECENT}": after / max(len(fired) - len(fired_seen), 1),
        "  of them, a killed enemy in sight": rec.get("fallen", 0)
        / max(len(fired) - len(fired_seen), 1),
        "in view: fired": len(fired_seen) / max(len(seen), 1),
        "fired: |azimuth| deg (median)": float(np.median(off)) if len(off) else math.nan,
        "fired: aim off the body": float(np.mean(off > np.array(half))) if len(off) else math.nan,
        "hits per round": rec["hits"] / max(rec["shots"], 1),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("policies", nargs="+", help="policy names (ckpt:PATH?sample, fsm-clearer)")
    ap.add_argument("--scenario", default="building-clearance")
    ap.add_argument("--slot", action="append", default=[], metavar="GROUP=POLICY",
                    help="another slot's policy, as hpsp run gives it")  # fmt: skip
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=700_000, help="the first episode's seed")
    ap.add_argument("--frames", type=Path, metavar="DIR",
                    help="keep the images of each policy's first 12 steps fired blind")  # fmt: skip
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"parameter 'episodes' must be at least 1, not {args.episodes}")
    try:
        policies = parse_slots(args.slot)
    except UsageError as e:
        ap.error(str(e))
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows = {name: summary(play(name, args.scenario, policies, seeds, args.frames))
            for name in args.policies}  # fmt: skip
    keys = list(next(iter(rows.values())))
    print(f"{'':36}" + "".join(f"{n[-28:]:>30}" for n in rows))
    for k in keys:
        cells = [rows[n][k] for n in rows]
        print(f"{k:36}" + "".join(f"{c:>30.3f}" if isinstance(c, float) else f"{c:>30}"
                                  for c in cells))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
