"""The learners: the K-critic ensemble, its weightings (eq. 1-3), TD3, SAC and PPO, and their policies."""
