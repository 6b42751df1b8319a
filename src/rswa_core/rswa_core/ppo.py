"""PPO with a weighted value ensemble (RSWA: eq. 3, 7, 10)."""

from __future__ import annotations

import numpy as np
import torch

from .buffers import generalized_advantages
from .config import TrainConfig
from .critics import adam
from .ensemble import EnsembleMLP
from .learner_base import Learner
from .networks import GaussianActor
from .weighting import Weighting, mix


class PPOLearner(Learner):
    algorithm = "ppo"
    policy_kind = "gaussian"

    def __init__(self, cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high):
        super().__init__(cfg, obs_dim, action_dim, action_low, action_high)
        hidden = cfg.network.hidden
        self.actor = GaussianActor(obs_dim, action_dim, hidden).to(self.device)
        self.values = EnsembleMLP(cfg.ensemble.k, obs_dim, hidden, 1,  # V^k, k = 1..K
                                  precision=cfg.precision, layer_norm=cfg.network.critic_layer_norm).to(self.device)
        self.weighting = Weighting(cfg.ensemble.weighting, cfg.ensemble.k, cfg.ensemble.allocation)
        self.optimizer = adam([*self.actor.parameters(), *self.values.parameters()], cfg.ppo.lr)
        self.iterations = 0

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.values(obs)[..., 0]  # [K, B]

    def update(self, rollout: dict[str, np.ndarray]) -> dict:
        """One policy iteration on a rollout of the current policy (RolloutBuffer.concatenated())."""
        p = self.cfg.ppo
        t = {k: torch.as_tensor(v, device=self.device) for k, v in rollout.items()}
        obs, action, old_log_prob = t["obs"], t["action"], t["log_prob"]
        steps = obs.shape[0]
        with torch.no_grad():
            # theta_bar = the value nets before this iteration's update.
            v, v_next = self.value(obs), self.value(t["next_obs"])  # [K, T]
            td_abs = (t["reward"] + p.gamma * (1.0 - t["terminated"]) * v_next - v).abs()  # [K, T] eq. 1 for V
            weights = self.weighting.sample(td_abs, steps, self.generator, device=self.device)  # [K, N]
            v_mix, v_next_mix = mix(v, weights), mix(v_next, weights)  # [T]  eq. 7
        advantages = torch.as_tensor(generalized_advantages(
            rollout["reward"], v_mix.cpu().numpy(), v_next_mix.cpu().numpy(), rollout["terminated"],
            rollout["segment_end"], p.gamma, p.gae_lambda), device=self.device)  # [T], A from the mixed V
        returns = advantages + v_mix  # [T]

        totals = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0}
        minibatches = 0
        for _ in range(p.epochs):
            order = torch.randperm(steps, generator=self.generator, device=self.device)
            for start in range(0, steps - p.minibatch_size + 1, p.minibatch_size):
                idx = order[start:start + p.minibatch_size]
                adv = advantages[idx]
                if p.normalize_advantages:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                dist = self.actor.distribution(obs[idx])
                log_prob = dist.log_prob(action[idx]).sum(-1)  # [b]
                log_ratio = log_prob - old_log_prob[idx]
                ratio = log_ratio.exp()  # pi_phi / pi_phi_bar, eq. 10
                policy_loss = -torch.min(ratio * adv, ratio.clamp(1 - p.clip_coef, 1 + p.clip_coef) * adv).mean()
                w = weights if weights.shape[1] == 1 else weights[:, idx]  # [K, 1|b]
                value_loss = ((returns[idx] - self.value(obs[idx])).pow(2) * w).sum(0).mean()  # eq. 4 for V
                entropy = dist.entropy().sum(-1).mean()
                loss = policy_loss + p.value_coef * value_loss - p.entropy_coef * entropy
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_([*self.actor.parameters(), *self.values.parameters()],
                                               p.max_grad_norm)
                self.optimizer.step()
                minibatches += 1
                with torch.no_grad():
                    kl = ((ratio - 1) - log_ratio).mean()
                for key, value in (("policy_loss", policy_loss), ("value_loss", value_loss),
                                   ("entropy", entropy), ("approx_kl", kl)):
                    totals[key] += float(value.detach())
        self.update_step += minibatches
        self.iterations += 1
        td = td_abs.mean(1)
        means = {k: v / max(minibatches, 1) for k, v in totals.items()}
        return {"critic_loss": means["value_loss"], "actor_loss": means["policy_loss"], "alpha": float("nan"),
                "entropy": means["entropy"], "approx_kl": means["approx_kl"], "q_mean": float(v_mix.mean()),
                "td_error_mean": float(td.mean()), "td_error_std": float(td.std()) if td.numel() > 1 else 0.0,
                "td_error_min": float(td.min()), "td_error_max": float(td.max()),
                "weights": weights[:, 0].cpu(), "td_errors": td.cpu()}

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.value(obs).mean(0)  # the equally weighted mixture of the V^k

    def _module_state(self) -> dict:
        return {"actor": self.actor.state_dict(), "values": self.values.state_dict(),
                "optimizer": self.optimizer.state_dict(), "iterations": self.iterations}

    def _load_module_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.values.load_state_dict(state["values"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iterations = int(state["iterations"])
