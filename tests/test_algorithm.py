"""The vectorised math against slow references and hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rswa_core.data.buffers import ReplayBuffer, RolloutBuffer, generalized_advantages
from rswa_core.config import load_config
from rswa_core.agents.critics import WeightedCriticEnsemble
from rswa_core.agents.ensemble import EnsembleMLP, EnsembleQ, polyak_update
from rswa_core.agents.slow_reference import LoopCriticUpdate, LoopMLPs
from rswa_core.agents.weighting import Weighting, allocate_by_td_error, mix, random_simplex_weights


@pytest.mark.parametrize("members, shared_input, layer_norm, chunk, dot_output",
                         [(1, True, False, None, False), (7, True, False, None, False), (7, False, False, 2, False),
                          (7, True, True, 3, False), (20, False, True, 6, False), (7, True, False, 2, True),
                          (7, False, True, None, True)])
def test_vectorised_ensemble_matches_loop_forward_and_gradients(members, shared_input, layer_norm, chunk, dot_output):
    torch.manual_seed(0)
    ens = EnsembleMLP(members, 9, [32, 16], 1, layer_norm=layer_norm, chunk=chunk, dot_output=dot_output)
    if layer_norm:  # not the identity init, so that a scale or shift given to the wrong member would show
        for norm in ens.norms:
            torch.nn.init.uniform_(norm.scale, 0.5, 1.5)
            torch.nn.init.uniform_(norm.shift, -0.5, 0.5)
    ens = ens.double()
    loop = LoopMLPs(ens).double()
    x = torch.randn(13, 9, dtype=torch.float64) if shared_input else torch.randn(members, 13, 9, dtype=torch.float64)
    out_vec = ens(x)  # [M, B, 1]
    out_loop = torch.stack([m(x if shared_input else x[i]) for i, m in enumerate(loop.members)])
    torch.testing.assert_close(out_vec, out_loop, rtol=1e-12, atol=1e-12)
    # A loss that weights each member differently, so a mix-up between members would show.
    scale = torch.arange(1, members + 1, dtype=torch.float64)[:, None, None]
    (out_vec.pow(2) * scale).sum().backward()
    (out_loop.pow(2) * scale).sum().backward()
    for li, layer in enumerate(ens.layers):
        for m in range(members):
            linear = loop.linears(m)[li]
            torch.testing.assert_close(layer.weight.grad[m], linear.weight.grad.T, rtol=1e-10, atol=1e-12)
            torch.testing.assert_close(layer.bias.grad[m, 0], linear.bias.grad, rtol=1e-10, atol=1e-12)
    for li, norm in enumerate(ens.norms or []):
        for m in range(members):
            reference = [x for x in loop.members[m] if isinstance(x, torch.nn.LayerNorm)][li]
            torch.testing.assert_close(norm.scale.grad[m, 0], reference.weight.grad, rtol=1e-10, atol=1e-12)
            torch.testing.assert_close(norm.shift.grad[m, 0], reference.bias.grad, rtol=1e-10, atol=1e-12)


def test_a_members_outputs_and_gradients_do_not_depend_on_its_chunk():
    """Chunks of 2, 3 and all 11 members (the last two split 5+6 and 11): the same bits, so the
    chunk size, which follows the batch, never changes a run."""
    torch.manual_seed(0)
    x, grad = torch.randn(40, 9), torch.randn(11, 40, 1)
    results = []
    for chunk in (2, 3, 11):
        ens = EnsembleMLP(11, 9, [32, 16], 1, chunk=chunk)
        ens.load_state_dict(EnsembleMLP(11, 9, [32, 16], 1).state_dict() if not results else results[0][2])
        out = ens(x)
        out.backward(grad)
        results.append((out.detach(), [p.grad for p in ens.parameters()], ens.state_dict()))
    for out, grads, _ in results[1:]:
        assert torch.equal(out, results[0][0])
        assert all(torch.equal(a, b) for a, b in zip(grads, results[0][1]))


def test_member_slice_selects_one_group():
    torch.manual_seed(0)
    q = EnsembleQ(2, 3, 4, 2, [8])
    obs, act = torch.randn(5, 4), torch.randn(5, 2)
    full = q(obs, act)  # [2, 3, 5]
    torch.testing.assert_close(q(obs, act, group=1)[0], full[1])


@pytest.mark.parametrize("k", [5, 100])
def test_bf16_critic_gradients_follow_fp32(k):
    """precision bf16 on the same batch and the same random weights: the critic gradients point the
    way fp32's do (cosine >= 0.99), and the parameters, gradients and optimizer state stay fp32."""
    cfg = load_config("td3-rswa", {"ensemble": {"k": k}}).ensemble
    g = torch.Generator().manual_seed(1)
    batch = {"obs": torch.randn(256, 17, generator=g), "action": torch.rand(256, 6, generator=g) * 2 - 1,
             "reward": torch.randn(256, generator=g), "next_obs": torch.randn(256, 17, generator=g),
             "terminated": (torch.rand(256, generator=g) < 0.1).float()}
    next_action = torch.rand(256, 6, generator=g) * 2 - 1
    grads = {}
    for precision in ("fp32", "bf16"):
        torch.manual_seed(0)
        critics = WeightedCriticEnsemble(cfg, 17, 6, [256, 256], 1e-3, "cpu", precision)
        critics.update(batch, next_action, 0.0, 0.99, torch.Generator().manual_seed(5))
        grads[precision] = torch.cat([p.grad.flatten() for p in critics.online.parameters()])
        assert all(p.dtype == torch.float32 for p in [*critics.online.parameters(), *critics.target.parameters()])
        assert all(v.dtype == torch.float32 for s in critics.optimizer.state.values() for v in s.values()
                   if v.is_floating_point())
    cosine = torch.nn.functional.cosine_similarity(grads["fp32"], grads["bf16"], dim=0)
    assert grads["bf16"].dtype == torch.float32 and cosine >= 0.99, f"cosine {cosine:.4f}"


