"""Acting with a policy: what an actor process runs. Needs only networks.py (and normalization.py's epsilon).

Inference runs in numpy on a copy of the weights: for one observation through a 2x256 MLP, torch's
per-call overhead was most of the cost (HalfCheetah-v5: 3.8k env steps/s bare, 1.7k with the torch
policy). The torch networks stay the definition; tests check that both give the same actions.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from rswa_core.agents.networks import LOG_STD_MAX, LOG_STD_MIN, ActionScale, PolicySpec, build_policy
from rswa_core.data.normalization import EPSILON

HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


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
        self.has_weights = False
        self.exploration_noise = float(spec.extra.get("exploration_noise", 0.1))
        self._state = self.policy.state_dict()
        self._linears = [m for m in self.policy.net if isinstance(m, torch.nn.Linear)]
        self.layers = [(np.empty(m.weight.shape[::-1], np.float32), np.empty(m.bias.shape, np.float32))
                       for m in self._linears]

    def load_weights(self, tensors: dict[str, torch.Tensor]) -> None:
        """Strict: a missing, extra or mis-shaped tensor raises, and the old weights stay."""
        expected = self._state  # the policy's own tensors (state_dict's share their storage)
        if set(tensors) != set(expected):
            raise ValueError(f"weights have tensors {sorted(tensors)}, the network needs {sorted(expected)}")
        for name, value in tensors.items():
            if value.shape != expected[name].shape:
                raise ValueError(f"weights tensor {name} has shape {tuple(value.shape)}, "
                                 f"the network needs {tuple(expected[name].shape)}")
        values = [tensors[name] for name in expected]
        for name, value in zip(expected, values):
            if not np.isfinite(value.detach().cpu().numpy()).all():  # numpy's: a tenth of torch's time here
                raise ValueError(f"weights tensor {name} has non-finite values")
        with torch.no_grad():
            torch._foreach_copy_(list(expected.values()), values)
        for (weight, bias), linear in zip(self.layers, self._linears):  # x @ weight: the transpose, in place
            np.copyto(weight, linear.weight.detach().numpy().T)
            np.copyto(bias, linear.bias.detach().numpy())
        self.log_std = (np.clip(self.policy.log_std.detach().numpy(), LOG_STD_MIN, LOG_STD_MAX)
                        if self.spec.kind == "gaussian" else None)
        self.hidden_activation = np.tanh if self.spec.kind == "gaussian" else (lambda x: np.maximum(x, 0.0))
        clip = getattr(self.policy, "obs_clip", None)
        self.obs_normalizer = None if clip is None else (
            self.policy.obs_mean.numpy().copy(), np.sqrt(self.policy.obs_var.numpy() + EPSILON), clip)
        self.has_weights = True

    def _mlp(self, obs: np.ndarray) -> np.ndarray:
        x = obs
        if self.obs_normalizer is not None:  # GaussianActor.normalize
            mean, std, clip = self.obs_normalizer
            x = np.clip((obs - mean) / std, -clip, clip).astype(np.float32)
        for i, (weight, bias) in enumerate(self.layers):
            x = x @ weight + bias
            if i < len(self.layers) - 1:
                x = self.hidden_activation(x)
        return x

    def policy_output(self, obs: np.ndarray, deterministic: bool):
        """The networks' forward in numpy: (action in [-1,1] or raw for PPO, log-prob or nan)."""
        out = self._mlp(np.asarray(obs, np.float32))
        kind = self.spec.kind
        if kind == "deterministic":
            return np.tanh(out), float("nan")
        if kind == "squashed_gaussian":
            mean, log_std = np.split(out, 2)
            if deterministic:
                return np.tanh(mean), float("nan")
            log_std = np.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)
            eps = self.rng.standard_normal(mean.shape).astype(np.float32)
            u = mean + np.exp(log_std) * eps
            log_prob_u = np.sum(-0.5 * eps**2 - log_std - HALF_LOG_2PI)
            log_det = np.sum(2 * (math.log(2) - u - np.logaddexp(0.0, -2 * u)))  # log(1 - tanh(u)^2)
            return np.tanh(u), float(log_prob_u - log_det)
        if deterministic:
            return out, float("nan")
        eps = self.rng.standard_normal(out.shape).astype(np.float32)
        action = out + np.exp(self.log_std) * eps
        return action, float(np.sum(-0.5 * eps**2 - self.log_std - HALF_LOG_2PI))

    def act(self, obs: np.ndarray, deterministic: bool = False, random: bool = False):
        """obs [obs_dim] -> (action_norm [A], action_env [A], log_prob float or nan).

        The env gets the action clipped to its box; the normalised action is returned unclipped
        (PPO's log-prob is of the unclipped sample).
        """
        if random or not self.has_weights:
            a = self.rng.uniform(-1.0, 1.0, self.spec.action_dim).astype(np.float32)
            return a, self.scale.to_env(a), float("nan")
        a, log_prob = self.policy_output(obs, deterministic)
        if self.spec.kind == "deterministic" and not deterministic:
            a = np.clip(a + self.rng.normal(0.0, self.exploration_noise, a.shape), -1.0, 1.0)
        a = a.astype(np.float32)
        return a, self.scale.to_env(np.clip(a, -1.0, 1.0)), log_prob
