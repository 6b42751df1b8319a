"""Real MuJoCo training loops: every algorithm and weighting trains, RSWA learns, same seed same run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers import ENV, small_config, train
from rswa_core.acting import PolicyActor
from rswa_core.envs import make_env
from rswa_core.factory import make_learner
from rswa_core.trainer import evaluate

COMBOS = [(a, w) for a in ("td3", "sac", "ppo") for w in ("rswa", "rswu", "averaged", "bootstrapped", "none")
          if not (a == "ppo" and w == "bootstrapped")]


@pytest.mark.parametrize("algo, weighting", COMBOS)
def test_every_algorithm_and_weighting_trains(algo, weighting, tmp_path):
    cfg = small_config(algo, weighting)
    trainer = train(cfg, tmp_path / "run")
    learner = trainer.learner
    assert learner.update_step > 0
    stats = trainer.last_stats
    for key in ("critic_loss", "actor_loss", "q_mean", "td_error_mean"):
        assert math.isfinite(stats[key]), f"{key} = {stats[key]}"
    w = stats["weights"]
    assert w.shape == (cfg.ensemble.k,) and torch.all(w > 0) and float(w.sum()) == pytest.approx(1.0, abs=1e-5)
    for p in learner.actor.parameters():
        assert torch.isfinite(p).all()


def random_policy_return(episodes=20):
    env = make_env(ENV, 0)
    actor = PolicyActor(make_learner(small_config("td3", "rswa"), 4, 1, env.action_space.low,
                                     env.action_space.high).spec, seed=0)
    returns = []
    for i in range(episodes):
        env.reset(seed=i)
        done, total = False, 0.0
        while not done:
            _, a, _ = actor.act(None, random=True)
            _, r, term, trunc, _ = env.step(a)
            total, done = total + r, term or trunc
        returns.append(total)
    return float(np.mean(returns))


@pytest.mark.slow
@pytest.mark.parametrize("algo, precision", [("td3", "fp32"), ("sac", "fp32"), ("td3", "bf16")])
def test_rswa_learns_inverted_pendulum(algo, precision, tmp_path):
    cfg = small_config(algo, "rswa", steps=3000, warmup_steps=500, ensemble={"k": 5},
                       network={"hidden": [64, 64]}, precision=precision)
    learner = train(cfg, tmp_path / "run").learner
    actor = PolicyActor(learner.spec, seed=0)
    actor.load_weights(learner.policy_state())
    trained = evaluate(actor, make_env(ENV, 1), episodes=5, seed=100)
    baseline = random_policy_return()
    print(f"{algo}+rswa ({precision}) after 3000 steps: eval return {trained:.1f}, random policy {baseline:.1f}")
    assert trained > max(4 * baseline, 25.0)


def test_same_seed_same_run(tmp_path):
    runs = [train(small_config("sac", "rswa"), tmp_path / f"run{i}").learner for i in range(2)]
    for a, b in zip(runs[0].actor.parameters(), runs[1].actor.parameters()):
        assert torch.equal(a, b)
    other = train(small_config("sac", "rswa", seed=1), tmp_path / "other").learner
    assert not torch.equal(next(other.actor.parameters()), next(runs[0].actor.parameters()))
