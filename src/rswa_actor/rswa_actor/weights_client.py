"""The weights client: policy swaps that are validated before they act.

on the executor thread, offer() checks a received policy against this actor's env and builds it;
on the acting thread, take() hands over the newest one. No ROS here: the node passes the message's
fields, a test passes its own.
"""

from __future__ import annotations

from typing import Callable

from rswa_core.acting.policy import PolicyActor
from rswa_core.agents.networks import PolicySpec


class WeightsClient:
    def __init__(self, obs_dim: int, action_dim: int, env_id: str, seed: int):
        self.obs_dim, self.action_dim, self.env_id, self.seed = obs_dim, action_dim, env_id, seed
        self.rejected, self.last_rejection = 0, ""
        # Written by offer, read by take; never cleared, so nothing offered meanwhile is lost.
        self._newest: tuple[PolicyActor, int, str] | None = None
        self._taken: PolicyActor | None = None

    def offer(self, network_spec: str, load_tensors: Callable[[], dict], version: int) -> str | None:
        """Build the policy of `version`; returns why it was refused, or None. load_tensors may raise
        ValueError (a bad checksum, say): that is a refusal too."""
        try:
            spec = PolicySpec.from_json(network_spec)
            if (spec.obs_dim, spec.action_dim) != (self.obs_dim, self.action_dim):
                raise ValueError(f"policy is for obs {spec.obs_dim} / action {spec.action_dim}, "
                                 f"{self.env_id} has {self.obs_dim} / {self.action_dim}")
            policy = PolicyActor(spec, seed=self.seed + version)  # never the one acting now
            policy.load_weights(load_tensors())
        except (ValueError, TypeError, KeyError) as e:  # WeightsError, JSON and shape errors
            self.rejected += 1
            self.last_rejection = f"version {version}: {e}"
            return self.last_rejection
        self._newest = (policy, version, spec.kind)
        return None

    def take(self) -> tuple[PolicyActor, int, str] | None:
        """The newest policy, version and kind, if it is not the one taken last."""
        newest = self._newest
        if newest is None or newest[0] is self._taken:
            return None
        self._taken = newest[0]
        return newest
