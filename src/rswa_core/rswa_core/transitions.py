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
