"""Evaluation, one of a run's roles: the deterministic policy's return on the eval_every schedule,
the best so far, and the evaluation that met stop_at_return."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from rswa_core import seeds
from rswa_core.acting.envs import make_env
from rswa_core.acting.policy import PolicyActor
from rswa_core.config import TrainConfig


@dataclass
class Episodes:
    returns: list[float]  # undiscounted, per episode
    discounted_returns: list[float]  # from each episode's first state, with the algorithm's gamma
    start_obs: np.ndarray  # [episodes, obs_dim]

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))


def run_episodes(actor: PolicyActor, env, episodes: int, seed: int, gamma: float = 0.99) -> Episodes:
    """`episodes` deterministic-policy episodes, episode i seeded seed + i."""
    returns, discounted, starts = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        starts.append(obs)
        done, total, total_discounted, discount = False, 0.0, 0.0, 1.0
        while not done:
            _, env_action, _ = actor.act(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(env_action)
            total += float(reward)
            total_discounted += discount * float(reward)
            discount *= gamma
            done = terminated or truncated
        returns.append(total)
        discounted.append(total_discounted)
    return Episodes(returns, discounted, np.asarray(starts, np.float32))


def evaluate(actor: PolicyActor, env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of `episodes` deterministic-policy episodes."""
    return run_episodes(actor, env, episodes, seed).mean_return


class Evaluator:
    """When the next evaluation is due, the last and the best (each (env_steps, return)), and the
    evaluation that met stop_at_return, once one has (the run then stops)."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.env = make_env(cfg.env, cfg.seed + seeds.EVALUATION)
        self.next_at = cfg.eval_every
        self.last: tuple[int, float] | None = None
        self.best: tuple[int, float] | None = None
        self.last_update = -1  # the update step of the policy last evaluated
        self.stop_at_return_met: dict | None = None

    def resume(self, records: list[dict]) -> None:
        """The last and the best of a resumed run's evaluations (evaluations.jsonl's records)."""
        if records:
            self.last, self.last_update = (records[-1]["env_steps"], records[-1]["return"]), records[-1]["update_step"]
            best = max(records, key=lambda e: e["return"])
            self.best = (best["env_steps"], best["return"])

    def due(self, env_steps: int) -> bool:
        """At each multiple of eval_every, until an evaluation meets the target: a distributed run's
        actors still send data while it stops, and its last evaluation is the one that met it."""
        return self.stop_at_return_met is None and bool(self.cfg.eval_episodes) and env_steps >= self.next_at

    def scheduled(self, at: int) -> None:
        """The next evaluation after one at `at` env steps."""
        while self.next_at <= at:
            self.next_at += self.cfg.eval_every

    def run(self, actor: PolicyActor, value_estimate: Callable[[np.ndarray], np.ndarray], at: int, update_step: int,
            clock: Callable[[], tuple[float, float]], write: Callable[[dict], None],
            log: Callable[[str], None]) -> float:
        """Evaluates `actor`, the policy of update_step, at `at` env steps; writes evaluations.jsonl's
        record, then logs it; returns its mean return. The record holds the learner's value of the
        episodes' first states beside the discounted return they then got (its bias). clock() is the
        run's (wall, CPU) seconds."""
        cfg = self.cfg
        episodes = run_episodes(actor, self.env, cfg.eval_episodes, cfg.seed + seeds.EVALUATION,
                                cfg.algo_params().gamma)
        ret = episodes.mean_return
        value = value_estimate(episodes.start_obs)
        wall_s, cpu_s = (round(s, 2) for s in clock())
        self.last, self.last_update = (at, ret), update_step
        if self.best is None or ret > self.best[1]:
            self.best = (at, ret)
        write({"env_steps": at, "return": ret, "episodes": cfg.eval_episodes, "update_step": update_step,
               "wall_s": wall_s, "cpu_s": cpu_s, "value_estimate": float(np.mean(value)),
               "discounted_return": float(np.mean(episodes.discounted_returns))})
        log(f"eval at {at} env steps: return {ret:.1f}")
        target = cfg.stop_at_return
        if target is not None and ret >= target and self.stop_at_return_met is None:
            self.stop_at_return_met = {"stop_at_return": target, "return": ret, "env_steps": at,
                                       "update_step": update_step, "wall_s": wall_s}
            log(f"return {ret:.1f} >= stop_at_return {target:g}: stopping after {at} env steps and {wall_s:.0f} s")
        return ret
