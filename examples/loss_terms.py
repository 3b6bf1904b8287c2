"""Which term of a run's A3C loss moves its policy, and which way each moves one action.

    python examples/loss_terms.py runs/experiments/clearer-finetune/rl-bc --checkpoints \\
        models/clearer-bc-one-defender.pt runs/experiments/clearer-finetune/rl-bc/latest.pt

One worker of the run (its config.json: scenario, rewards, n_steps, environments, coefficients,
kickstarting teacher) collects ROLLOUTS rollouts with each checkpoint's policy, as training does,
and the gradient of each weighted term of the loss is taken apart on every rollout: the policy
gradient, the critic (times value_coef), the entropy bonus (times -entropy_coef) and the
teacher's cross-entropy (times its weight at the checkpoint's frames). Per term, the means over
the rollouts of:

- its loss and the norm of its gradient;
- its share of the update: the projection of its gradient on the whole loss's, <g_t, g> / |g|^2
  (the shares add up to 1);
- its push on ACTION (default weapon=attack): the first-order change in the mean probability
  of that action over the rollout's states (how often the policy takes it there), per unit of
  learning rate, for a plain gradient step (-<g_t, h>, h the gradient of that mean) and for an Adam
  step (each weight's gradient divided by the square root of Adam's second moment, from the
  run's latest.pt, as Adam divides it; momentum left out). Positive: the term asks for the
  action more often. Given on the rollout's own states, and on the previous rollout's, which
  the gradient did not see: what the step does to the policy where it was not taken.

The mean probability of ACTION in the states visited, and how often the teacher took it there,
are given beside.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import numpy as np
import torch
from tqdm import tqdm

from hpsp.platform.env.spaces import ACTION_BRANCHES, ACTION_NAMES
from hpsp.training.a3c.config import kickstart_weight, make_config
from hpsp.training.a3c.losses import loss_terms, teacher_cross_entropy
from hpsp.training.a3c.trainer import initial_network, make_env, make_worker
from hpsp.training.commands import UsageError

TERMS = ("policy", "value", "entropy", "kickstart")  # the table's order


def parse_action(text: str) -> tuple[int, int]:
    """(branch index, value index) of "branch=value"; UsageError names the parameter."""
    branch, _, value = text.partition("=")
    values = dict(ACTION_BRANCHES).get(branch)
    if values is None or value not in values:
        choices = [f"{b}={v}" for b, vs in ACTION_BRANCHES for v in vs[1:]]
        raise UsageError(f"--action: '{text}' is no action; choose one of {choices}")
    return ACTION_NAMES.index(branch), values.index(value)


def adam_scale(run: Path, net: torch.nn.Module) -> torch.Tensor | None:
    """1 / (sqrt(v) + eps) for every trainable weight, flat, Adam's second moment v from the
    run's latest.pt (None when it has none)."""
    path = run / "latest.pt"
    if not path.exists():
        return None
    optimizer = torch.load(path, map_location="cpu", weights_only=False).get("optimizer") or {}
    state, groups = optimizer.get("state", {}), optimizer.get("param_groups", [{}])
    params = list(net.parameters())
    if len(state) != len(params) or "exp_avg_sq" not in state.get(0, {}):
        return None
    eps = groups[0].get("eps", 1e-8)
    return torch.cat([(1.0 / (state[i]["exp_avg_sq"].sqrt() + eps)).flatten()
                      for i, p in enumerate(params) if p.requires_grad])  # fmt: skip


def flat(grads, params) -> torch.Tensor:
    return torch.cat([(torch.zeros_like(p) if g is None else g).flatten()
                      for g, p in zip(grads, params, strict=True)])  # fmt: skip


def term_weights(cfg, frames: int) -> dict[str, float]:
    """Each term's weight in the run's loss after ``frames`` (the teacher's only with one)."""
    out = {"policy": 1.0, "value": cfg.value_coef, "entropy": -cfg.entropy_coef}
    return out | ({"kickstart": kickstart_weight(cfg, frames)} if cfg.kickstart_teacher else {})


