"""What an actor reports about itself (ActorStatus): counters kept by the acting loop.

No ROS here; the node copies a snapshot into its heartbeat message.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from rswa_core.data.transitions import episode_segments


class ActorProgress:
    """Counted from the batches the actor sends, not per step (the acting loop counts its episodes)."""

    def __init__(self, recent: int = 10):
        self.env_steps = 0  # steps in the batches sent
        self.episode_return = 0.0  # of the open episode, over the steps sent
        self.returns: deque[float] = deque(maxlen=recent)
        self._clock = (time.monotonic(), 0)

    def record(self, reward: np.ndarray, done: np.ndarray) -> None:
        """A sent batch: its rewards and where its episodes ended (terminated or truncated)."""
        for start, stop, ended in episode_segments(done):
            self.episode_return += float(reward[start:stop].sum(dtype=np.float64))
            if ended:
                self.returns.append(self.episode_return)
                self.episode_return = 0.0
        self.env_steps += len(reward)

    def snapshot(self, episodes: int, pending: int = 0, now: float | None = None) -> dict:
        """Counters (episodes: ended by the acting loop; pending: steps taken, not yet sent), recent
        returns, and env steps/s since the last snapshot."""
        now = time.monotonic() if now is None else now
        steps = self.env_steps + pending
        t0, s0 = self._clock
        self._clock = (now, steps)
        return {"env_steps": steps, "episodes": episodes,
                "env_steps_per_s": (steps - s0) / max(now - t0, 1e-9),
                "last_episode_return": self.returns[-1] if self.returns else math.nan,
                "mean_episode_return": float(np.mean(self.returns)) if self.returns else math.nan}
