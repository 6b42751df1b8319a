"""Reward and termination of the shipped robot configs (config/*.yaml), as a user writes their own:
functions of (obs, action, next_obs) named module:function in the topic env config."""

import numpy as np


def pendulum_upright(obs, action, next_obs) -> float:
    """InvertedPendulum-v5's reward: 1 for every step that ends with the pole up."""
    return float(not pendulum_fell(obs, action, next_obs))


def pendulum_fell(obs, action, next_obs) -> bool:
    """InvertedPendulum-v5's termination: the hinge (observation 1) past 0.2 rad, or a non-finite state."""
    return bool(not np.all(np.isfinite(next_obs)) or abs(next_obs[1]) > 0.2)
