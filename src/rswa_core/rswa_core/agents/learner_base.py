"""What every learner shares: construction from a TrainConfig, seeding, the policy export, checkpoints."""

from __future__ import annotations

import numpy as np
import torch

from rswa_core import seeds
from rswa_core.config import ConfigError, TrainConfig
from rswa_core.agents.networks import PolicySpec


def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device cuda: torch sees no CUDA device here (device auto picks cuda where there is one)")
    return torch.device(name)


class Learner:
    """Role interface (Acme-like): update(batch) -> stats, spec/policy_state for actors, state/load_state."""

    algorithm = ""
    policy_kind = ""

    def __init__(self, cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high):
        self.cfg = cfg
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.device = pick_device(cfg.device)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        torch.manual_seed(cfg.seed)  # network initialisation
        self.generator = torch.Generator(device=self.device).manual_seed(cfg.seed + seeds.LEARNER)
        self.update_step = 0
        # How often the acting policy changed (its weights or its normalisation): an in-process driver
        # reloads it only then (TD3's actor changes every policy_delay updates).
        self.actor_changes = 0
        self.spec = PolicySpec(kind=self.policy_kind, obs_dim=obs_dim, action_dim=action_dim,
                               hidden=tuple(cfg.network.hidden), action_low=tuple(map(float, action_low)),
                               action_high=tuple(map(float, action_high)), algorithm=self.algorithm)
        self.actor: torch.nn.Module

    value_meaning: str  # what value_estimate returns, in words (rswa report says it)

    def value_estimate(self, obs) -> np.ndarray:
        """The learner's value of its deterministic policy at these states [N, obs_dim] -> [N]."""
        with torch.no_grad():
            return self._value(torch.as_tensor(obs, dtype=torch.float32, device=self.device)).cpu().numpy()

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def policy_state(self) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().contiguous() for k, v in self.actor.state_dict().items()}

    def state(self) -> dict:
        return {"update_step": self.update_step, "generator": self.generator.get_state(),
                "torch_rng": torch.get_rng_state(), **self._module_state()}

    def load_state(self, state: dict) -> None:
        self.update_step = int(state["update_step"])
        if state["generator"].numel() == self.generator.get_state().numel():
            self.generator.set_state(state["generator"])
        else:  # a run moved between CPU and CUDA, whose generators keep states of other sizes: a new stream
            self.generator.manual_seed(self.cfg.seed + seeds.LEARNER + self.update_step)
        torch.set_rng_state(state["torch_rng"])
        self._load_module_state(state)

    def _module_state(self) -> dict:
        raise NotImplementedError

    def _load_module_state(self, state: dict) -> None:
        raise NotImplementedError
