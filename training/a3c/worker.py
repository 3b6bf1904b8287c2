"""One actor-learner: its own environments, its own copy of the network, and rollouts turned
into gradients, A3C's one per rollout or PPO's one per minibatch. It talks to the global model
through two calls only (``pull`` the weights, ``push`` the gradients), so the same unit runs in a
local process or as a Ray actor."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from hpsp.agents.mdsl.network import MemoryDecisionNetwork
from hpsp.agents.mdsl.policy import action_table, env_actions
from hpsp.platform.env.metrics import counted_task_time_s
from hpsp.training.a3c.losses import (
    LossParts,
    actor_critic_loss,
    gae_advantages,
    log_probs_and_entropy,
    n_step_returns,
    ppo_loss,
    teacher_cross_entropy,
)

Gradients = list[torch.Tensor | None]  # one per parameter, in parameters() order


@dataclass(frozen=True)
class PPOSettings:
    """How a PPO worker learns a rollout (``A3CConfig``'s PPO fields)."""

    epochs: int = 2
    minibatches: int = 4
    clip_ratio: float = 0.2
    gae_lambda: float = 0.95
    value_clip: float = 0.0


@dataclass
class RolloutStats:
    """What one rollout measured, for the logs."""

    steps: int
    loss: LossParts  # A3C's one; PPO's means over its minibatches
    grad_norm: float
    # Episodes that ended: seed, return, length (steps), reward_<term> sums and the metrics.
    finished: list[dict] = field(default_factory=list)
    updates: int = 1  # gradients pushed
    skipped: int = 0  # gradients withheld for a non-finite loss


@dataclass
class Rollout:
    """n steps of every environment, flattened time-major (step 0's environments first)."""

    observations: dict[str, torch.Tensor]  # (T*B, ...) each
    memory: torch.Tensor  # (T*B, span, code): the memory each step was acted on
    actions: torch.Tensor  # (T*B, branches)
    returns: torch.Tensor  # (T*B,) n-step returns (A3C) or GAE's advantages plus values (PPO)
    finished: list[dict]  # the episodes that ended
    teacher_actions: torch.Tensor | None = None  # (T*B, branches): kickstarting's labels
    values: torch.Tensor | None = None  # (T*B,) the critic's values when acted on
    log_probs: torch.Tensor | None = None  # (T*B,) the actions' log-probabilities then
    advantages: torch.Tensor | None = None  # (T*B,) PPO: GAE's


def to_tensors(observations: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Observations of several environments as one batch."""
    return {
        k: torch.as_tensor(np.stack([o[k] for o in observations]))
        for k in observations[0]
        if k != "depth"
    }


@dataclass(frozen=True)
class UpdateReport:
    """A worker's report of one update: the run's frames after it, the worker's rate, the
    rollout's losses (``update_summary``), how many of its gradients a non-finite loss withheld,
    the worker's
    random streams (for an exact resume) and the run's update count (-1 until the pool sets
    it)."""

    rank: int
    frames: int
    fps: float
    stats: dict
    skipped: int
    rng: dict
    updates: int = -1


@dataclass(frozen=True)
class EpisodeReport:
    """An episode a worker finished: the run's frames when it was reported, its record."""

    rank: int
    frames: int
    episode: dict


class Worker:
    """Steps ``num_envs`` environments side by side with one local network, inferring their
    actions in one batch, and turns n steps of all of them into one gradient (A3C) or into one
    per minibatch of several epochs over them (PPO, ``learn``).

    An environment whose episode ends inside a rollout is reset and goes on (its memory starts
    again); the return of its last step is cut there: bootstrapped from the final state's value
    when the episode was truncated, zero when it terminated. A time limit is terminal for the
    return when the network reads the game features, which hold the time left
    (``time_left_s``): the timeout is then part of the task the learner sees coming (Pardo et
    al., 2018, "Time limits in reinforcement learning"); without them, bootstrapped.

    Args:
        make_env: builds one Gymnasium environment (single learned slot).
        make_net: builds a network of the global model's shape.
        seed: the worker's seed (its environments' episodes and its action sampling).
        n_steps: steps per rollout and environment (the paper's t_max).
        gamma, value_coef, entropy_coef, max_grad_norm: the A3C hyperparameters.
        num_envs: environments stepped side by side (1 is the paper's A3C worker).
        teacher: kickstarting's teacher, a policy name for the learned slot ("" none): asked
            for its action in every state the learner visits; ``kickstart_weight`` (set before
            each rollout) weighs the cross-entropy of those actions in the loss.
        balanced: the branches whose teacher's labels that term class-balances.
        taught: the branches that term covers (None: every one).
        ppo: PPO's settings (None: A3C): ``learn`` then takes several epochs of minibatches
            over each rollout, with GAE's advantages in place of the n-step returns'.
        stage: the curriculum stage ``make_env``'s environments play (None: no curriculum);
            each episode's record says it, and ``enter_stage`` moves the worker on.
    """

    def __init__(
        self,
        make_env: Callable[[], object],
        make_net: Callable[[], MemoryDecisionNetwork],
        seed: int,
        n_steps: int = 20,
        gamma: float = 0.99,
        value_coef: float = 0.5,
        entropy_coef: float = 0.01,
        max_grad_norm: float = 40.0,
        num_envs: int = 1,
        teacher: str = "",
        balanced: tuple[int, ...] = (),
        taught: tuple[int, ...] | None = None,
        ppo: PPOSettings | None = None,
        stage: int | None = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.stage, self.teacher = stage, teacher
        self.envs = [make_env() for _ in range(num_envs)]
        self.teachers = [learned_slot_policy(env, teacher) for env in self.envs] if teacher else []
        self.kickstart_weight = 0.0
        self.balanced, self.taught = balanced, taught
        self.net = make_net()
        self.timeout_terminal = self.net.cfg.use_features  # the time left is observed
        self.table = action_table(self.net.cfg)  # a categorical head's combinations
        self.n_steps, self.gamma, self.ppo = n_steps, gamma, ppo
        self.value_coef, self.entropy_coef, self.max_grad_norm = (
            value_coef,
            entropy_coef,
            max_grad_norm,
        )
        self.generator = torch.Generator().manual_seed(seed)
        self._start_episodes(seed)
        # Seconds spent so far in each part of a rollout (benchmarks/train.py reads them):
        # stepping, acting (inference), and the gradient pass (batched forward and backward).
        self.seconds = {"env": 0.0, "forward": 0.0, "backward": 0.0}

    def _start_episodes(self, seed: int) -> None:
        """Every environment's first episode, environment k's seeded apart from its
        neighbours', and an empty memory."""
        self.obs, self.episodes = [], []
        for k, env in enumerate(self.envs):
            obs, info = env.reset(seed=seed + 7919 * k)
            self.obs.append(obs)
            self.episodes.append(self._new_episode(k, info))
        self.memory = self.net.initial_memory(len(self.envs))

    def enter_stage(self, stage: int, make_env: Callable[[], object]) -> None:
        """Goes on to curriculum ``stage``: its environments replace the worker's (the
        episodes under way are dropped), seeded from the worker's action stream."""
        for env in self.envs:
            env.close()
        self.stage = stage
        self.envs = [make_env() for _ in self.envs]
        if self.teacher:
            self.teachers = [learned_slot_policy(env, self.teacher) for env in self.envs]
        self._start_episodes(int(torch.randint(2**30, (1,), generator=self.generator)))

    def rng_state(self) -> dict:
        """The worker's random streams (its action sampling and each environment's) as plain
        values and an array, to pass between processes and keep in a checkpoint."""
        return {
            "actions": self.generator.get_state().numpy(),
            "envs": [env.unwrapped.np_random.bit_generator.state for env in self.envs],
        }

    def set_rng_state(self, state: dict) -> None:
        """Continues the random streams of ``rng_state()`` (the episodes under way are not
        restored: each environment starts a new one from where its stream stood)."""
        if len(state["envs"]) != len(self.envs):
            raise ValueError(f"rng state of {len(state['envs'])} environments for {len(self.envs)}")
        self.generator.set_state(torch.as_tensor(np.asarray(state["actions"]), dtype=torch.uint8))
        for k, (env, env_state) in enumerate(zip(self.envs, state["envs"], strict=True)):
            env.unwrapped.np_random.bit_generator.state = env_state
            self.obs[k], info = env.reset()
            self.episodes[k] = self._new_episode(k, info)
        self.memory = self.net.initial_memory(len(self.envs))

    @property
    def frame_skip(self) -> int:
        return self.envs[0].unwrapped.scenario.frame_skip

    def pull(self, state_dict: dict[str, torch.Tensor]) -> None:
        """Takes the global model's weights."""
        self.net.load_state_dict(state_dict)

    def _value(self, observations: list[dict], memory: torch.Tensor) -> torch.Tensor:
        start = time.perf_counter()
        with torch.no_grad():
            value = self.net(to_tensors(observations), memory).value
        self.seconds["forward"] += time.perf_counter() - start
        return value

    def collect(self) -> Rollout:
        """Runs ``n_steps`` steps of every environment, acting without gradients, and keeps
        what the gradient pass needs: each step's observations, the memory they were acted on,
        the actions, and the n-step returns."""
        B = len(self.envs)
        observations, memories, actions, teacher_actions = [], [], [], []
        rewards, terminated, truncated, next_values, values, log_probs = [], [], [], [], [], []
        finished = []
        for _ in range(self.n_steps):
            start = time.perf_counter()
            batch = to_tensors(self.obs)
            with torch.no_grad():
                out = self.net(batch, self.memory)
                action = torch.stack(
                    [torch.multinomial(branch.softmax(-1), 1, generator=self.generator)[:, 0]
                     for branch in out.logits], dim=1,
                )  # fmt: skip
                if self.ppo is not None:  # the ratio's denominator; A3C reads none
                    log_probs.append(log_probs_and_entropy(out.logits, action)[0])
            values.append(out.value)
            observations.append(batch)
            memories.append(self.memory)
            memory = out.memory
            if self.teachers:
                teacher_actions.append(torch.as_tensor(np.stack([
                    self._teacher_action(k) for k in range(B)]), dtype=torch.int64))  # fmt: skip
            stepped = time.perf_counter()
            self.seconds["forward"] += stepped - start
            step_rewards = torch.zeros(B)
            term, trunc = torch.zeros(B, dtype=torch.bool), torch.zeros(B, dtype=torch.bool)
            final: dict[int, dict] = {}
            played = env_actions(self.table, action.numpy().astype(np.int64))
            for k, env in enumerate(self.envs):
                obs, reward, t, u, info = env.step(played[k])
                if u and self.timeout_terminal:  # a timeout it saw coming ends its return
                    t, u = True, False
                step_rewards[k], term[k], trunc[k] = float(reward), bool(t), bool(u)
                record = self.episodes[k]
                record["return"] += float(reward)
                record["length"] += 1
                for key, value in info.items():
                    if key.startswith("reward_"):
                        record[key] = record.get(key, 0.0) + float(value)
                if info.get("died") or info.get("respawned"):
                    memory = _forget(memory, k)  # as a ckpt policy forgets there
                if self.teachers:
                    for event, hook in (("died", "on_death"), ("respawned", "on_respawn")):
                        if info.get(event) and hasattr(self.teachers[k], hook):
                            getattr(self.teachers[k], hook)()
                if t or u:
                    limit_s = env.unwrapped.scenario.time_limit_s
                    finished.append(episode_row(record, info.get("metrics", {}), limit_s))
                    if u:
                        final[k] = obs
                    obs, reset_info = env.reset()
                    self.episodes[k] = self._new_episode(k, reset_info)
                self.obs[k] = obs
            self.seconds["env"] += time.perf_counter() - stepped
            step_next = torch.zeros(B)
            if final:  # a truncated episode is bootstrapped from its final state
                rows = list(final)
                step_next[rows] = self._value([final[k] for k in rows], memory[rows])
            for k in np.flatnonzero((term | trunc).numpy()):
                memory = _forget(memory, int(k))
            self.memory = memory
            actions.append(action)
            rewards.append(step_rewards)
            terminated.append(term)
            truncated.append(trunc)
            next_values.append(step_next)
        next_values[-1] = torch.where(
            terminated[-1] | truncated[-1], next_values[-1], self._value(self.obs, self.memory)
        )
        steps = [torch.stack(x) for x in (rewards, terminated, truncated, next_values)]
        advantages = None
        if self.ppo is None:
            returns = n_step_returns(*steps, self.gamma)
        else:
            rewards_, terminated_, truncated_, next_ = steps
            advantages = gae_advantages(rewards_, torch.stack(values), terminated_, truncated_,
                                        next_, self.gamma, self.ppo.gae_lambda)  # fmt: skip
            returns = advantages + torch.stack(values)
            advantages = advantages.flatten()
        # Time-major, as the returns flatten: step 0's environments first.
        return Rollout(
            {k: torch.cat([o[k] for o in observations]) for k in observations[0]},
            torch.cat(memories),
            torch.cat(actions),
            returns.flatten(),
            finished,
            torch.cat(teacher_actions) if teacher_actions else None,
            torch.cat(values),
            torch.cat(log_probs) if log_probs else None,
            advantages,
        )

    def _teacher_action(self, k: int) -> np.ndarray:
        """What environment ``k``'s teacher would do now, from what it perceives."""
        teacher = self.teachers[k]
        seen = self.envs[k].unwrapped.perception() if teacher.reads == "perception" else self.obs[k]
        return np.asarray(teacher.act(seen), dtype=np.int64)

    def _new_episode(self, k: int, reset_info: dict) -> dict:
        """The running record of environment ``k``'s new episode (its teacher starts it too)."""
        if self.teachers:
            self.teachers[k].reset(reset_info.get("seed"))
        scenario = self.envs[k].unwrapped.scenario.name  # episodes.csv's where runs mix some
        record = {"seed": reset_info.get("seed"), "scenario": scenario, "return": 0.0, "length": 0}
        return record if self.stage is None else record | {"stage": self.stage}

    def gradients(self, rollout: Rollout) -> tuple[list[torch.Tensor | None], RolloutStats]:
        """The A3C loss's gradients (one tensor per parameter, in ``parameters()`` order) over
        a rollout, in one forward pass over all its steps and environments: the memory holds
        detached codes, so the gradients equal those of a graph kept step by step, at a fraction
        of the cost (the weights are read once, not once a step). A non-finite loss gives no
        gradients (None) so that nothing of it reaches the global model."""
        start = time.perf_counter()
        out = self.net(rollout.observations, rollout.memory)
        parts = actor_critic_loss(
            out.logits,
            rollout.actions,
            out.value,
            rollout.returns,
            self.value_coef,
            self.entropy_coef,
        )
        self._kickstart(parts, out.logits, rollout.teacher_actions)
        grads, norm = self._backward(parts.total, start)
        steps = len(rollout.returns)
        cut = withheld(grads)
        stats = RolloutStats(steps, parts, norm, rollout.finished, int(not cut), int(cut))
        return grads, stats

    def _kickstart(self, parts: LossParts, logits, teacher_actions) -> None:
        """Adds kickstarting's term to the loss, weighted, where the rollout has labels."""
        if teacher_actions is None:
            return
        kickstart = teacher_cross_entropy(logits, teacher_actions, self.balanced, self.taught)
        parts.kickstart = float(kickstart.detach())
        if self.kickstart_weight > 0:
            parts.total = parts.total + self.kickstart_weight * kickstart

    def _backward(self, total: torch.Tensor, start: float) -> tuple[Gradients, float]:
        """The loss's gradients, clipped, and their norm; a non-finite loss gives none (every
        entry None) so that nothing of it reaches the global model."""
        self.net.zero_grad()
        if not math.isfinite(float(total.detach())):
            return [None for _ in self.net.parameters()], math.nan
        total.backward()
        norm = float(torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.max_grad_norm))
        grads = [None if p.grad is None else p.grad.detach().clone() for p in self.net.parameters()]
        self.seconds["backward"] += time.perf_counter() - start
        return grads, norm

    def rollout(self) -> tuple[Gradients, RolloutStats]:
        """Collects ``n_steps`` steps of every environment and returns their gradients and
        statistics (``collect`` then ``gradients``): A3C's update."""
        return self.gradients(self.collect())

    def minibatches(self, rollout: Rollout) -> Iterator[tuple[Gradients, LossParts, float]]:
        """PPO's gradients over a rollout: ``epochs`` passes, each over ``minibatches`` random
        minibatches (drawn from the worker's action stream, which a checkpoint keeps), yielding
        each one's gradients (every entry None for a non-finite loss), loss and norm. Each is
        computed with the network as it stands when the caller resumes the generator, so that
        a caller that pushes a minibatch's gradients and pulls the new weights before asking
        for the next learns as PPO does; the ratio and the clip are taken against the policy
        that acted. A sample's memory is the one it was acted on (codes kept in the rollout),
        so a minibatch of samples from anywhere in the rollout needs no sequence."""
        ppo, n = self.ppo, len(rollout.returns)
        for _ in range(ppo.epochs):
            order = torch.randperm(n, generator=self.generator)
            for rows in order.tensor_split(ppo.minibatches):
                start = time.perf_counter()
                obs = {k: v[rows] for k, v in rollout.observations.items()}
                out = self.net(obs, rollout.memory[rows])
                advantages = rollout.advantages[rows]
                if len(rows) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                parts = ppo_loss(out.logits, rollout.actions[rows], out.value,
                                 rollout.log_probs[rows], rollout.values[rows], advantages,
                                 rollout.returns[rows], ppo.clip_ratio, ppo.value_clip,
                                 self.value_coef, self.entropy_coef)  # fmt: skip
                teacher = rollout.teacher_actions
                self._kickstart(parts, out.logits, None if teacher is None else teacher[rows])
                grads, norm = self._backward(parts.total, start)
                yield grads, parts, norm

    def learn(self, push: Callable[[Gradients], None], pull: Callable[[], dict]) -> RolloutStats:
        """One rollout learnt: A3C's one gradient or PPO's one per minibatch, each handed to
        ``push`` (the global model's step); between PPO's minibatches the weights are taken
        again from ``pull``. A non-finite loss's gradients are withheld and counted."""
        if self.ppo is None:
            grads, stats = self.rollout()
            if not stats.skipped:
                push(grads)
            return stats
        rollout = self.collect()
        parts_seen, norms, skipped = [], [], 0
        total = self.ppo.epochs * self.ppo.minibatches
        for i, (grads, parts, norm) in enumerate(self.minibatches(rollout)):
            if withheld(grads):
                skipped += 1
            else:
                push(grads)
                parts_seen.append(parts)
                norms.append(norm)
            if i + 1 < total:
                self.pull(pull())
        return RolloutStats(len(rollout.returns), _mean_parts(parts_seen),
                            float(np.mean(norms)) if norms else math.nan, rollout.finished,
                            updates=len(norms), skipped=skipped)  # fmt: skip

    def close(self) -> None:
        for env in self.envs:
            env.close()


def withheld(grads: Gradients) -> bool:
    """Whether a loss's gradients were withheld (non-finite): a frozen parameter alone has
    None, every parameter None only then."""
    return all(g is None for g in grads)


def _mean_parts(parts: list[LossParts]) -> LossParts:
    """The means of several minibatches' losses (NaN where there were none)."""
    names = ("policy", "value", "entropy", "kickstart", "clip_fraction", "approx_kl")
    means = {k: float(np.mean([getattr(p, k) for p in parts])) if parts else math.nan
             for k in names}  # fmt: skip
    return LossParts(torch.tensor(means["policy"]), **means)


def episode_row(record: dict, metrics: dict, time_limit_s: float) -> dict:
    """An ended episode's row of episodes.csv: its running record and its metrics, with the
    episode's own time as ``episode_time_s`` and ``task_time_s`` as the figures count it (a
    failure at the time limit)."""
    row = record | metrics
    if "task_time_s" in metrics:
        time_s = metrics["task_time_s"]
        counted = counted_task_time_s(metrics["outcome"], time_s, time_limit_s)
        row |= {"episode_time_s": time_s, "task_time_s": counted}
    return row


def _forget(memory: torch.Tensor, row: int) -> torch.Tensor:
    """The memory with environment ``row``'s past cleared (a new tensor: the old one may be in
    the graph of this rollout)."""
    keep = torch.ones(memory.shape[0], 1, 1)
    keep[row] = 0.0
    return memory * keep


def learned_slot_policy(env, name: str):
    """The policy ``name`` made for ``env``'s learned slot (to ask, not to act: kickstarting's
    teacher); ValueError names an unknown policy."""
    from hpsp.platform.env.policies import make_policy, policy_context

    env = env.unwrapped
    return make_policy(name, policy_context(env.scenario, env.slot,
                                            observation_space=env.observation_space,
                                            action_space=env.action_space))  # fmt: skip