def rollout_figures(
    worker, rollout, weights: dict, action: tuple[int, int], scale=None, elsewhere=None
) -> tuple[dict, torch.Tensor]:
    """One rollout's figures, {term: {"loss", "norm", "share", "push_{plain,adam}_{here,
    elsewhere}"}}, "p_action" and "teacher_action", and h, the gradient of the mean
    probability of ``action`` over the rollout's states. The pushes are on those states
    ("here") and on the states whose h is ``elsewhere`` (another rollout's), for a plain and an
    Adam step (NaN without ``scale`` or ``elsewhere``)."""
    branch, value = action
    params = [p for p in worker.net.parameters() if p.requires_grad]
    out = worker.net(rollout.observations, rollout.memory)
    parts = loss_terms(out.logits, rollout.actions, out.value, rollout.returns)
    figures = {"teacher_action": np.nan}
    if "kickstart" in weights:
        parts["kickstart"] = teacher_cross_entropy(
            out.logits, rollout.teacher_actions, worker.balanced, worker.taught
        )
        taken = rollout.teacher_actions[:, branch] == value
        figures["teacher_action"] = float(taken.float().mean())
    p_action = torch.softmax(out.logits[branch], dim=-1)[:, value].mean()
    figures["p_action"] = float(p_action.detach())

    def grad(y):
        return flat(torch.autograd.grad(y, params, retain_graph=True, allow_unused=True), params)

    h = grad(p_action)
    g = {t: w * grad(parts[t]) for t, w in weights.items()}
    total = sum(g.values())
    for t, gt in g.items():
        steps = {"plain": gt, "adam": None if scale is None else gt * scale}
        figures[t] = {
            "loss": float(parts[t].detach()),
            "norm": float(gt.norm()),
            "share": float(gt @ total / (total @ total).clamp(min=1e-30)),
        } | {
            f"push_{step}_{where}": np.nan if d is None or on is None else float(-(d @ on))
            for step, d in steps.items()
            for where, on in (("here", h), ("elsewhere", elsewhere))
        }
    return figures, h


def measure(run: Path, checkpoint: str, rollouts: int, action: tuple[int, int], seed: int,
            progress: bool = True) -> dict:  # fmt: skip
    """``rollout_figures`` averaged over ``rollouts`` rollouts of one worker of the run acting
    with ``checkpoint``, each term's "weight" beside."""
    saved = json.loads((run / "config.json").read_text())
    cfg = make_config(**saved | {"init": checkpoint, "encoders": ""})
    env = make_env(cfg)
    try:
        net = initial_network(cfg, env)
    finally:
        env.close()
    frames = int(torch.load(checkpoint, map_location="cpu", weights_only=False).get("frames") or 0)
    weights = term_weights(cfg, frames)
    worker = make_worker(cfg, net.cfg, seed)
    worker.pull(net.state_dict())
    scale = adam_scale(run, worker.net)
    rows, h = [], None
    try:
        for _ in tqdm(range(rollouts), desc=Path(checkpoint).name, disable=not progress):
            figures, h = rollout_figures(worker, worker.collect(), weights, action, scale, h)
            rows.append(figures)
    finally:
        worker.close()
    out = {k: float(np.mean([r[k] for r in rows])) for k in ("p_action", "teacher_action")}
    for t, w in weights.items():
        out[t] = {k: mean([r[t][k] for r in rows]) for k in rows[0][t]} | {"weight": w}
    return out


def mean(values) -> float:
    """The mean of the values that are not NaN (the first rollout has no previous one)."""
    values = np.asarray(values, dtype=float)
    known = values[~np.isnan(values)]
    return float(known.mean()) if known.size else np.nan


def table(name: str, figures: dict, action: str) -> str:
    lines = [f"### {name}", "",
             f"p({action}) in the states visited: {figures['p_action']:.4f}; "
             f"the teacher's {action} there: {figures['teacher_action']:.4f}", "",
             f"| term | weight | loss | gradient norm | share of the update "
             f"| push on p({action}), plain step | Adam step "
             "| on the previous rollout's states, plain step | Adam step |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for t in TERMS:
        if t in figures:
            f = figures[t]
            lines.append(f"| {t} | {f['weight']:g} | {f['loss']:.4f} | {f['norm']:.4f} "
                         f"| {f['share']:+.3f} | {f['push_plain_here']:+.3g} "
                         f"| {f['push_adam_here']:+.3g} | {f['push_plain_elsewhere']:+.3g} "
                         f"| {f['push_adam_elsewhere']:+.3g} |")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", help="a run directory of `hpsp train` (its config.json)")
    p.add_argument(
        "--checkpoints", nargs="+", help="policies to measure (default: the run's latest.pt)"
    )
    p.add_argument(
        "--rollouts", type=int, default=100, help="rollouts per checkpoint (default 100)"
    )
    p.add_argument("--action", default="weapon=attack", help="the action whose push is given")
    p.add_argument("--seed", type=int, default=800_000, help="the worker's seed (default 800000)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    try:
        run = Path(args.run)
        if not (run / "config.json").is_file():
            raise UsageError(f"run: '{run}' has no config.json (not a run of `hpsp train`)")
        if args.rollouts < 1:
            raise UsageError(f"--rollouts must be at least 1, got {args.rollouts}")
        action = parse_action(args.action)
        checkpoints = args.checkpoints or [str(run / "latest.pt")]
        for path in checkpoints:
            if not Path(path).is_file():
                raise UsageError(f"--checkpoints: no file '{path}'")
    except UsageError as e:
        p.error(str(e))
    for path in checkpoints:
        figures = measure(run, path, args.rollouts, action, args.seed, not args.no_progress)
        print(table(path, figures, args.action) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
