"""The actor's roles without DDS: the adder and the acting loop, the weights client, the flow gate and its progress."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rswa_actor.flow import FlowGate, Grant
from rswa_actor.status import ActorProgress
from rswa_actor.weights_client import WeightsClient
from rswa_core.acting.policy import PolicyActor
from rswa_core.data.adder import TransitionAdder
from rswa_core.config import load_config
from rswa_core.acting.environment_loop import EnvironmentLoop
from rswa_core.acting.envs import make_env
from rswa_core.agents.factory import make_learner


def step_values(i: int, obs_dim=3, action_dim=2):
    return (np.full(obs_dim, i, np.float32), np.full(action_dim, -i, np.float32), float(i),
            np.full(obs_dim, i + 0.5, np.float32), i % 5 == 4, False)


@pytest.mark.parametrize("batch_size, steps, flush_at, expect_sizes", [
    (4, 10, None, [4, 4]),  # two full batches, 2 steps pending
    (4, 10, 6, [4, 2, 4]),  # a flush sends the partial batch, the next one starts empty
    (1, 3, None, [1, 1, 1]),
    (64, 5, 4, [4]),  # a flush mid-way; one step still pending
])
def test_adder_batches(batch_size, steps, flush_at, expect_sizes):
    sent = []
    adder = TransitionAdder(batch_size, 3, 2, lambda t, v: sent.append((
        {k: np.array(getattr(t, k)) for k in ("obs", "action", "reward", "next_obs", "terminated", "episode_id")},
        v)))
    for i in range(steps):
        if i == flush_at:
            adder.flush()
        obs, action, reward, next_obs, terminated, truncated = step_values(i)
        adder.add(obs, action, reward, next_obs, terminated, truncated, math.nan, i // 5, 7)
    assert [len(b["reward"]) for b, _ in sent] == expect_sizes
    assert adder.pending == steps - sum(expect_sizes)
    rewards = np.concatenate([b["reward"] for b, _ in sent])
    np.testing.assert_array_equal(rewards, np.arange(len(rewards), dtype=np.float32))
    for b, version in sent:  # every field of every step, copied out before the arrays were reused
        i = b["reward"].astype(int)
        np.testing.assert_array_equal(b["obs"][:, 0], i)
        np.testing.assert_array_equal(b["action"][:, 0], -i)
        np.testing.assert_array_equal(b["next_obs"][:, 0], i + 0.5)
        np.testing.assert_array_equal(b["terminated"], i % 5 == 4)
        np.testing.assert_array_equal(b["episode_id"], i // 5)
        assert version == 7


def test_adder_batch_keeps_the_version_of_its_first_step_and_log_probs_of_a_policy():
    sent = []
    adder = TransitionAdder(4, 3, 2, lambda t, v: sent.append((v, np.array(t.log_prob))))
    for i, version in enumerate([0, 3, 3, 3, 3, 3]):  # warm-up step first (no log-prob): the batch is version 0
        adder.add(*step_values(i), math.nan if version == 0 else -1.5, 0, version)
    adder.flush()
    assert sent[0][0] == 0 and len(sent[0][1]) == 0, "a batch started at random carries no log-probs"
    assert sent[1][0] == 3 and sent[1][1].tolist() == [-1.5, -1.5]
    with pytest.raises(ValueError, match="batch_size"):
        TransitionAdder(0, 3, 2, lambda t, v: None)


@pytest.fixture(scope="module")
def policy_message():
    cfg = load_config(None, {"network": {"hidden": [8]}, "ensemble": {"k": 2}})
    learner = make_learner(cfg, 3, 2, [-1.0, -1.0], [1.0, 1.0])
    return learner.spec.to_json(), learner.policy_state()


def test_weights_client_swaps_only_validated_policies(policy_message):
    spec, tensors = policy_message
    client = WeightsClient(3, 2, "E-v5", seed=0)
    assert client.take() is None
    assert client.offer(spec, lambda: tensors, version=1) is None
    policy, version, kind = client.take()
    assert version == 1 and kind == "deterministic" and policy.has_weights
    assert client.take() is None, "a policy is handed over once"

    wrong = WeightsClient(4, 2, "Other-v5", seed=0)
    assert "obs 3 / action 2, Other-v5 has 4 / 2" in wrong.offer(spec, lambda: tensors, version=2)
    nan = {k: v.clone().fill_(float("nan")) for k, v in tensors.items()}
    assert "non-finite" in client.offer(spec, lambda: nan, version=3)
    missing = dict(list(tensors.items())[1:])
    assert "weights have tensors" in client.offer(spec, lambda: missing, version=4)

    def corrupt():
        raise ValueError("checksum mismatch")

    assert "checksum mismatch" in client.offer(spec, corrupt, version=5)
    assert "version 5" in client.offer("{not json", lambda: tensors, version=5)
    assert client.rejected == 4 and client.last_rejection.startswith("version 5")
    assert client.take() is None, "nothing refused is handed over; version 1 keeps acting"


def test_flow_gate_applies_each_grant_once():
    gate = FlowGate(timeout=3.0)
    gate.apply()
    assert not gate.live(0.0) and not gate.budget.allows(0), "no grant: no stepping"
    grant = Grant(env_steps=0, warmup_steps=100, total_env_steps=1000, last_sequence=-1, steps_granted=10)
    gate.offer(grant, now=1.0)
    gate.apply()
    assert gate.live(1.0) and gate.random and gate.budget.allows(9) and not gate.budget.allows(10)
    gate.budget.on_sent(0, 10)
    gate.apply()  # the same grant again gives nothing new
    assert not gate.budget.allows(0)
    assert not gate.live(4.5), "a learner silent for longer than the timeout pauses the actor"
    gate.offer(Grant(500, 100, 1000, 0, 20), now=5.0)
    gate.apply()
    assert gate.live(5.0) and not gate.random and gate.budget.allows(19)
    gate.offer(Grant(1000, 100, 1000, 0, 20), now=6.0)
    gate.apply()
    assert not gate.live(6.0), "the run is done"
    gate.offer(Grant(0, 100, 1000, None, 0), now=7.0)  # a new learner that has not heard from us yet
    gate.apply()
    assert not gate.budget.allows(0)


def test_progress_counts_steps_episodes_and_rates_from_sent_batches():
    progress = ActorProgress(recent=2)
    first = progress.snapshot(0, now=0.0)
    assert first["env_steps"] == 0 and math.isnan(first["last_episode_return"])
    progress.record(np.float32([1, 2]), np.bool_([False, False]))  # an episode spanning two batches
    progress.record(np.float32([3, 4, 5, 1]), np.bool_([True, True, True, False]))
    snap = progress.snapshot(3, pending=4, now=2.0)  # the acting loop counts the ends as they happen
    assert snap["env_steps"] == 10 and snap["episodes"] == 3 and snap["env_steps_per_s"] == 5.0
    assert snap["last_episode_return"] == 5.0 and snap["mean_episode_return"] == 4.5  # the last 2
    assert progress.episode_return == 1.0, "the open episode so far"


@pytest.mark.parametrize("algo", ["td3", "sac", "ppo"])
def test_the_acting_loop_stores_the_unclipped_sample_and_numbers_the_episodes(algo):
    """EnvironmentLoop, as the local run and the actor node both step it: the env gets the action
    clipped to its box, the adder the unclipped sample (PPO's log-prob is of it; TD3's and SAC's are
    inside the box, so the two are one); the first reset uses the seed, an episode's end bumps the id."""
    env = make_env("InvertedPendulum-v5", 0)
    cfg = load_config(None, {"algo": algo, "network": {"hidden": [8]}, "ensemble": {"k": 1, "weighting": "none"}})
    learner = make_learner(cfg, 4, 1, env.action_space.low, env.action_space.high)
    policy = PolicyActor(learner.spec, seed=0)
    policy.load_weights(learner.policy_state())
    if algo == "ppo":
        policy.log_std = policy.log_std + 1.0  # wide: samples fall outside the box
    sent, env_actions, resets = [], [], []
    step, reset = env.step, env.reset
    env.step = lambda a: (env_actions.append(np.array(a)), step(a))[1]
    env.reset = lambda seed=None: (resets.append(seed), reset(seed=seed))[1]
    loop = EnvironmentLoop(env, TransitionAdder(10_000, 4, 1, lambda t, v: sent.append((t, v))), reset_seed=5)
    ended = sum(loop.step(policy, random=False, policy_version=7) for _ in range(300))
    loop.adder.flush()
    (t, version), = sent
    stored, given = t.action[:, 0], np.array(env_actions)[:, 0]
    np.testing.assert_array_equal(np.clip(stored, -3.0, 3.0), given)
    assert (stored != given).any() == (algo == "ppo"), "only PPO's samples leave the box"
    assert (len(t.log_prob) == 300) == (algo != "td3") and version == 7
    assert ended == loop.episodes == int(t.terminated.sum() + t.truncated.sum()) > 0
    np.testing.assert_array_equal(t.episode_id, np.concatenate([[0], np.cumsum(t.terminated | t.truncated)[:-1]]))
    assert resets[0] == 5 and set(resets[1:]) == {None} and len(resets) == ended + (loop.obs is not None)


