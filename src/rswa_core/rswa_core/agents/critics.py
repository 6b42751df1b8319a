"""The weighted critic ensemble shared by TD3 and SAC: target (eq. 5/6), TD errors (eq. 1/2), loss (eq. 4)."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from rswa_core.config import EnsembleConfig, TrainConfig
from rswa_core.agents.ensemble import EnsembleQ, polyak_update, set_requires_grad
from rswa_core.agents.weighting import Weighting, mix


def adam(params, lr: float, eps: float = 1e-8) -> torch.optim.Adam:
    # fused Adam: one kernel over all K critics' tensors (5x faster than the foreach default here).
    return torch.optim.Adam(params, lr=lr, eps=eps, fused=True)


@dataclass
class CriticStep:
    weights: torch.Tensor  # [K, N]  the w_k of this update
    td_abs: torch.Tensor  # [K]     per-critic |TD error| of the online critics, minibatch mean
    q_mean: float
    loss: float


class WeightedCriticEnsemble:
    """G ensembles of K critics, their targets, their optimiser and the weighting that mixes them."""

    def __init__(self, cfg: EnsembleConfig, obs_dim: int, action_dim: int, hidden, lr: float, device,
                 precision: str = "fp32", layer_norm: bool = False):
        self.cfg = cfg
        self.groups = 2 if cfg.double_q else 1
        self.weighting = Weighting(cfg.weighting, cfg.k, cfg.allocation)
        self.online = EnsembleQ(self.groups, cfg.k, obs_dim, action_dim, hidden, precision, layer_norm).to(device)
        self.target = copy.deepcopy(self.online)
        set_requires_grad(self.target, False)
        self.optimizer = adam(self.online.parameters(), lr)

    @classmethod
    def for_run(cls, cfg: TrainConfig, obs_dim: int, action_dim: int, device) -> "WeightedCriticEnsemble":
        """The critics of a TD3 or SAC run, as its config sizes them."""
        return cls(cfg.ensemble, obs_dim, action_dim, cfg.network.hidden, cfg.algo_params().critic_lr, device,
                   cfg.precision, cfg.network.critic_layer_norm)

    def update(self, batch: dict[str, torch.Tensor], next_action: torch.Tensor, next_entropy: torch.Tensor | float,
               gamma: float, generator: torch.Generator) -> CriticStep:
        """One gradient step on all G*K critics.

        next_action: a~' for s' (TD3: smoothed target policy; SAC: sampled from pi). next_entropy:
        SAC's -alpha * log pi(a~'|s') [B], 0 for TD3.
        """
        obs, action, reward, next_obs = batch["obs"], batch["action"], batch["reward"], batch["next_obs"]
        batch_size = reward.shape[0]
        q = self.online(obs, action)  # [G, K, B]
        with torch.no_grad():
            use_target = self.weighting.needs_td_errors and self.cfg.td_error_source == "target"
            if use_target:  # Q_bar(s', a~') and Q_bar(s, a) in one pass over the target critics
                both = self.target(torch.cat([next_obs, obs]), torch.cat([next_action, action]))  # [G, K, 2B]
                q_next, q_sa = both[..., :batch_size], both[..., batch_size:]
            else:
                q_next, q_sa = self.target(next_obs, next_action), q.detach()  # [G, K, B]
            q_next = q_next + next_entropy
            # Terminated ends the return; truncated (time limit) does not, so it still bootstraps.
            discount = gamma * (1.0 - batch["terminated"])  # [B]
            bootstrapped = reward + discount * q_next  # [G, K, B]
            # eq. 1 (eq. 2 with SAC's entropy term in q_next); the k-th critics of the G ensembles share one weight.
            td_abs = (bootstrapped - q_sa).abs().mean(0)  # [K, B]
            weights = self.weighting.sample(td_abs, batch_size, generator, device=obs.device)  # [K, N]
            # What the statistics report: every method's errors against its online critics, so that their
            # spread compares across methods whatever source the weighting sorts by.
            online_td_abs = td_abs if not use_target else (bootstrapped - q.detach()).abs().mean(0)  # [K, B]
            y = reward + discount * mix(q_next, weights).min(0).values  # [B]  eq. 5 / eq. 6
        squared_error = (y - q).pow(2)  # [G, K, B]
        if self.weighting.uses_masks:
            masks = batch["masks"]  # [K, B]: critic k learns only from its masked samples
            per_critic = (squared_error * masks).sum(-1) / masks.sum(-1).clamp(min=1.0)  # [G, K]
            loss = (per_critic * weights[:, 0]).sum()
        else:
            loss = (squared_error * weights).sum(1).mean(-1).sum()  # eq. 4, summed over the G ensembles
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return CriticStep(weights=weights, td_abs=online_td_abs.mean(1), q_mean=float(q.detach().mean()),
                          loss=float(loss.detach()))

    def mixed_q(self, obs: torch.Tensor, action: torch.Tensor, weights: torch.Tensor, group: int | None = None):
        """sum_k w_k Q^k(s, a) per ensemble: [G, B] (or [1, B] for one group). Gradients flow to the action only."""
        set_requires_grad(self.online, False)
        try:
            return mix(self.online(obs, action, group), weights)
        finally:
            set_requires_grad(self.online, True)

    @torch.no_grad()
    def value(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """min_i mean_k Q^k_i(s, a) [B]: the clipped double estimate of the equally weighted mixture,
        which is also the mean of the random mixtures (E[w_k] = 1/K)."""
        return self.online(obs, action).mean(1).min(0).values

    def soft_update(self, tau: float) -> None:
        polyak_update(self.target.parameters(), self.online.parameters(), tau)

    def state(self) -> dict:
        return {"online": self.online.state_dict(), "target": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict()}

    def load_state(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])


def td_error_stats(td: torch.Tensor) -> dict:
    """The K critics' |TD errors| [K] summarised: how far apart they are is RSWA's signal (eq. 1)."""
    return {"td_error_mean": float(td.mean()), "td_error_std": float(td.std()) if td.numel() > 1 else 0.0,
            "td_error_min": float(td.min()), "td_error_max": float(td.max())}


def critic_stats(step: CriticStep) -> dict:
    return {"critic_loss": step.loss, "q_mean": step.q_mean, **td_error_stats(step.td_abs)}
