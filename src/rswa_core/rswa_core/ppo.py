"""PPO with a weighted value ensemble (RSWA: eq. 3, 7, 10), on CleanRL's ppo_continuous_action recipe:
normalised and clipped observations and rewards, a linearly annealed learning rate, clipped value loss."""

from __future__ import annotations

import numpy as np
import torch

from .buffers import generalized_advantages
from .config import TrainConfig
from .critics import adam
from .ensemble import EnsembleMLP, orthogonal_members
from .learner_base import Learner
from .networks import GaussianActor
from .normalization import RewardScaler, RunningMoments
from .weighting import Weighting, mix

ADAM_EPS = 1e-5  # CleanRL's and baselines' PPO


class PPOLearner(Learner):
    algorithm = "ppo"
    policy_kind = "gaussian"
    value_meaning = ("the mean over the K value nets, in env reward units: the value of the stochastic policy "
                     "that collected the rollouts, while the evaluation acts with its mean")

    def __init__(self, cfg: TrainConfig, obs_dim: int, action_dim: int, action_low, action_high):
        super().__init__(cfg, obs_dim, action_dim, action_low, action_high)
        p, hidden = cfg.ppo, cfg.network.hidden
        obs_clip = p.obs_clip if p.normalize_obs else None
        if obs_clip is not None:
            self.spec.extra["obs_clip"] = obs_clip
        self.actor = GaussianActor(obs_dim, action_dim, hidden, obs_clip).to(self.device)
        self.values = EnsembleMLP(cfg.ensemble.k, obs_dim, hidden, 1,  # V^k, k = 1..K
                                  precision=cfg.precision, layer_norm=cfg.network.critic_layer_norm).to(self.device)
        orthogonal_members(self.values, output_gain=1.0)
        self.weighting = Weighting(cfg.ensemble.weighting, cfg.ensemble.k, cfg.ensemble.allocation)
        self.optimizer = adam([*self.actor.parameters(), *self.values.parameters()], p.lr, eps=ADAM_EPS)
        self.iterations = 0
        self.planned_iterations = max(cfg.total_env_steps // p.rollout_steps, 1)
        self.obs_moments = RunningMoments((obs_dim,)) if p.normalize_obs else None
        self.reward_scaler = RewardScaler(p.gamma, p.reward_clip) if p.normalize_rewards else None

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.values(self.actor.normalize(obs))[..., 0]  # [K, B], in scaled reward units

    def update(self, rollout: dict[str, np.ndarray]) -> dict:
        """One policy iteration on a rollout of the current policy (RolloutBuffer.concatenated())."""
        p = self.cfg.ppo
        if p.anneal_lr:  # CleanRL: lr * (1 - (iteration - 1) / iterations), iterations counted from 1
            for group in self.optimizer.param_groups:
                group["lr"] = p.lr * max(1.0 - self.iterations / self.planned_iterations, 0.0)
        reward = rollout["reward"]
        if self.reward_scaler is not None:
            reward = self.reward_scaler(reward, rollout["segment_end"])
        t = {k: torch.as_tensor(v, device=self.device) for k, v in {**rollout, "reward": reward}.items()}
        obs, action, old_log_prob = t["obs"], t["action"], t["log_prob"]
        steps = obs.shape[0]
        with torch.no_grad():
            # theta_bar = the value nets before this iteration's update.
            v, v_next = self.value(obs), self.value(t["next_obs"])  # [K, T]
            td_abs = (t["reward"] + p.gamma * (1.0 - t["terminated"]) * v_next - v).abs()  # [K, T] eq. 1 for V
            weights = self.weighting.sample(td_abs, steps, self.generator, device=self.device)  # [K, N]
            v_mix, v_next_mix = mix(v, weights), mix(v_next, weights)  # [T]  eq. 7
        advantages = torch.as_tensor(generalized_advantages(
            reward, v_mix.cpu().numpy(), v_next_mix.cpu().numpy(), rollout["terminated"],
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
                v_new = self.value(obs[idx])  # [K, b]
                error = (returns[idx] - v_new).pow(2)
                if p.clip_value_loss:  # each V^k moves at most clip_coef from its theta_bar value
                    v_clipped = v[:, idx] + (v_new - v[:, idx]).clamp(-p.clip_coef, p.clip_coef)
                    error = torch.maximum(error, (returns[idx] - v_clipped).pow(2))
                value_loss = 0.5 * (error * w).sum(0).mean()  # eq. 4 for V (with CleanRL's 1/2)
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
        if self.obs_moments is not None:
            # After the update: this rollout was acted on, and learned from, with the statistics before it.
            self.obs_moments.update(rollout["obs"])
            self._publish_obs_moments()
        self.update_step += minibatches
        self.iterations += 1
        td = td_abs.mean(1)
        means = {k: v / max(minibatches, 1) for k, v in totals.items()}
        return {"critic_loss": means["value_loss"], "actor_loss": means["policy_loss"], "alpha": float("nan"),
                "entropy": means["entropy"], "approx_kl": means["approx_kl"], "q_mean": float(v_mix.mean()),
                "td_error_mean": float(td.mean()), "td_error_std": float(td.std()) if td.numel() > 1 else 0.0,
                "td_error_min": float(td.min()), "td_error_max": float(td.max()),
                "weights": weights[:, 0].cpu(), "td_errors": td.cpu()}

    def _publish_obs_moments(self) -> None:
        """The policy's normalisation buffers from the running moments (float64 there, float32 here)."""
        with torch.no_grad():
            self.actor.obs_mean.copy_(torch.as_tensor(self.obs_moments.mean, dtype=torch.float32))
            self.actor.obs_var.copy_(torch.as_tensor(self.obs_moments.var, dtype=torch.float32))

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        """The equally weighted mixture of the V^k, in env reward units."""
        scale = 1.0 if self.reward_scaler is None else self.reward_scaler.scale
        return self.value(obs).mean(0) * scale

    def _module_state(self) -> dict:
        return {"actor": self.actor.state_dict(), "values": self.values.state_dict(),
                "optimizer": self.optimizer.state_dict(), "iterations": self.iterations,
                "obs_moments": None if self.obs_moments is None else self.obs_moments.state(),
                "reward_returns": None if self.reward_scaler is None else self.reward_scaler.state()}

    def _load_module_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.values.load_state_dict(state["values"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iterations = int(state["iterations"])
        if self.obs_moments is not None:
            self.obs_moments.load_state(state["obs_moments"])
        if self.reward_scaler is not None:
            self.reward_scaler.load_state(state["reward_returns"])