def test_a_refused_reload_keeps_the_old_weights_and_a_new_one_acts_at_once():
    """load_weights copies into the actor's own buffers: a refused set leaves them untouched, and
    an accepted one is what the next action uses, as the learner's torch actor computes it."""
    import torch

    learner = make_learner(load_config("td3-none"), 4, 1, [-3.0], [3.0])
    actor = PolicyActor(learner.spec, seed=0)
    actor.load_weights(learner.policy_state())
    obs = np.linspace(-1, 1, 4).astype(np.float32)
    before = actor.act(obs, deterministic=True)[0]
    bad = {k: v.clone() for k, v in learner.policy_state().items()}
    next(iter(bad.values())).view(-1)[0] = float("inf")
    with pytest.raises(ValueError, match="non-finite"):
        actor.load_weights(bad)
    np.testing.assert_array_equal(actor.act(obs, deterministic=True)[0], before)
    with torch.no_grad():
        for p in learner.actor.parameters():
            p.mul_(-1.5)
    actor.load_weights(learner.policy_state())
    with torch.no_grad():
        want = learner.actor(torch.as_tensor(obs)[None]).numpy()[0]
    np.testing.assert_allclose(actor.act(obs, deterministic=True)[0], want, rtol=1e-5, atol=1e-6)
    assert not np.allclose(actor.act(obs, deterministic=True)[0], before)


