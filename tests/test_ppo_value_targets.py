"""PPO + RSWA with each value net's own target (ppo.value_targets: own), against the shared-target
reading it sits beside: the targets, the redraw of the loss's weights per minibatch, the loss's
scale, the clip, and the statistics both readings report."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import small_config
from test_ppo_recipe import rollout

from rswa_core.config import load_config
from rswa_core.agents.factory import make_learner
from rswa_core.agents.ppo import advantages_and_returns, value_diversity


def learner(weighting: str, value_targets: str, k: int | None = None, **ppo):
    ensemble = {"weighting": weighting} if k is None else {"weighting": weighting, "k": k}
    cfg = small_config("ppo", weighting, ensemble=ensemble, ppo={"value_targets": value_targets, **ppo})
    return make_learner(cfg, 4, 1, [-3.0], [3.0])


def gae_by_hand(reward, value, next_value, terminated, segment_end, gamma, lam) -> np.ndarray:
    """One value function's GAE, written out for one row at a time."""
    out, running = np.zeros(len(reward)), 0.0
    for t in reversed(range(len(reward))):
        delta = reward[t] + gamma * (1 - terminated[t]) * next_value[t] - value[t]
        running = delta + gamma * lam * (1 - segment_end[t]) * running
        out[t] = running
    return out


def test_the_shared_reading_is_the_default_so_recorded_runs_keep_their_meaning():
    assert load_config("ppo-rswa").ppo.value_targets == "shared"


def test_own_targets_are_each_nets_gae_return_and_the_advantage_stays_the_mixed_values():
    rng = np.random.default_rng(0)
    k, n, gamma, lam = 3, 50, 0.9, 0.8
    reward = rng.standard_normal(n).astype(np.float32)
    terminated, segment_end = np.zeros(n, np.float32), np.zeros(n, np.float32)
    terminated[20], segment_end[[20, 35, n - 1]] = 1, 1
    v, v_next = torch.randn(k, n), torch.randn(k, n)
    weights = torch.tensor([[0.5], [0.3], [0.2]])
    v_mix, v_next_mix = (v * weights).sum(0), (v_next * weights).sum(0)
    args = (reward, terminated, segment_end, v, v_next, v_mix, v_next_mix, gamma, lam)
    advantages, own = advantages_and_returns(*args, own_targets=True)
    assert own.shape == (k, n)
    for net in range(k):
        want = gae_by_hand(reward, v[net].numpy(), v_next[net].numpy(), terminated, segment_end, gamma, lam)
        np.testing.assert_allclose(own[net].numpy(), want + v[net].numpy(), rtol=1e-5, atol=1e-5)
    mixed = gae_by_hand(reward, v_mix.numpy(), v_next_mix.numpy(), terminated, segment_end, gamma, lam)
    np.testing.assert_allclose(advantages.numpy(), mixed, rtol=1e-5, atol=1e-5)
    shared_advantages, shared = advantages_and_returns(*args, own_targets=False)
    assert torch.equal(shared_advantages, advantages)
    np.testing.assert_allclose(shared.numpy(), mixed + v_mix.numpy(), rtol=1e-5, atol=1e-5)
    assert not torch.allclose(own[0], own[1])  # the nets' targets differ where their values do


def grads_at_the_first_step(ppo_learner, data) -> dict[str, torch.Tensor]:
    """The value nets' gradients as the optimiser takes its first step (after the clip)."""
    seen = {}

    def keep(optimizer, *_):
        if not seen:
            seen.update({name: p.grad.clone() for name, p in ppo_learner.values.named_parameters()})
    ppo_learner.optimizer.register_step_pre_hook(keep)
    ppo_learner.update(data)
    return seen


def test_each_value_net_learns_as_one_plain_ppo_value_net_on_its_own_target():
    """Averaged K=2 with own targets: each net's gradient equals plain PPO's on that net, so each
    regresses to its own return at one plain net's gradient scale (the clip off, as it would
    otherwise mix in the actor's norm, which differs: its advantage is the ensemble's)."""
    ensemble = learner("averaged", "own", k=2, max_grad_norm=1e9, normalize_rewards=False)
    plains = [learner("none", "shared", max_grad_norm=1e9, normalize_rewards=False) for _ in range(2)]
    for net, plain in enumerate(plains):
        with torch.no_grad():
            for mine, theirs in zip(plain.values.parameters(), ensemble.values.parameters()):
                mine.copy_(theirs[net:net + 1])
    data = rollout(0)
    ensemble_grads = grads_at_the_first_step(ensemble, data)
    for net, plain in enumerate(plains):
        plain_grads = grads_at_the_first_step(plain, data)
        for name, grad in plain_grads.items():
            torch.testing.assert_close(ensemble_grads[name][net:net + 1], grad, rtol=1e-5, atol=1e-6)


def test_the_shared_reading_scales_each_nets_gradient_by_its_weight():
    """The contrast: with shared targets and sum-1 weights, K=2 averaged nets get half the gradient
    each of what the own reading gives them, on the same targets (both nets copies of one)."""
    grads = {}
    for reading in ("shared", "own"):
        ensemble = learner("averaged", reading, k=2, max_grad_norm=1e9, normalize_rewards=False)
        with torch.no_grad():
            for p in ensemble.values.parameters():
                p[1].copy_(p[0])  # one net twice: the mixed value is each net's, so the targets agree
        grads[reading] = grads_at_the_first_step(ensemble, rollout(0))
    for name in grads["own"]:
        torch.testing.assert_close(grads["shared"][name] * 2, grads["own"][name], rtol=1e-5, atol=1e-6)


