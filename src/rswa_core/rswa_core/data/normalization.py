"""Running statistics for PPO's observation and reward normalisation (the recipe of CleanRL's
ppo_continuous_action and SB3's VecNormalize). Plain numpy; the learner owns them, and the
observation statistics travel to actors and into exported policies as the policy's own tensors.
"""

from __future__ import annotations

import numpy as np

EPSILON = 1e-8


class RunningMoments:
    """Mean and variance of everything seen so far, merged a batch at a time (Chan et al.'s
    parallel update, as VecNormalize's RunningMeanStd)."""

    def __init__(self, shape: tuple[int, ...] = ()):
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = EPSILON  # VecNormalize's start: the first batch all but replaces the prior

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, np.float64)
        n = batch.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = batch.mean(0), batch.var(0)
        delta, total = batch_mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var + EPSILON)

    def state(self) -> dict:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state(self, state: dict) -> None:
        self.mean = np.asarray(state["mean"], np.float64)
        self.var = np.asarray(state["var"], np.float64)
        self.count = float(state["count"])


class RewardScaler:
    """Rewards divided by the running std of the discounted return, then clipped (VecNormalize's
    reward scaling). The return accumulates along each trajectory in the rollout and restarts at
    each segment (an episode, or an actor's stream in this rollout)."""

    def __init__(self, gamma: float, clip: float):
        self.gamma, self.clip = gamma, clip
        self.returns = RunningMoments()

    def __call__(self, reward: np.ndarray, segment_end: np.ndarray) -> np.ndarray:
        """reward, segment_end [T] in time order (RolloutBuffer.concatenated()) -> scaled rewards [T]."""
        discounted = np.empty(len(reward), np.float64)
        running = 0.0
        for t, r in enumerate(reward):
            running = running * self.gamma + float(r)
            discounted[t] = running
            if segment_end[t]:
                running = 0.0
        self.returns.update(discounted)
        return np.clip(reward / self.returns.std, -self.clip, self.clip).astype(np.float32)

    def state(self) -> dict:
        return self.returns.state()

    def load_state(self, state: dict) -> None:
        self.returns.load_state(state)

    @property
    def scale(self) -> float:
        """Env reward units per scaled unit: a value learned on scaled rewards times this is in env units."""
        return float(self.returns.std)