@pytest.mark.parametrize("algo, updates, changes", [("td3", 4, 2), ("sac", 3, 3)])
def test_actor_changes_counts_the_updates_that_change_the_acting_policy(algo, updates, changes):
    """The local run reloads its acting policy only when it changed: TD3's actor every policy_delay
    (2) updates, SAC's every update."""
    import torch

    learner = make_learner(load_config(f"{algo}-none", {"network": {"hidden": [16, 16]}}), 3, 2, [-1.0] * 2,
                           [1.0] * 2)
    g = torch.Generator().manual_seed(0)
    batch = {"obs": torch.randn(8, 3, generator=g), "action": torch.rand(8, 2, generator=g) * 2 - 1,
             "reward": torch.randn(8, generator=g), "next_obs": torch.randn(8, 3, generator=g),
             "terminated": torch.zeros(8)}
    seen = []
    for _ in range(updates):
        before = [p.clone() for p in learner.actor.parameters()]
        learner.update(batch)
        moved = any(not torch.equal(a, b) for a, b in zip(before, learner.actor.parameters()))
        seen.append((moved, learner.actor_changes))
    assert learner.actor_changes == changes
    counts = [c for _, c in seen]
    assert all(moved == (count != previous) for (moved, count), previous in zip(seen, [0] + counts[:-1]))
