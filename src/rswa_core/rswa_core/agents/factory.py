"""Learner construction from a config."""

from __future__ import annotations

from rswa_core.config import TrainConfig
from rswa_core.agents.learner_base import Learner
from rswa_core.agents.ppo import PPOLearner
from rswa_core.agents.sac import SACLearner
from rswa_core.agents.td3 import TD3Learner

LEARNERS = {"td3": TD3Learner, "sac": SACLearner, "ppo": PPOLearner}


def make_learner(cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high) -> Learner:
    return LEARNERS[cfg.algo](cfg, obs_dim, action_dim, action_low, action_high)
