"""The adder: steps into fixed-size transition batches, handed to a sink when full or flushed.

The actor node's sink publishes a TransitionBatch; the local run's, with batches of one step, is
Trainer.add; a test's keeps a list.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from rswa_core.data.transitions import Transitions

NO_LOG_PROB = np.zeros(0, np.float32)


class TransitionAdder:
    """Steps kept as they come (a tuple each, no copy) and stacked into arrays once per batch: the
    per-step cost is one list append. So the env must hand out a new observation array per step,
    as Gymnasium's and rswa's DMC envs do. A batch holds the steps of one policy version (the
    version of its first step, 0 while acting randomly), so PPO can drop what an older policy
    collected."""

    def __init__(self, batch_size: int, obs_dim: int, action_dim: int,
                 sink: Callable[[Transitions, int], None]):
        if batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        self.batch_size, self.sink = batch_size, sink
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.steps: list[tuple] = []
        self.pending = 0  # steps waiting in the batch
        self.policy_version = 0

    def add(self, obs, action, reward, next_obs, terminated, truncated, log_prob, episode_id,
            policy_version: int) -> None:
        if not self.pending:
            self.policy_version = policy_version
        self.steps.append((obs, action, reward, next_obs, terminated, truncated, log_prob, episode_id))
        self.pending += 1
        if self.pending >= self.batch_size:
            self.flush()

    def flush(self) -> None:
        """Hand the pending steps to the sink, as new arrays."""
        if not self.pending:
            return
        obs, action, reward, next_obs, terminated, truncated, log_prob, episode_id = zip(*self.steps)
        self.steps, self.pending = [], 0
        # log-probs travel only with a policy that gives them (PPO): nan is "none", as random acting gives.
        with_log_prob = not math.isnan(log_prob[0])
        # np.concatenate: about half the time of np.array over a list of arrays.
        t = Transitions(obs=np.concatenate(obs).astype(np.float32, copy=False).reshape(-1, self.obs_dim),
                        action=np.concatenate(action).astype(np.float32, copy=False).reshape(-1, self.action_dim),
                        reward=np.array(reward, np.float32),
                        next_obs=np.concatenate(next_obs).astype(np.float32, copy=False).reshape(-1, self.obs_dim),
                        terminated=np.array(terminated, bool), truncated=np.array(truncated, bool),
                        log_prob=np.array(log_prob, np.float32) if with_log_prob else NO_LOG_PROB,
                        episode_id=np.array(episode_id, np.uint64))
        self.sink(t, self.policy_version)