def test_vectorised_critic_update_matches_loop_reference():
    """One full RSWA critic step (eq. 1, 3, 4, 5) vectorised vs one critic at a time: same loss, same params."""
    torch.manual_seed(0)
    cfg = load_config("td3-rswa", {"ensemble": {"k": 4}, "network": {"hidden": [16, 16]}}).ensemble
    vec = WeightedCriticEnsemble(cfg, 3, 2, [16, 16], 1e-3, "cpu")
    loop = LoopCriticUpdate(LoopMLPs(vec.online.net), LoopMLPs(vec.target.net), 2, 4, 1e-3)
    g = torch.Generator().manual_seed(1)
    batch = {"obs": torch.randn(32, 3), "action": torch.rand(32, 2) * 2 - 1, "reward": torch.randn(32),
             "next_obs": torch.randn(32, 3), "terminated": (torch.rand(32) < 0.2).float()}
    next_action = torch.rand(32, 2) * 2 - 1
    step = vec.update(batch, next_action, 0.0, 0.99, torch.Generator().manual_seed(5))
    loss = loop.update(batch, next_action, 0.99, torch.Generator().manual_seed(5))
    assert step.loss == pytest.approx(loss, rel=1e-5)
    updated = LoopMLPs(vec.online.net)
    for a, b in zip(updated.parameters(), loop.online.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    del g


def test_the_critics_statistics_come_from_the_online_critics_whatever_source_the_sort_uses():
    """RSWA sorts by eq. 1's target-critic errors (td_error_source: target); the |TD errors| it
    reports are the online critics', as every other method's are, so that spreads compare."""
    torch.manual_seed(0)
    cfg = load_config("td3-rswa", {"ensemble": {"k": 4}}).ensemble
    trained = WeightedCriticEnsemble(cfg, 3, 2, [16, 16], 1e-2, "cpu")
    batch = {"obs": torch.randn(32, 3), "action": torch.rand(32, 2) * 2 - 1, "reward": torch.randn(32),
             "next_obs": torch.randn(32, 3), "terminated": (torch.rand(32) < 0.2).float()}
    next_action = torch.rand(32, 2) * 2 - 1
    for seed in range(5):  # no soft update: the online critics move away from their targets
        trained.update(batch, next_action, 0.0, 0.99, torch.Generator().manual_seed(seed))
    with torch.no_grad():
        q_next = trained.target(batch["next_obs"], next_action)
        bootstrapped = batch["reward"] + 0.99 * (1 - batch["terminated"]) * q_next
        online_errors = (bootstrapped - trained.online(batch["obs"], batch["action"])).abs().mean(0).mean(1)
        target_errors = (bootstrapped - trained.target(batch["obs"], batch["action"])).abs().mean(0).mean(1)
    assert not torch.allclose(online_errors, target_errors, rtol=1e-3), "the test needs the two sources apart"
    for source in ("target", "online"):
        source_cfg = load_config("td3-rswa", {"ensemble": {"k": 4, "td_error_source": source}}).ensemble
        critics = WeightedCriticEnsemble(source_cfg, 3, 2, [16, 16], 1e-2, "cpu")
        critics.online.load_state_dict(trained.online.state_dict())
        critics.target.load_state_dict(trained.target.state_dict())
        step = critics.update(batch, next_action, 0.0, 0.99, torch.Generator().manual_seed(9))
        torch.testing.assert_close(step.td_abs, online_errors, msg=f"td_error_source={source}")


def test_rswa_gives_largest_weight_to_largest_td_error():
    k = 6
    td = torch.tensor([0.3, 2.0, 0.1, 0.7, 5.0, 0.2])[:, None]  # critic 4 largest, then 1, 3, 0, 5, 2
    w_bar = random_simplex_weights(k, 1, torch.Generator().manual_seed(0))
    w = allocate_by_td_error(w_bar, td)[:, 0]
    assert torch.all(w > 0) and w.sum().item() == pytest.approx(1.0, abs=1e-6)
    assert sorted(w.tolist()) == sorted(w_bar[:, 0].tolist()), "allocation must only permute the drawn weights"
    order_by_td = td[:, 0].argsort(descending=True)
    assert torch.all(w[order_by_td][:-1] >= w[order_by_td][1:]), "weights must be non-increasing in |TD|"
    assert w.argmax().item() == 4 and w.argmin().item() == 2


def test_rswa_per_sample_allocation():
    td = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])  # [K=3, B=2]
    w = Weighting("rswa", 3, "sample").sample(td, 2, torch.Generator().manual_seed(0))
    assert w.shape == (3, 2)
    assert w[:, 0].argmax() == 0 and w[:, 1].argmax() == 1
    torch.testing.assert_close(w.sum(0), torch.ones(2))


