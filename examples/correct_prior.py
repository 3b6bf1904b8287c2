"""A class-balanced imitation's checkpoint with its teacher's base rates given back (logit
adjustment), for one that was trained without ``--prior-correction`` (docs/results.md).

    python examples/correct_prior.py models/clearer-bc-one-defender.pt runs/bc-corrected.pt \\
        --share weapon=0.9962,0.0038,0 --strength 1

``--share`` gives a branch's label shares in the demonstrations it was trained on, one per
value in the branch's order (weapon: none, attack, reload). The branch's policy-head bias is
moved by ``strength * log(share / largest share)`` for each value with a share above 0, as
``hpsp imitate --prior-correction`` does after training; nothing else in the checkpoint changes.
"""

from __future__ import annotations

import argparse

import numpy as np

from hpsp.agents.mdsl.policy import load_network, read_torch_file, save_weights
from hpsp.platform.env.spaces import ACTION_NAMES, ACTION_SIZES
from hpsp.training.imitation import correct_priors


def parse_share(text: str) -> tuple[int, np.ndarray]:
    """``weapon=0.99,0.01,0`` as (the branch's index, its shares)."""
    name, sep, values = text.partition("=")
    if not sep or name not in ACTION_NAMES:
        raise argparse.ArgumentTypeError(f"BRANCH=S1,S2,... with a branch of {ACTION_NAMES}")
    b = ACTION_NAMES.index(name)
    try:
        share = np.array([float(v) for v in values.split(",")])
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"'{values}' are not numbers") from e
    if len(share) != ACTION_SIZES[b] or (share < 0).any() or share.sum() <= 0:
        raise argparse.ArgumentTypeError(
            f"{name} takes {ACTION_SIZES[b]} shares of at least 0, not '{values}'"
        )
    return b, share / share.sum()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("checkpoint", help="the imitation's checkpoint (imitation.pt)")
    ap.add_argument("out", help="where the corrected checkpoint goes")
    ap.add_argument(
        "--share",
        type=parse_share,
        action="append",
        required=True,
        metavar="BRANCH=S1,S2,...",
        help="a branch's label shares (repeatable)",
    )
    ap.add_argument("--strength", type=float, default=1.0, help="1: all the way (default)")
    args = ap.parse_args(argv)
    if not 0 < args.strength <= 2:
        ap.error(f"parameter 'strength' must be in (0, 2], not {args.strength}")
    try:
        net = load_network(args.checkpoint)
        payload = read_torch_file(args.checkpoint, "checkpoint")
    except ValueError as e:
        ap.error(str(e))
    half = any(v.dtype.is_floating_point and v.dtype.itemsize == 2
               for v in payload["model"].values())  # fmt: skip
    shares = dict(args.share)
    correct_priors(net, shares, args.strength)
    extra = {k: v for k, v in payload.items() if k not in ("format", "network", "model")}
    extra["prior_correction"] = {ACTION_NAMES[b]: s.tolist() for b, s in shares.items()} | {
        "strength": args.strength
    }
    save_weights(args.out, net, half=half, **extra)
    for b in shares:
        print(f"{ACTION_NAMES[b]} bias now {net.policy[b].bias.tolist()}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
