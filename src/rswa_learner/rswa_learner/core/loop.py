"""Single-process training on any Gymnasium-style env: the reference loop the distributed run must match.

The env is passed in (rswa_actor.envs.make_env builds MuJoCo and DM Control ones), so this module
imports no simulator and no ROS.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .acting import PolicyActor
from .buffers import ReplayBuffer, RolloutBuffer
from .config import TrainConfig
from .factory import make_learner


@dataclass
class LoopResult:
    episode_returns: list[float] = field(default_factory=list)
    episode_end_steps: list[int] = field(default_factory=list)  # env step at which each episode ended
    evaluations: list[tuple[int, float]] = field(default_factory=list)  # (env_steps, mean return)
    last_stats: dict = field(default_factory=dict)
    updates: int = 0
    seconds: float = 0.0


def evaluate(actor: PolicyActor, env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of `episodes` deterministic-policy episodes."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            _, env_action, _ = actor.act(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(env_action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


class LocalTrainer:
    """Single-process training of cfg.algo on env, stepped in chunks (run(until)); its whole state
    checkpoints (state / load_state), so a killed run continues where its checkpoint left it."""

    def __init__(self, cfg: TrainConfig, env, eval_env=None):
        self.cfg, self.env, self.eval_env = cfg, env, eval_env
        obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
        self.learner = make_learner(cfg, obs_dim, action_dim, env.action_space.low, env.action_space.high)
        self.actor = PolicyActor(self.learner.spec, seed=cfg.seed + 2)
        self.actor.load_weights(self.learner.policy_state())  # PPO acts with its initial policy from step 1
        self.on_policy = cfg.algo == "ppo"
        if self.on_policy:
            self.rollout = RolloutBuffer()
        else:
            k_masks = cfg.ensemble.k if cfg.ensemble.weighting == "bootstrapped" else 0
            self.replay = ReplayBuffer(cfg.replay_size, obs_dim, action_dim, cfg.seed + 3, k_masks,
                                       cfg.ensemble.bootstrap_p)
        self.batch_size = cfg.algo_params().batch_size if not self.on_policy else 0
        self.result = LoopResult()
        self.step = 0  # env steps done
        self.update_debt = 0.0
        self._obs = None  # None: the env must be reset before the next step
        self._episode_return = 0.0

    def state(self) -> dict:
        """Everything but the env's own state: a resumed run starts a fresh episode. PPO's partial
        rollout is dropped too (on-policy data of a policy that the resumed run may not reproduce)."""
        s = {"learner": self.learner.state(), "step": self.step, "update_debt": self.update_debt,
             "updates": self.result.updates, "actor_rng": self.actor.rng.bit_generator.state}
        if not self.on_policy:
            s["replay"] = self.replay.state()
        return s

    def load_state(self, s: dict) -> None:
        self.learner.load_state(s["learner"])
        self.actor.load_weights(self.learner.policy_state())
        self.actor.rng.bit_generator.state = s["actor_rng"]
        self.step, self.update_debt, self.result.updates = int(s["step"]), float(s["update_debt"]), int(s["updates"])
        if not self.on_policy:
            self.replay.load_state(s["replay"])
        self._obs = None

    def run(self, until: int | None = None, progress: Callable[[int, LoopResult], None] | None = None) -> LoopResult:
        """Steps the env until `until` env steps (default: cfg.total_env_steps) are done."""
        cfg, learner, actor, env, result = self.cfg, self.learner, self.actor, self.env, self.result
        until = cfg.total_env_steps if until is None else min(until, cfg.total_env_steps)
        start = time.perf_counter()
        if self._obs is None:
            self._obs, _ = env.reset(seed=cfg.seed + self.step)
            self._episode_return = 0.0
        obs = self._obs
        while self.step < until:
            self.step += 1
            step = self.step
            warming_up = not self.on_policy and step <= cfg.warmup_steps
            a_norm, a_env, log_prob = actor.act(obs, random=warming_up)
            next_obs, reward, terminated, truncated, _ = env.step(a_env)
            self._episode_return += float(reward)
            if self.on_policy:
                self.rollout.add("local", obs[None], a_norm[None], [reward], next_obs[None], [terminated],
                                 [truncated], [log_prob])
            else:
                self.replay.add(obs[None], a_norm[None], np.float32([reward]), next_obs[None],
                                np.float32([terminated]))
            # obs <- next_obs, except at an episode boundary where the env restarts.
            if terminated or truncated:
                result.episode_returns.append(self._episode_return)
                result.episode_end_steps.append(step)
                self._episode_return = 0.0
                obs, _ = env.reset()
            else:
                obs = next_obs

            if self.on_policy and len(self.rollout) >= cfg.ppo.rollout_steps:
                result.last_stats = learner.update(self.rollout.concatenated())
                self.rollout.clear()
                actor.load_weights(learner.policy_state())
                result.updates += 1
            elif not self.on_policy and not warming_up:
                self.update_debt += cfg.updates_per_step
                while self.update_debt >= 1.0:
                    result.last_stats = learner.update(self.replay.sample(self.batch_size, learner.device))
                    self.update_debt -= 1.0
                    result.updates += 1
                actor.load_weights(learner.policy_state())

            if self.eval_env is not None and cfg.eval_episodes and step % cfg.eval_every == 0:
                result.evaluations.append((step, evaluate(actor, self.eval_env, cfg.eval_episodes,
                                                          cfg.seed + 10_000)))
            if progress is not None:
                progress(step, result)
        self._obs = obs
        result.seconds += time.perf_counter() - start
        return result


def train_local(cfg: TrainConfig, env, eval_env=None, progress: Callable[[int, LoopResult], None] | None = None,
                ) -> tuple[LoopResult, object]:
    """Train cfg.algo on env for cfg.total_env_steps; returns (result, learner)."""
    trainer = LocalTrainer(cfg, env, eval_env)
    return trainer.run(progress=progress), trainer.learner
