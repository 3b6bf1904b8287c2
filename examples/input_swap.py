"""Which input makes a learned policy act differently in a second scenario (docs/results.md).

    python examples/input_swap.py models/clearer-floor.pt building-floor building-clearance-varied

Both scenarios are reset with the same seed, and the policy (greedy, empty memory) reads the
first observation of each: then the second scenario's observation with one input at a time
(image, audio, game features, objective) taken from the first. The input whose swap brings the
action distribution back to the first scenario's is the one the policy reads differently there.
A table per branch gives the probabilities; the last column says how far each distribution is
from the first scenario's (total variation, summed over the branches).
"""

from __future__ import annotations

import argparse

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import numpy as np
import torch

from hpsp.agents.mdsl.policy import load_network
from hpsp.platform.env.gym_env import HpspEnv
from hpsp.platform.env.spaces import ACTION_BRANCHES

INPUTS = ("rgb", "audio", "features", "objective")


def first_observation(scenario: str, seed: int) -> dict:
    env = HpspEnv(scenario)
    try:
        observation, _ = env.reset(seed=seed)
    finally:
        env.close()
    return observation


def action_probabilities(net, observation: dict) -> list[np.ndarray]:
    batch = {k: torch.from_numpy(np.asarray(v))[None] for k, v in observation.items()
             if k in INPUTS}  # fmt: skip
    with torch.no_grad():
        out = net(batch, net.initial_memory(1))
    return [torch.softmax(logits[0], -1).numpy() for logits in out.logits]


def distance(probs: list[np.ndarray], reference: list[np.ndarray]) -> float:
    """Total variation between two policies' action distributions, summed over the branches."""
    return float(sum(0.5 * np.abs(p - q).sum() for p, q in zip(probs, reference, strict=True)))


def swaps(net, first: dict, second: dict) -> list[tuple[str, list[np.ndarray]]]:
    """(label, the action probabilities of each branch): the first scenario, the second, then
    the second with each input the two share taken from the first."""
    rows = [("first", action_probabilities(net, first)),
            ("second", action_probabilities(net, second))]  # fmt: skip
    for key in INPUTS:
        if key in first and key in second:
            rows.append((f"second, first's {key}",
                         action_probabilities(net, second | {key: first[key]})))  # fmt: skip
    return rows


def save_images(first: np.ndarray, second: np.ndarray, path: str, scale: int = 4) -> None:
    """The two first-person images side by side, each ``scale`` times its size (nearest)."""
    import cv2

    from hpsp.platform.fileio import atomic_write_bytes

    gap = np.full((first.shape[0], 4, 3), 255, np.uint8)
    both = np.concatenate([first, gap, second], axis=1)
    both = cv2.resize(both, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    ok, png = cv2.imencode(".png", cv2.cvtColor(both, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    atomic_write_bytes(path, png.tobytes())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a policy checkpoint (models/clearer-floor.pt)")
    p.add_argument("first", help="the scenario the policy acts as expected in")
    p.add_argument("second", help="the scenario it acts differently in")
    p.add_argument("--seed", type=int, default=810001, help="the episode seed of both resets")
    p.add_argument("--save", metavar="PNG", help="write the two first images side by side here")
    args = p.parse_args(argv)
    try:
        net = load_network(args.checkpoint)
        first = first_observation(args.first, args.seed)
        second = first_observation(args.second, args.seed)
    except ValueError as e:
        p.error(str(e))
    for key in INPUTS:
        if key in first and key in second:
            a, b = (np.asarray(o[key], dtype=float) for o in (first, second))
            if a.shape == b.shape:
                print(f"{key:9s} mean |difference| {np.abs(a - b).mean():.4g}")
    if args.save:
        save_images(first["rgb"], second["rgb"], args.save)
        print(f"images: {args.save}")
    rows = swaps(net, first, second)
    reference = rows[0][1]
    shown = [b for b, (name, _) in enumerate(ACTION_BRANCHES) if name not in ("look", "zoom")]
    print(f"\n{'observation':28s}" + "".join(f"{ACTION_BRANCHES[b][0]:>22s}" for b in shown)
          + f"{'distance':>10s}")  # fmt: skip
    for label, probs in rows:
        cells = "".join(f"{' '.join(f'{x:.2f}' for x in probs[b]):>22s}" for b in shown)
        print(f"{label:28s}{cells}{distance(probs, reference):10.2f}")
    print("\nbranch values: " + "; ".join(f"{n}: {', '.join(v)}" for n, v in ACTION_BRANCHES
                                          if n not in ("look", "zoom")))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