def test_rswa_weights_are_random_and_rswu_ignores_td():
    k, g = 10, torch.Generator().manual_seed(0)
    td = torch.arange(k, dtype=torch.float32)[:, None].expand(k, 4)  # critic 9 always the largest
    rswa, rswu = Weighting("rswa", k), Weighting("rswu", k)
    draws = torch.stack([rswa.sample(td, 4, g)[:, 0] for _ in range(200)])  # [200, K]
    assert draws.std(0).min() > 0.01, "RSWA weights must change from update to update"
    assert torch.all(draws.argmax(1) == 9)
    free = torch.stack([rswu.sample(td, 4, g)[:, 0] for _ in range(200)])
    torch.testing.assert_close(free.sum(1), torch.ones(200))
    # Without the TD sort, the largest-TD critic gets the top weight only about 1 time in K.
    assert (free.argmax(1) == 9).float().mean() < 0.3
    assert Weighting("averaged", k).sample(None, 4, g).unique().tolist() == pytest.approx([0.1])


def test_mix_is_the_weighted_sum():
    values = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])  # [G=1, K=2, B=2]
    torch.testing.assert_close(mix(values, torch.tensor([[0.25], [0.75]])), torch.tensor([[2.5, 3.5]]))


def test_bootstrapped_mask_blocks_gradient_from_masked_samples():
    torch.manual_seed(0)
    cfg = load_config("td3-bootstrapped", {"ensemble": {"k": 3}}).ensemble
    critics = WeightedCriticEnsemble(cfg, 3, 1, [8], 1e-3, "cpu")
    b = 6
    batch = {"obs": torch.randn(b, 3), "action": torch.randn(b, 1), "reward": torch.randn(b),
             "next_obs": torch.randn(b, 3), "terminated": torch.zeros(b),
             "masks": torch.tensor([[1, 1, 0, 1, 0, 1], [0, 1, 1, 1, 1, 0], [1, 0, 1, 0, 1, 1]], dtype=torch.float32)}
    next_action = torch.randn(b, 1)

    def grads(reward):
        c = WeightedCriticEnsemble(cfg, 3, 1, [8], 1e-3, "cpu")
        c.online.load_state_dict(critics.online.state_dict())
        c.target.load_state_dict(critics.target.state_dict())
        c.optimizer.step = lambda: None  # keep the params, read the gradients
        c.update({**batch, "reward": reward}, next_action, 0.0, 0.99, torch.Generator())
        w = c.online.net.layers[0].weight.grad.view(2, 3, -1)  # [G, K, ...]
        return w

    base = grads(batch["reward"])
    changed_reward = batch["reward"].clone()
    changed_reward[2] += 10.0  # sample 2 is masked out for critic 0 only
    moved = grads(changed_reward)
    assert torch.equal(base[:, 0], moved[:, 0]), "critic 0 has mask 0 on sample 2: no gradient from it"
    assert not torch.allclose(base[:, 1], moved[:, 1]) and not torch.allclose(base[:, 2], moved[:, 2])


