"""The adder: steps into fixed-size transition batches, handed to a sink when full or flushed.

No ROS here: the actor node's sink publishes a TransitionBatch, a test's sink keeps a list.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from rswa_core.transitions import Transitions

NO_LOG_PROB = np.zeros(0, np.float32)


class TransitionAdder:
    """One batch of reused arrays. A batch holds the steps of one policy version (the version of its
    first step, 0 while acting randomly), so PPO can drop what an older policy collected."""

    def __init__(self, batch_size: int, obs_dim: int, action_dim: int,
                 sink: Callable[[Transitions, int], None]):
        if batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        self.batch_size, self.sink = batch_size, sink
        self._b = {"obs": np.zeros((batch_size, obs_dim), np.float32),
                   "next_obs": np.zeros((batch_size, obs_dim), np.float32),
                   "action": np.zeros((batch_size, action_dim), np.float32),
                   "reward": np.zeros(batch_size, np.float32), "terminated": np.zeros(batch_size, bool),
                   "truncated": np.zeros(batch_size, bool), "log_prob": np.zeros(batch_size, np.float32),
                   "episode_id": np.zeros(batch_size, np.uint64)}
        self.pending = 0  # steps waiting in the batch
        self.policy_version = 0

    def add(self, obs, action, reward, next_obs, terminated, truncated, log_prob, episode_id,
            policy_version: int) -> None:
        i, b = self.pending, self._b
        if i == 0:
            self.policy_version = policy_version
        b["obs"][i], b["next_obs"][i], b["action"][i] = obs, next_obs, action
        b["reward"][i], b["terminated"][i], b["truncated"][i] = reward, terminated, truncated
        b["log_prob"][i], b["episode_id"][i] = log_prob, episode_id
        self.pending = i + 1
        if self.pending >= self.batch_size:
            self.flush()

    def flush(self) -> None:
        """Hand the pending steps to the sink. The arrays are views into the reused batch: the sink
        copies what it keeps (a message does, in transitions_to_msg)."""
        n = self.pending
        if not n:
            return
        b = self._b
        # log-probs travel only with a policy that gives them (PPO): nan is "none".
        with_log_prob = self.policy_version and not math.isnan(b["log_prob"][0])
        t = Transitions(obs=b["obs"][:n], action=b["action"][:n], reward=b["reward"][:n], next_obs=b["next_obs"][:n],
                        terminated=b["terminated"][:n], truncated=b["truncated"][:n],
                        log_prob=b["log_prob"][:n] if with_log_prob else NO_LOG_PROB, episode_id=b["episode_id"][:n])
        self.pending = 0
        self.sink(t, self.policy_version)
