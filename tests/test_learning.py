"""Real MuJoCo training loops: every algorithm and weighting trains, TD3 + RSWA learns, same seed same run."""

from __future__ import annotations

import math

import pytest
import torch
from helpers import small_config, train
from rswa_bench import learning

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


@pytest.mark.slow
def test_td3_rswa_learns_inverted_pendulum(tmp_path):
    """The cheapest of `rswa bench learning`'s cases (SAC and bf16 take minutes on a slow CPU: the bench
    runs them)."""
    result = learning.check("td3-fp32", 3000, tmp_path / "run")
    print(result)
    assert result["learned"] and result["eval_return"] > result["threshold"] >= 25.0, result


def test_the_learning_bench_refuses_an_unknown_case_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown td3-fp16; the cases are td3-fp32, sac-fp32, td3-bf16"):
        learning.main(["td3-fp32", "td3-fp16"], 3000, log=print)


def test_same_seed_same_run(tmp_path):
    runs = [train(small_config("sac", "rswa"), tmp_path / f"run{i}").learner for i in range(2)]
    for a, b in zip(runs[0].actor.parameters(), runs[1].actor.parameters()):
        assert torch.equal(a, b)
    other = train(small_config("sac", "rswa", seed=1), tmp_path / "other").learner
    assert not torch.equal(next(other.actor.parameters()), next(runs[0].actor.parameters()))