def test_polyak_update():
    target, online = [torch.zeros(3), torch.ones(2)], [torch.ones(3), torch.zeros(2)]
    polyak_update(target, online, 0.1)
    torch.testing.assert_close(target[0], torch.full((3,), 0.1))
    torch.testing.assert_close(target[1], torch.full((2,), 0.9))


@pytest.mark.parametrize("capacity, adds, expect_size, expect_next", [(5, [3], 3, 3), (5, [3, 3], 5, 1),
                                                                      (5, [7], 5, 0), (4, [2, 2, 2], 4, 2)])
def test_replay_buffer_ring(capacity, adds, expect_size, expect_next):
    rb = ReplayBuffer(capacity, 2, 1, seed=0)
    counter = 0
    for n in adds:
        ids = np.arange(counter, counter + n, dtype=np.float32)
        rb.add(np.stack([ids, ids], 1), ids[:, None], ids, np.stack([ids, ids], 1) + 1, np.zeros(n, np.float32))
        counter += n
    assert len(rb) == expect_size and rb.next_index == expect_next and rb.total_added == counter
    kept = set(rb.reward[:rb.size].tolist())
    assert kept == set(range(counter - expect_size, counter)), "the newest transitions are kept"
    batch = rb.sample(64)
    assert batch["obs"].shape == (64, 2) and batch["action"].shape == (64, 1)
    torch.testing.assert_close(batch["next_obs"], batch["obs"] + 1)  # rows stay aligned
    assert set(batch["reward"].tolist()) <= kept


def test_replay_buffer_bootstrap_masks():
    rb = ReplayBuffer(10000, 1, 1, seed=0, bootstrap_k=4, bootstrap_p=0.5)
    rb.add(np.zeros((10000, 1), np.float32), np.zeros((10000, 1), np.float32), np.zeros(10000, np.float32),
           np.zeros((10000, 1), np.float32), np.zeros(10000, np.float32))
    assert rb.masks.mean() == pytest.approx(0.5, abs=0.02)
    assert rb.sample(8)["masks"].shape == (4, 8)


