"""SAC with a weighted critic ensemble (RSWA: eq. 2, 3, 4, 6, 9) and automatic entropy tuning."""

from __future__ import annotations

import math

import torch

from rswa_core.config import TrainConfig
from rswa_core.agents.critics import WeightedCriticEnsemble, adam, critic_stats
from rswa_core.agents.learner_base import Learner
from rswa_core.agents.networks import SquashedGaussianActor


class SACLearner(Learner):
    algorithm = "sac"
    policy_kind = "squashed_gaussian"
    value_meaning = ("min over the two ensembles of the mean over the K critics, at the policy's mean action "
                     "(Q without the entropy bonus)")

    def __init__(self, cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high):
        super().__init__(cfg, obs_dim, action_dim, action_low, action_high)
        p = cfg.sac
        self.actor = SquashedGaussianActor(obs_dim, action_dim, cfg.network.hidden).to(self.device)
        self.actor_optimizer = adam(self.actor.parameters(), p.actor_lr)
        self.critics = WeightedCriticEnsemble.for_run(cfg, obs_dim, action_dim, self.device)
        self.log_alpha = torch.tensor(math.log(p.init_alpha), device=self.device, requires_grad=True)
        self.alpha_optimizer = adam([self.log_alpha], p.alpha_lr)
        self.target_entropy = -float(action_dim)

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def update(self, batch: dict[str, torch.Tensor]) -> dict:
        p = self.cfg.sac
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_action, next_log_prob, _ = self.actor(batch["next_obs"], self.generator)  # a~' ~ pi(.|s')
            next_entropy = -alpha * next_log_prob  # [B]: alpha * H estimated by one sample (eq. 2, 6)
        step = self.critics.update(batch, next_action, next_entropy, p.gamma, self.generator)

        action, log_prob, _ = self.actor(batch["obs"], self.generator)  # [B, A], [B]
        q = self.critics.mixed_q(batch["obs"], action, step.weights).min(0).values  # [B]
        actor_loss = (alpha * log_prob - q).mean()  # eq. 9 with the weighted, clipped-double mixture
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.actor_changes += 1

        if p.autotune_alpha:
            alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optimizer.step()

        self.critics.soft_update(p.tau)
        self.update_step += 1
        return {**critic_stats(step), "actor_loss": float(actor_loss.detach()), "alpha": self.alpha,
                "weights": step.weights[:, 0].cpu(), "td_errors": step.td_abs.cpu()}

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critics.value(obs, self.actor.mean_action(obs))  # as the evaluation acts

    def _module_state(self) -> dict:
        return {"actor": self.actor.state_dict(), "actor_optimizer": self.actor_optimizer.state_dict(),
                "critics": self.critics.state(), "log_alpha": self.log_alpha.detach().clone(),
                "alpha_optimizer": self.alpha_optimizer.state_dict()}

    def _load_module_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critics.load_state(state["critics"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
