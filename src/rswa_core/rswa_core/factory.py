"""Learner construction from a config."""

from __future__ import annotations

from .config import TrainConfig
from .learner_base import Learner
from .ppo import PPOLearner
from .sac import SACLearner
from .td3 import TD3Learner

LEARNERS = {"td3": TD3Learner, "sac": SACLearner, "ppo": PPOLearner}


def make_learner(cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high) -> Learner:
    return LEARNERS[cfg.algo](cfg, obs_dim, action_dim, action_low, action_high)