def test_gae_matches_hand_computation():
    gamma, lam = 0.9, 0.8
    reward = np.array([1.0, 0.0, 2.0, 1.0], np.float32)
    value = np.array([0.5, 0.4, 0.3, 0.2], np.float32)
    next_value = np.array([0.4, 0.3, 9.0, 0.7], np.float32)  # step 2 ends its episode
    terminated = np.array([0, 0, 1, 0], np.float32)
    segment_end = np.array([0, 0, 1, 1], np.float32)
    adv = generalized_advantages(reward, value, next_value, terminated, segment_end, gamma, lam)
    d = reward + gamma * (1 - terminated) * next_value - value
    expect = [d[0] + gamma * lam * (d[1] + gamma * lam * d[2]), d[1] + gamma * lam * d[2], d[2], d[3]]
    np.testing.assert_allclose(adv, expect, rtol=1e-6)


def test_rollout_buffer_marks_stream_ends():
    rb = RolloutBuffer()
    for stream in ("a", "b"):
        rb.add(stream, np.zeros((3, 2)), np.zeros((3, 1)), np.ones(3), np.zeros((3, 2)), [0, 0, 0], [0, 1, 0],
               np.zeros(3), [0, 0, 1])
    data = rb.concatenated()
    assert len(rb) == 6
    np.testing.assert_array_equal(data["segment_end"], [0, 1, 1, 0, 1, 1])
    assert "episode_id" not in data
    # a's actor restarts: what it sent ends where it is, and its new start is a trajectory of its own
    rb.end_stream("a")
    rb.add("a", np.zeros((2, 2)), np.zeros((2, 1)), np.ones(2), np.zeros((2, 2)), [0, 0], [0, 0], np.zeros(2),
           [0, 0])
    data = rb.concatenated()
    assert len(rb) == 8
    np.testing.assert_array_equal(data["segment_end"], [0, 1, 1, 0, 1, 1, 0, 1])  # b, a's old start, a's new


def test_an_episode_ended_without_a_done_flag_ends_its_ppo_segment():
    """An actor that ends an episode with no step (its robot lost or restarted) sends no terminated or
    truncated flag; the next episode's id tells GAE not to carry advantages across."""
    rb = RolloutBuffer()
    rb.add("a", np.zeros((4, 2)), np.zeros((4, 1)), np.ones(4), np.zeros((4, 2)), [0, 0, 0, 0], [0, 0, 0, 0],
           np.zeros(4), [7, 7, 8, 8])
    np.testing.assert_array_equal(rb.concatenated()["segment_end"], [0, 1, 0, 1])


@pytest.mark.parametrize("kind_algo", ["td3", "sac", "ppo"])
def test_numpy_acting_matches_the_torch_policy(kind_algo):
    """Actors run the policy in numpy; the torch network is the definition."""
    import math

    from rswa_core.acting.policy import PolicyActor
    from rswa_core.agents.factory import make_learner

    cfg = load_config(f"{kind_algo}-rswa", {"ensemble": {"k": 2}, "network": {"hidden": [32, 32]}})
    learner = make_learner(cfg, 5, 2, [-2.0, -1.0], [2.0, 1.0])
    actor = PolicyActor(learner.spec, seed=0)
    actor.load_weights(learner.policy_state())
    obs = np.random.default_rng(0).standard_normal((20, 5)).astype(np.float32)
    net = learner.actor
    with torch.no_grad():
        for o in obs:
            a, _ = actor.policy_output(o, deterministic=True)
            t = torch.as_tensor(o)[None]
            if kind_algo == "td3":
                want = net(t)[0]
            elif kind_algo == "sac":
                want = net(t, torch.Generator().manual_seed(0))[2][0]
            else:
                want = net.distribution(t).mean[0]
            np.testing.assert_allclose(a, want.numpy(), rtol=1e-5, atol=1e-6)
            sample, log_prob = actor.policy_output(o, deterministic=False)
            if kind_algo == "ppo":  # the log-prob PPO trusts must be the torch distribution's
                want_lp = float(net.log_prob(t, torch.as_tensor(sample)[None])[0])
                assert log_prob == pytest.approx(want_lp, rel=1e-4, abs=1e-4)
            elif kind_algo == "sac":
                assert math.isfinite(log_prob) and np.all(np.abs(sample) < 1)
