"""TD3 with a weighted critic ensemble (RSWA: eq. 1, 3, 4, 5, 8)."""

from __future__ import annotations

import copy

import torch

from rswa_core.config import TrainConfig
from rswa_core.agents.critics import WeightedCriticEnsemble, adam, critic_stats
from rswa_core.agents.ensemble import polyak_update, set_requires_grad
from rswa_core.agents.learner_base import Learner
from rswa_core.agents.networks import DeterministicActor


class TD3Learner(Learner):
    algorithm = "td3"
    policy_kind = "deterministic"
    value_meaning = "min over the two ensembles of the mean over the K critics, at the policy's action"

    def __init__(self, cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high):
        super().__init__(cfg, obs_dim, action_dim, action_low, action_high)
        self.spec.extra["exploration_noise"] = cfg.td3.exploration_noise
        self.actor = DeterministicActor(obs_dim, action_dim, cfg.network.hidden).to(self.device)
        self.actor_target = copy.deepcopy(self.actor)
        set_requires_grad(self.actor_target, False)
        self.actor_optimizer = adam(self.actor.parameters(), cfg.td3.actor_lr)
        self.critics = WeightedCriticEnsemble.for_run(cfg, obs_dim, action_dim, self.device)
        self.last_actor_loss = float("nan")

    def update(self, batch: dict[str, torch.Tensor]) -> dict:
        p = self.cfg.td3
        with torch.no_grad():
            # Target policy smoothing: a~' = clip(pi_bar(s') + clip(eps, -c, c), -1, 1).
            next_action = self.actor_target(batch["next_obs"])  # [B, A]
            noise = torch.randn(next_action.shape, generator=self.generator, device=self.device) * p.policy_noise
            next_action = (next_action + noise.clamp(-p.noise_clip, p.noise_clip)).clamp(-1.0, 1.0)
        step = self.critics.update(batch, next_action, 0.0, p.gamma, self.generator)
        self.update_step += 1

        if self.update_step % p.policy_delay == 0:  # delayed policy and target updates
            q = self.critics.mixed_q(batch["obs"], self.actor(batch["obs"]), step.weights, group=0)  # [1, B]
            actor_loss = -q.mean()  # eq. 8: ascend the weighted mixture of the first ensemble
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            self.last_actor_loss = float(actor_loss.detach())
            self.actor_changes += 1
            self.critics.soft_update(p.tau)
            polyak_update(self.actor_target.parameters(), self.actor.parameters(), p.tau)

        return {**critic_stats(step), "actor_loss": self.last_actor_loss, "alpha": float("nan"),
                "weights": step.weights[:, 0].cpu(), "td_errors": step.td_abs.cpu()}

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critics.value(obs, self.actor(obs))

    def _module_state(self) -> dict:
        return {"actor": self.actor.state_dict(), "actor_target": self.actor_target.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(), "critics": self.critics.state(),
                "last_actor_loss": self.last_actor_loss}

    def _load_module_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critics.load_state(state["critics"])
        self.last_actor_loss = float(state["last_actor_loss"])
