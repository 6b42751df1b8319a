"""The unit of experience that actors send and the trainer takes in, as numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Transitions:
    """A batch of transitions as numpy arrays with a leading step axis."""

    obs: np.ndarray  # [N, obs_dim] float32
    action: np.ndarray  # [N, action_dim] float32, env units
    reward: np.ndarray  # [N] float32
    next_obs: np.ndarray  # [N, obs_dim] float32
    terminated: np.ndarray  # [N] bool
    truncated: np.ndarray  # [N] bool
    log_prob: np.ndarray  # [N] float32, or [0] when not recorded
    episode_id: np.ndarray  # [N] uint64

    def __len__(self) -> int:
        return len(self.reward)

    @classmethod
    def random(cls, n: int, obs_dim: int, action_dim: int, seed: int = 0, action_bound: float = 1.0) -> "Transitions":
        """n random steps of one open episode without log-probs, for benchmarks and tests."""
        rng = np.random.default_rng(seed)
        return cls(obs=rng.standard_normal((n, obs_dim), np.float32),
                   action=rng.uniform(-action_bound, action_bound, (n, action_dim)).astype(np.float32),
                   reward=rng.standard_normal(n).astype(np.float32),
                   next_obs=rng.standard_normal((n, obs_dim), np.float32),
                   terminated=np.zeros(n, bool), truncated=np.zeros(n, bool), log_prob=np.zeros(0, np.float32),
                   episode_id=np.zeros(n, np.uint64))


def episode_segments(done: np.ndarray) -> list[tuple[int, int, bool]]:
    """A batch's steps split at episode ends: (start, stop, ended) per segment; the last one is open
    (ended False) when the batch does not end on an episode's last step."""
    segments, start = [], 0
    for end in map(int, np.flatnonzero(done)):
        segments.append((start, end + 1, True))
        start = end + 1
    if start < len(done):
        segments.append((start, len(done), False))
    return segments
