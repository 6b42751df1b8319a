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


def train_local(cfg: TrainConfig, env, eval_env=None, progress: Callable[[int, LoopResult], None] | None = None,
                ) -> tuple[LoopResult, object]:
    """Train cfg.algo on env for cfg.total_env_steps; returns (result, learner)."""
    obs_dim = env.observation_space.shape[0]
    action_dim = env.action_space.shape[0]
    learner = make_learner(cfg, obs_dim, action_dim, env.action_space.low, env.action_space.high)
    actor = PolicyActor(learner.spec, seed=cfg.seed + 2)
    actor.load_weights(learner.policy_state())  # PPO acts with its initial policy from step 1
    on_policy = cfg.algo == "ppo"
    if on_policy:
        rollout = RolloutBuffer()
    else:
        k_masks = cfg.ensemble.k if cfg.ensemble.weighting == "bootstrapped" else 0
        replay = ReplayBuffer(cfg.replay_size, obs_dim, action_dim, cfg.seed + 3, k_masks, cfg.ensemble.bootstrap_p)
    batch_size = cfg.algo_params().batch_size if not on_policy else 0
    result, start = LoopResult(), time.perf_counter()
    update_debt = 0.0
    obs, _ = env.reset(seed=cfg.seed)
    episode_return = 0.0

    for step in range(1, cfg.total_env_steps + 1):
        warming_up = not on_policy and step <= cfg.warmup_steps
        a_norm, a_env, log_prob = actor.act(obs, random=warming_up)
        next_obs, reward, terminated, truncated, _ = env.step(a_env)
        episode_return += float(reward)
        if on_policy:
            rollout.add("local", obs[None], a_norm[None], [reward], next_obs[None], [terminated], [truncated],
                        [log_prob])
        else:
            replay.add(obs[None], a_norm[None], np.float32([reward]), next_obs[None], np.float32([terminated]))
        # obs <- next_obs, except at an episode boundary where the env restarts.
        if terminated or truncated:
            result.episode_returns.append(episode_return)
            episode_return = 0.0
            obs, _ = env.reset()
        else:
            obs = next_obs

        if on_policy and len(rollout) >= cfg.ppo.rollout_steps:
            result.last_stats = learner.update(rollout.concatenated())
            rollout.clear()
            actor.load_weights(learner.policy_state())
            result.updates += 1
        elif not on_policy and not warming_up:
            update_debt += cfg.updates_per_step
            while update_debt >= 1.0:
                result.last_stats = learner.update(replay.sample(batch_size, learner.device))
                update_debt -= 1.0
                result.updates += 1
            actor.load_weights(learner.policy_state())

        if eval_env is not None and cfg.eval_episodes and step % cfg.eval_every == 0 and actor.has_weights:
            result.evaluations.append((step, evaluate(actor, eval_env, cfg.eval_episodes, cfg.seed + 10_000)))
        if progress is not None:
            progress(step, result)
    result.seconds = time.perf_counter() - start
    return result, learner
