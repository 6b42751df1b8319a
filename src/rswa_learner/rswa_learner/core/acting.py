"""Acting with a policy: what an actor process runs. Needs only networks.py."""

from __future__ import annotations

import numpy as np
import torch

from .networks import ActionScale, PolicySpec, build_policy


class PolicyActor:
    """Selects actions for one env: uniform at random before a policy arrives, else from the policy.

    TD3 explores with Gaussian noise (spec.extra['exploration_noise']); SAC and PPO sample.
    Actions come back in normalised units and in env units; PPO also gets log pi(a|s).
    """

    def __init__(self, spec: PolicySpec, seed: int = 0):
        self.spec = spec
        self.scale = ActionScale(spec.action_low, spec.action_high)
        self.policy = build_policy(spec).eval()
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)
        self.has_weights = False
        self.exploration_noise = float(spec.extra.get("exploration_noise", 0.1))

    def load_weights(self, tensors: dict[str, torch.Tensor]) -> None:
        """Strict: a missing, extra or mis-shaped tensor raises, and the old weights stay."""
        expected = self.policy.state_dict()
        if set(tensors) != set(expected):
            raise ValueError(f"weights have tensors {sorted(tensors)}, the network needs {sorted(expected)}")
        for name, value in tensors.items():
            if value.shape != expected[name].shape:
                raise ValueError(f"weights tensor {name} has shape {tuple(value.shape)}, "
                                 f"the network needs {tuple(expected[name].shape)}")
            if not torch.isfinite(value).all():
                raise ValueError(f"weights tensor {name} has non-finite values")
        self.policy.load_state_dict(tensors)
        self.has_weights = True

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, random: bool = False):
        """obs [obs_dim] -> (action_norm [A], action_env [A], log_prob float or nan).

        The env gets the action clipped to its box; the normalised action is returned unclipped
        (PPO's log-prob is of the unclipped sample).
        """
        if random or not self.has_weights:
            a = self.rng.uniform(-1.0, 1.0, self.spec.action_dim).astype(np.float32)
            return a, self.scale.to_env(a), float("nan")
        a, log_prob = self.policy.act(torch.as_tensor(obs, dtype=torch.float32)[None], deterministic, self.generator)
        a = a[0].numpy()
        if self.spec.kind == "deterministic" and not deterministic:
            a = np.clip(a + self.rng.normal(0.0, self.exploration_noise, a.shape), -1.0, 1.0).astype(np.float32)
        env_action = self.scale.to_env(np.clip(a, -1.0, 1.0))
        return a, env_action, float(log_prob[0]) if log_prob is not None else float("nan")