def test_own_targets_redraw_the_weights_every_minibatch_from_its_errors():
    ppo_learner = learner("rswa", "own")
    calls = []
    draw = ppo_learner.weighting.sample

    def counted(td_abs, batch_size, generator, device=None):
        calls.append(td_abs.shape)
        return draw(td_abs, batch_size, generator, device)
    ppo_learner.weighting.sample = counted
    stats = ppo_learner.update(rollout(0))
    p = ppo_learner.cfg.ppo
    minibatches = p.epochs * (p.rollout_steps // p.minibatch_size)
    assert calls == [(3, p.rollout_steps)] + [(3, p.minibatch_size)] * minibatches  # the rollout's, then each step's
    assert stats["weights"].sum().item() == pytest.approx(1.0)  # reported as the mixture's weights

    shared = learner("rswa", "shared")
    calls.clear()
    draw = shared.weighting.sample
    shared.weighting.sample = counted
    shared.update(rollout(0))
    assert calls == [(3, p.rollout_steps)]


def test_own_targets_sort_each_minibatchs_weights_by_its_theta_bar_errors():
    """The weights of a minibatch step go to the nets in the order of that minibatch's errors:
    every draw takes its rows of the rollout's theta_bar errors."""
    ppo_learner = learner("rswa", "own")
    seen = []
    draw = ppo_learner.weighting.sample

    def kept(td_abs, batch_size, generator, device=None):
        w = draw(td_abs, batch_size, generator, device)
        seen.append((td_abs.clone(), w))
        return w
    ppo_learner.weighting.sample = kept
    ppo_learner.update(rollout(1))
    rollout_errors = seen[0][0]
    for errors, w in seen[1:]:
        assert all(any(torch.equal(col, rollout_errors[:, j]) for j in range(rollout_errors.shape[1]))
                   for col in errors.T[:3])  # the minibatch's columns are the rollout's
        assert torch.equal(errors.mean(1).argsort(), w[:, 0].argsort())  # largest error, largest weight


def test_the_clip_counts_the_ensemble_as_one_value_net():
    """With K=100 nets the ensemble's joint norm is 10x one net's; the own reading's clip sees one
    net's, so the actor's step is cut as in plain PPO, not 10x harder."""
    ppo_learner = learner("rswa", "own", k=100)
    actor_params, value_params = list(ppo_learner.actor.parameters()), list(ppo_learner.values.parameters())
    for p in actor_params:
        p.grad = torch.zeros_like(p)
    actor_params[0].grad.view(-1)[0] = 0.3  # the actor's norm: 0.3
    for p in value_params:
        p.grad = torch.zeros_like(p)
    value_params[0].grad[:, 0, 0] = 0.4  # every one of the 100 nets' norm: 0.4; all 100 together: 4.0
    norm = ppo_learner._clip_as_one_value_net(max_norm=0.25)
    assert float(norm) == pytest.approx(0.5)  # sqrt(0.3^2 + 4.0^2 / 100), not sqrt(0.3^2 + 4.0^2) = 4.01
    assert actor_params[0].grad.view(-1)[0].item() == pytest.approx(0.3 * 0.25 / 0.5, rel=1e-5)
    assert value_params[0].grad[0, 0, 0].item() == pytest.approx(0.4 * 0.25 / 0.5, rel=1e-5)


@pytest.mark.parametrize("weighting, reading", [("none", "shared"), ("rswa", "shared"), ("rswa", "own")])
def test_the_clip_rate_counts_the_minibatch_steps_the_clip_cut(weighting, reading):
    assert learner(weighting, reading, max_grad_norm=1e-4).update(rollout(0))["grad_clip_rate"] == 1.0
    assert learner(weighting, reading, max_grad_norm=1e9).update(rollout(0))["grad_clip_rate"] == 0.0


def test_value_diversity_is_the_std_over_the_nets_relative_to_the_mean_value():
    values = torch.tensor([[1.0, 2.0], [3.0, 6.0]])  # std over the 2 nets: 1 and 2; mean |value| 3
    assert value_diversity(values) == pytest.approx(0.5)
    assert value_diversity(torch.tensor([[1.0, -2.0]])) == 0.0  # one net
    assert learner("none", "shared").update(rollout(0))["value_diversity"] == 0.0
    assert learner("rswa", "shared").update(rollout(0))["value_diversity"] > 0.1  # nets initialised apart


def test_with_one_net_the_own_reading_is_plain_ppo():
    """K=1: one net's own target is the mixed value's, its weight is 1 either way, and the clip's
    norm is the joint one. The two readings give the same policy and values."""
    data = [rollout(i) for i in range(3)]
    learners = [learner("none", reading) for reading in ("shared", "own")]
    for ppo_learner in learners:
        for d in data:
            ppo_learner.update(d)
    for a, b in zip(learners[0].actor.parameters(), learners[1].actor.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for a, b in zip(learners[0].values.parameters(), learners[1].values.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
