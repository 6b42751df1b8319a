"""PPO's recipe beyond the paper (CleanRL's ppo_continuous_action): running observation and reward
statistics, stored in checkpoints and carried by the policy to actors and exported files; the
annealed learning rate; the clipped value loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import small_config, train

from rswa_core.acting.policy import PolicyActor
from rswa_core.run.checkpoint import load_checkpoint, save_checkpoint
from rswa_core.config import load_config
from rswa_core.run.export import export_policy, load_policy
from rswa_core.agents.factory import make_learner
from rswa_core.data.normalization import RewardScaler, RunningMoments


def rollout(seed: int, n: int = 128, obs_dim: int = 4, offset: float = 5.0, scale: float = 3.0):
    """A rollout whose observations are far from N(0, 1), so normalisation changes them."""
    rng = np.random.default_rng(seed)
    end = np.zeros(n, np.float32)
    end[[40, 90, n - 1]] = 1
    obs = (offset + scale * rng.standard_normal((n + 1, obs_dim))).astype(np.float32)
    return {"obs": obs[:-1], "next_obs": obs[1:], "action": rng.standard_normal((n, 1), np.float32),
            "reward": (10 * rng.standard_normal(n)).astype(np.float32), "terminated": np.zeros(n, np.float32),
            "truncated": np.zeros(n, np.float32), "log_prob": rng.standard_normal(n, np.float32) - 1,
            "segment_end": end}


def test_running_moments_equal_the_moments_of_all_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (n, 3)) for n in (1, 7, 50, 200)]
    moments = RunningMoments((3,))
    for b in batches:
        moments.update(b)
    data = np.concatenate(batches)
    np.testing.assert_allclose(moments.mean, data.mean(0), rtol=1e-6)
    np.testing.assert_allclose(moments.var, data.var(0), rtol=1e-6)


def test_reward_scaler_divides_by_the_discounted_returns_std_restarting_at_segment_ends():
    reward = np.array([1.0, 2.0, 3.0, 100.0, 1.0], np.float32)
    end = np.array([0, 0, 1, 0, 1], np.float32)
    scaler = RewardScaler(gamma=0.5, clip=10.0)
    scaled = scaler(reward, end)
    returns = np.array([1.0, 2.5, 4.25, 100.0, 51.0])  # restarts after index 2
    std = np.sqrt(returns.var() + 1e-8)
    assert scaler.scale == pytest.approx(std, rel=1e-6)
    np.testing.assert_allclose(scaled, np.clip(reward / std, -10, 10), rtol=1e-6)
    tight = RewardScaler(gamma=0.5, clip=0.05)(reward, end)
    assert tight.max() == pytest.approx(0.05)


def test_the_ppo_configs_use_the_recipe():
    for weighting in ("none", "rswa", "rswu", "averaged"):
        p = load_config(f"ppo-{weighting}").ppo
        assert p.normalize_obs and p.normalize_rewards and p.anneal_lr and p.clip_value_loss, weighting
        assert load_config(f"ppo-{weighting}").network.hidden == [64, 64]


def test_observation_statistics_follow_the_rollouts_and_actors_act_on_them():
    cfg = small_config("ppo", "rswa")
    learner = make_learner(cfg, 4, 1, [-3.0], [3.0])
    assert learner.spec.extra["obs_clip"] == cfg.ppo.obs_clip
    first, second = rollout(0), rollout(1)
    learner.update(first)
    np.testing.assert_allclose(learner.actor.obs_mean.numpy(), first["obs"].mean(0), rtol=1e-5)
    learner.update(second)
    both = np.concatenate([first["obs"], second["obs"]])
    np.testing.assert_allclose(learner.actor.obs_mean.numpy(), both.mean(0), rtol=1e-5)
    np.testing.assert_allclose(learner.actor.obs_var.numpy(), both.var(0), rtol=1e-4)
    # The actor (numpy, as actor processes run it) acts on the same normalised inputs as the learner.
    actor = PolicyActor(learner.spec, seed=0)
    actor.load_weights(learner.policy_state())
    obs = both[:10]
    with torch.no_grad():
        want = learner.actor.distribution(torch.as_tensor(obs)).mean.numpy()
        raw = learner.actor.net(torch.as_tensor(obs)).numpy()  # what the net gives unnormalised inputs
    got = np.stack([actor.policy_output(o, deterministic=True)[0] for o in obs])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
    assert not np.allclose(got, raw, atol=1e-3)  # the normalisation did change the inputs
    # Far outside the seen range, inputs are clipped at obs_clip standard deviations.
    far = np.full(4, 1e6, np.float32)
    assert np.allclose(actor.policy_output(far, True)[0], actor.policy_output(far * 10, True)[0])


def test_normalisation_round_trips_through_a_checkpoint(tmp_path):
    cfg = small_config("ppo", "rswa")
    first = make_learner(cfg, 4, 1, [-3.0], [3.0])
    for i in range(3):
        first.update(rollout(i))
    save_checkpoint(tmp_path / "ckpt", first.state())
    torch.manual_seed(7)
    second = make_learner(cfg, 4, 1, [-3.0], [3.0])
    second.load_state(load_checkpoint(tmp_path / "ckpt")[0])
    assert torch.equal(second.actor.obs_mean, first.actor.obs_mean)
    assert second.obs_moments.count == first.obs_moments.count
    assert second.reward_scaler.scale == first.reward_scaler.scale
    s1, s2 = first.update(rollout(9)), second.update(rollout(9))
    assert s1["critic_loss"] == s2["critic_loss"] and s1["actor_loss"] == s2["actor_loss"]
    assert torch.equal(first.actor.obs_var, second.actor.obs_var)


def test_learning_rate_falls_linearly_to_zero_over_the_runs_iterations():
    cfg = small_config("ppo", "none", steps=128 * 4)
    learner = make_learner(cfg, 4, 1, [-3.0], [3.0])
    lrs = []
    for i in range(4):
        learner.update(rollout(i))
        lrs.append(learner.optimizer.param_groups[0]["lr"])
    assert lrs == pytest.approx([cfg.ppo.lr * f for f in (1.0, 0.75, 0.5, 0.25)])
    fixed = make_learner(small_config("ppo", "none", steps=512, ppo={"anneal_lr": False}), 4, 1, [-3.0], [3.0])
    fixed.update(rollout(0))
    fixed.update(rollout(1))
    assert fixed.optimizer.param_groups[0]["lr"] == cfg.ppo.lr


def test_value_loss_clipping_changes_the_value_update():
    base = {"ppo": {"normalize_rewards": False}}
    updates = {}
    for clip in (True, False):
        cfg = small_config("ppo", "none", **{"ppo": {**base["ppo"], "clip_value_loss": clip}})
        learner = make_learner(cfg, 4, 1, [-3.0], [3.0])
        learner.update(rollout(0))  # rewards of std 10: every value moves far more than clip_coef
        updates[clip] = learner.values.layers[-1].bias.detach().clone()
    assert not torch.equal(updates[True], updates[False])


def test_exported_ppo_policy_carries_its_normalisation(tmp_path):
    """A local PPO run, exported: the file's policy gives the learner's actions on raw observations."""
    cfg = small_config("ppo", "rswa", steps=512)
    trainer = train(cfg, tmp_path / "run")
    mean = trainer.learner.actor.obs_mean.numpy()
    assert np.abs(mean).max() > 0  # statistics were gathered from the pendulum's states
    path = tmp_path / "policy.safetensors"
    export_policy(tmp_path / "run", path)
    policy, _ = load_policy(path, obs_dim=4, action_dim=1)
    np.testing.assert_array_equal(policy.policy.obs_mean.numpy(), mean)
    obs = np.random.default_rng(0).standard_normal((20, 4)).astype(np.float32) * 0.2
    with torch.no_grad():
        want = trainer.learner.actor.distribution(torch.as_tensor(obs)).mean.numpy()
    got = np.stack([policy.policy_output(o, deterministic=True)[0] for o in obs])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
