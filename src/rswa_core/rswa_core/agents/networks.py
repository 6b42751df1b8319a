"""Policy networks: what actors and the policy node run, with the spec that rebuilds them from weights.

Policies act in the normalised action box [-1, 1]^A; ActionScale maps to the env's units.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np
import torch
from torch import nn

from rswa_core.data.normalization import EPSILON

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
POLICY_KINDS = ("deterministic", "squashed_gaussian", "gaussian")


def mlp(in_features: int, hidden: Sequence[int], out_features: int, activation=nn.ReLU) -> nn.Sequential:
    sizes = [in_features, *hidden]
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), activation()]
    layers.append(nn.Linear(sizes[-1], out_features))
    return nn.Sequential(*layers)


@dataclass(frozen=True)
class PolicySpec:
    """Everything an actor needs to rebuild the policy network (sent as PolicyWeights.network_spec)."""

    kind: str
    obs_dim: int
    action_dim: int
    hidden: tuple[int, ...]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    algorithm: str = ""
    extra: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "PolicySpec":
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError("network_spec is not a JSON object")
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"network_spec has unknown fields {sorted(unknown)}")
        spec = cls(**{**data, "hidden": tuple(data.get("hidden", ())),
                      "action_low": tuple(data.get("action_low", ())),
                      "action_high": tuple(data.get("action_high", ()))})
        spec.validate()
        return spec

    def validate(self) -> None:
        if self.kind not in POLICY_KINDS:
            raise ValueError(f"network_spec kind {self.kind!r} is not one of {POLICY_KINDS}")
        if self.obs_dim <= 0 or self.action_dim <= 0 or any(h <= 0 for h in self.hidden):
            raise ValueError("network_spec dims must be positive")
        if len(self.action_low) != self.action_dim or len(self.action_high) != self.action_dim:
            raise ValueError("network_spec action bounds do not match action_dim")


class ActionScale:
    """Affine map between [-1, 1]^A and the env's box [low, high]."""

    def __init__(self, low: Sequence[float], high: Sequence[float]):
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        if not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high))):
            raise ValueError("rswa needs a bounded continuous action space")
        self.half_range = (self.high - self.low) / 2
        self.center = (self.high + self.low) / 2

    def to_env(self, a_norm: np.ndarray) -> np.ndarray:
        return (self.center + self.half_range * a_norm).astype(np.float32)

    def to_norm(self, a_env: np.ndarray) -> np.ndarray:
        return ((a_env - self.center) / self.half_range).astype(np.float32)


class DeterministicActor(nn.Module):
    """TD3's pi_phi(s) in [-1, 1]^A."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.net = mlp(obs_dim, hidden, action_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))

    def act(self, obs: torch.Tensor, deterministic: bool, generator=None):
        return self(obs), None


class SquashedGaussianActor(nn.Module):
    """SAC's tanh-squashed Gaussian policy."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 2 * action_dim)

    def forward(self, obs: torch.Tensor, generator: torch.Generator | None = None):
        """Returns (a ~ pi(.|s) [B, A], log pi(a|s) [B], tanh(mean) [B, A])."""
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
        u = mean + std * eps  # reparameterised sample
        log_prob_u = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log|d tanh(u)/du| = log(1 - tanh(u)^2), in a form that is stable for large |u|.
        log_det = (2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), log_prob_u - log_det, torch.tanh(mean)

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """tanh(mean): the deterministic action, without drawing a sample."""
        return torch.tanh(self.net(obs).chunk(2, dim=-1)[0])

    def act(self, obs: torch.Tensor, deterministic: bool, generator=None):
        action, log_prob, mean_action = self(obs, generator)
        return (mean_action, None) if deterministic else (action, log_prob)


class GaussianActor(nn.Module):
    """PPO's diagonal Gaussian with a state-independent log std; samples are clipped to the box only in the env.

    obs_clip set: observations are normalised by the running mean and variance the learner keeps in
    the buffers obs_mean and obs_var, then clipped to +-obs_clip; the buffers are part of the policy's
    tensors, so actors and exported policies act on the inputs the learner trained on.
    Initialised as CleanRL's ppo_continuous_action: orthogonal, gain sqrt(2) in the hidden layers and
    0.01 at the output (actions start near the box's centre), zero biases.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int], obs_clip: float | None = None):
        super().__init__()
        self.net = mlp(obs_dim, hidden, action_dim, activation=nn.Tanh)
        orthogonal_init(self.net, output_gain=0.01)
        self.log_std = nn.Parameter(torch.zeros(action_dim))
        self.obs_clip = obs_clip
        if obs_clip is not None:
            self.register_buffer("obs_mean", torch.zeros(obs_dim))
            self.register_buffer("obs_var", torch.ones(obs_dim))

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        if self.obs_clip is None:
            return obs
        return ((obs - self.obs_mean) / torch.sqrt(self.obs_var + EPSILON)).clamp(-self.obs_clip, self.obs_clip)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.net(self.normalize(obs)),
                                          self.log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp())

    def log_prob(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.distribution(obs).log_prob(action).sum(-1)

    def act(self, obs: torch.Tensor, deterministic: bool, generator=None):
        dist = self.distribution(obs)
        if deterministic:
            return dist.mean, None
        action = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=generator)
        return action, dist.log_prob(action).sum(-1)


def orthogonal_init(net: nn.Sequential, output_gain: float) -> None:
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(linears):
        nn.init.orthogonal_(layer.weight, output_gain if i == len(linears) - 1 else math.sqrt(2))
        nn.init.zeros_(layer.bias)


def build_policy(spec: PolicySpec) -> nn.Module:
    spec.validate()
    if spec.kind == "gaussian":
        return GaussianActor(spec.obs_dim, spec.action_dim, spec.hidden, spec.extra.get("obs_clip"))
    cls = {"deterministic": DeterministicActor, "squashed_gaussian": SquashedGaussianActor}[spec.kind]
    return cls(spec.obs_dim, spec.action_dim, spec.hidden)
