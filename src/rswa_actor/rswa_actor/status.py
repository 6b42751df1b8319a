"""What an actor reports about itself (ActorStatus): counters kept by the acting loop.

No ROS here; the node copies a snapshot into its heartbeat message.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np


class ActorProgress:
    def __init__(self, recent: int = 10):
        self.env_steps, self.episodes = 0, 0
        self.episode_return, self.episode_length = 0.0, 0
        self.returns: deque[float] = deque(maxlen=recent)
        self._clock = (time.monotonic(), 0)

    def step(self, reward: float) -> None:
        self.env_steps += 1
        self.episode_return += reward
        self.episode_length += 1

    def end_episode(self) -> tuple[int, float, int]:
        """Closes the episode; returns its (id, return, length)."""
        ended = (self.episodes, self.episode_return, self.episode_length)
        self.returns.append(self.episode_return)
        self.episodes += 1
        self.episode_return, self.episode_length = 0.0, 0
        return ended

    def snapshot(self, now: float | None = None) -> dict:
        """Counters, recent returns, and env steps/s since the last snapshot."""
        now = time.monotonic() if now is None else now
        t0, s0 = self._clock
        self._clock = (now, self.env_steps)
        return {"env_steps": self.env_steps, "episodes": self.episodes,
                "env_steps_per_s": (self.env_steps - s0) / max(now - t0, 1e-9),
                "last_episode_return": self.returns[-1] if self.returns else math.nan,
                "mean_episode_return": float(np.mean(self.returns)) if self.returns else math.nan}
