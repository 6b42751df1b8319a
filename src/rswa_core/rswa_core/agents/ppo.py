"""PPO with a weighted value ensemble (RSWA: eq. 3, 7, 10), on CleanRL's ppo_continuous_action recipe:
normalised and clipped observations and rewards, a linearly annealed learning rate, clipped value loss."""

from __future__ import annotations

import functools

import numpy as np
import torch

from rswa_core.data.buffers import generalized_advantages
from rswa_core.config import TrainConfig
from rswa_core.agents.critics import adam, td_error_stats
from rswa_core.agents.ensemble import EnsembleMLP, orthogonal_members
from rswa_core.agents.learner_base import Learner
from rswa_core.agents.networks import GaussianActor
from rswa_core.data.normalization import RewardScaler, RunningMoments
from rswa_core.agents.weighting import Weighting, mix

ADAM_EPS = 1e-5  # CleanRL's and baselines' PPO


def value_diversity(values: torch.Tensor) -> float:
    """How far apart the K value nets are on a rollout: the std over the K of each state's values,
    averaged over the states, relative to the mean |value|. values [K, T]; 0 for one net."""
    return float(values.std(0, correction=0).mean() / values.abs().mean().clamp_min(1e-12))


def advantages_and_returns(reward, terminated, segment_end, v, v_next, v_mix, v_next_mix, gamma: float, lam: float,
                           own_targets: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """The policy's advantages [T], GAE of the mixed value (eq. 7, 10), and the value nets' targets:
    own_targets: each net's own GAE(lambda) return [K, T], eq. 4's y_k with PPO's lambda-return for
    its one-step backup; else the mixed value's return [T], one target for all K. reward,
    terminated, segment_end: numpy [T]; v, v_next: theta_bar's values [K, T]; v_mix, v_next_mix [T]."""
    gae = functools.partial(generalized_advantages, reward, terminated=terminated, segment_end=segment_end,
                            gamma=gamma, lam=lam)
    advantages = torch.as_tensor(gae(value=v_mix.cpu().numpy(), next_value=v_next_mix.cpu().numpy()),
                                 device=v.device)  # [T]
    if not own_targets:
        return advantages, advantages + v_mix  # [T]
    own = torch.as_tensor(gae(value=v.cpu().numpy(), next_value=v_next.cpu().numpy()), device=v.device)  # [K, T]
    return advantages, own + v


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
                                  precision=cfg.precision, layer_norm=cfg.network.critic_layer_norm,
                                  dot_output=p.value_targets == "own").to(self.device)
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
        p, nets = self.cfg.ppo, self.cfg.ensemble.k
        own_targets = p.value_targets == "own"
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
            v, v_next = self._values_now_and_next(obs, t["next_obs"])  # [K, T]
            td_abs = (t["reward"] + p.gamma * (1.0 - t["terminated"]) * v_next - v).abs()  # [K, T] eq. 1 for V
            weights = self.weighting.sample(td_abs, steps, self.generator, device=self.device)  # [K, N]
            v_mix, v_next_mix = mix(v, weights), mix(v_next, weights)  # [T]  eq. 7
        advantages, returns = advantages_and_returns(reward, rollout["terminated"], rollout["segment_end"], v, v_next,
                                                     v_mix, v_next_mix, p.gamma, p.gae_lambda, own_targets)
        params = [*self.actor.parameters(), *self.values.parameters()]
        totals = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0}
        minibatches = clipped = 0
        for _ in range(p.epochs):
            order = torch.randperm(steps, generator=self.generator, device=self.device)
            for start in range(0, steps - p.minibatch_size + 1, p.minibatch_size):
                idx = order[start:start + p.minibatch_size]
                adv = advantages.index_select(0, idx)  # index_select: what [idx] gives, in a third of the time
                if p.normalize_advantages:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                obs_b = obs.index_select(0, idx)
                dist = self.actor.distribution(obs_b)
                log_prob = dist.log_prob(action.index_select(0, idx)).sum(-1)  # [b]
                log_ratio = log_prob - old_log_prob.index_select(0, idx)
                ratio = log_ratio.exp()  # pi_phi / pi_phi_bar, eq. 10
                policy_loss = -torch.min(ratio * adv, ratio.clamp(1 - p.clip_coef, 1 + p.clip_coef) * adv).mean()
                if own_targets:  # eq. 3 and the sort of sec. 3.1 on this minibatch, theta_bar's errors
                    w = self.weighting.sample(td_abs.index_select(1, idx), len(idx), self.generator,
                                              device=self.device)
                else:  # the rollout's draw
                    w = weights if weights.shape[1] == 1 else weights.index_select(1, idx)  # [K, 1|b]
                v_old, target = v.index_select(1, idx), returns.index_select(-1, idx)  # [K, b], [K|, b]
                v_new = self.value(obs_b)  # [K, b]
                error = (target - v_new).pow(2)  # [K, b]
                if p.clip_value_loss:  # each V^k moves at most clip_coef from its theta_bar value
                    v_clipped = v_old + (v_new - v_old).clamp(-p.clip_coef, p.clip_coef)
                    error = torch.maximum(error, (target - v_clipped).pow(2))
                value_loss = 0.5 * (error * w).sum(0).mean()  # eq. 4 for V (with CleanRL's 1/2)
                entropy = dist.entropy().sum(-1).mean()
                # own: weights of mean 1 (K w_k), so that each net's gradient has one plain net's scale
                # under Adam's eps (the paper leaves the loss's scale open).
                loss = policy_loss + p.value_coef * (value_loss * nets if own_targets else value_loss) \
                    - p.entropy_coef * entropy
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if own_targets:
                    norm = self._clip_as_one_value_net(p.max_grad_norm)
                else:  # plain PPO's clip: the actor and the value nets by their joint norm
                    norm = torch.nn.utils.clip_grad_norm_(params, p.max_grad_norm)
                clipped += bool(p.max_grad_norm / (float(norm) + 1e-6) < 1.0)  # clip_grad_norm_'s coefficient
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
        self.actor_changes += 1
        td = td_abs.mean(1)
        means = {k: v / max(minibatches, 1) for k, v in totals.items()}
        last_weights = w[:, 0] if own_targets else weights[:, 0]
        return {"critic_loss": means["value_loss"], "actor_loss": means["policy_loss"], "alpha": float("nan"),
                "entropy": means["entropy"], "approx_kl": means["approx_kl"], "q_mean": float(v_mix.mean()),
                **td_error_stats(td),
                "grad_clip_rate": clipped / max(minibatches, 1), "value_diversity": value_diversity(v),
                "weights": last_weights.cpu(), "td_errors": td.cpu()}

    def _values_now_and_next(self, obs: torch.Tensor, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """V^k(s) and V^k(s') [K, T] in one pass over the distinct states: within a segment, row t's
        next_obs is row t+1's obs. The K >= 2 nets' batched matmul gives a state the same values
        whatever else is in the batch; one net's plain matmul rounds by the batch's size, so plain
        PPO keeps its two passes."""
        if self.cfg.ensemble.k == 1:
            return self.value(obs), self.value(next_obs)
        shifted = (next_obs[:-1] == obs[1:]).all(1)  # [T-1]
        last = torch.tensor([len(obs) - 1], device=obs.device)
        fresh = torch.cat([(~shifted).nonzero()[:, 0], last])  # the rows whose next_obs is no row's obs
        values = self.value(torch.cat([obs, next_obs.index_select(0, fresh)]))  # [K, T + F]
        v = values[:, :len(obs)].contiguous()
        v_next = torch.cat([v[:, 1:], v[:, :1]], 1)  # row t+1's value; the last row is overwritten below
        v_next[:, fresh] = values[:, len(obs):]
        return v, v_next

    def _clip_as_one_value_net(self, max_norm: float) -> torch.Tensor:
        """Clips every gradient by the joint norm of the actor's and one value net's: the ensemble's
        norm over sqrt(K), its nets' root-mean-square norm. So the clip cuts the actor's step as it
        does in plain PPO, where K nets' norm at mean-1 weights would dominate it. Returns that norm."""
        actor = torch.nn.utils.get_total_norm([p.grad for p in self.actor.parameters()])
        values = torch.nn.utils.get_total_norm([p.grad for p in self.values.parameters()])
        norm = (actor.square() + values.square() / self.cfg.ensemble.k).sqrt()
        torch.nn.utils.clip_grads_with_norm_([*self.actor.parameters(), *self.values.parameters()], max_norm, norm)
        return norm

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
