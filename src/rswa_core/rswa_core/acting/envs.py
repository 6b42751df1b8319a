"""Environments by id: Gymnasium ids (MuJoCo *-v5 ...), DeepMind Control Suite tasks as 'dmc:DOMAIN-TASK',
and ROS 2 topic envs as 'ros:CONFIG.yaml' (rswa_core.acting.topic_spec: here only their spaces; the actor
node steps them over topics).

Both come out with the Gymnasium API: reset(seed) -> (obs, info), step(a) -> (obs, r, terminated,
truncated, info), Box observation and action spaces with flat float32 observations.
"""

from __future__ import annotations

import os

import numpy as np

from rswa_core.errors import EnvError
from rswa_core.acting.topic_spec import SpacesOnly, load_spec

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; also silences dm_control's GLFW warning

__all__ = ["EnvError", "DMCEnv", "make_env"]


class DMCEnv:
    """A dm_control suite task behind the Gymnasium API. The suite's time limit is a truncation;
    a step with discount 0 is a termination."""

    def __init__(self, domain: str, task: str, seed: int | None = None):
        import gymnasium as gym
        from dm_control import suite

        if (domain, task) not in suite.ALL_TASKS:
            known = ", ".join(f"dmc:{d}-{t}" for d, t in suite.ALL_TASKS)
            raise EnvError(f"unknown DM Control task dmc:{domain}-{task}; known: {known}")
        self._make = lambda s: suite.load(domain, task, task_kwargs={"random": s})
        self._env = self._make(seed)
        spec = self._env.action_spec()
        obs_dim = sum(int(np.prod(v.shape)) for v in self._env.observation_spec().values())
        self.action_space = gym.spaces.Box(spec.minimum.astype(np.float32), spec.maximum.astype(np.float32))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)

    @staticmethod
    def _flat(observation) -> np.ndarray:
        return np.concatenate([np.asarray(v, np.float32).ravel() for v in observation.values()])

    def reset(self, seed: int | None = None):
        if seed is not None:
            self._env = self._make(seed)
        return self._flat(self._env.reset().observation), {}

    def step(self, action):
        ts = self._env.step(action)
        terminated = ts.last() and ts.discount == 0.0
        truncated = ts.last() and not terminated
        return self._flat(ts.observation), float(ts.reward or 0.0), bool(terminated), bool(truncated), {}

    def close(self):
        pass


def make_env(env_id: str, seed: int | None = None):
    """Build an env by id; raises EnvError with a clear message for a bad id or an unsupported space."""
    if env_id.startswith("ros:"):
        return SpacesOnly(load_spec(env_id[4:]))  # the spec checked its spaces; nothing here to seed
    if env_id.startswith("dmc:"):
        name = env_id[4:]
        if "-" not in name:
            raise EnvError(f"DM Control ids look like dmc:DOMAIN-TASK (e.g. dmc:cheetah-run), not {env_id!r}")
        domain, task = name.split("-", 1)
        env = DMCEnv(domain, task.replace("-", "_"), seed)
    else:
        import gymnasium as gym

        try:
            env = gym.make(env_id)
        except gym.error.Error as e:
            raise EnvError(f"cannot make Gymnasium env {env_id!r}: {e}") from None
        except ImportError as e:
            raise EnvError(f"Gymnasium env {env_id!r} needs a missing package: {e}") from None
    if not (hasattr(env.action_space, "low") and len(env.action_space.shape) == 1):
        raise EnvError(f"{env_id} has action space {env.action_space}; rswa needs a continuous Box")
    if len(env.observation_space.shape) != 1:
        raise EnvError(f"{env_id} has observation space {env.observation_space}; rswa needs flat vectors")
    if not np.all(np.isfinite(env.action_space.low)) or not np.all(np.isfinite(env.action_space.high)):
        raise EnvError(f"{env_id} has an unbounded action space; rswa needs bounds to scale actions")
    if seed is not None:
        env.reset(seed=seed)
    return env
