"""rswa bench learning: does RSWA learn InvertedPendulum in a few thousand env steps, for each
algorithm and precision? A local run per case, its final policy against a random policy's return.
Minutes per case on a slow CPU (bf16 without AMX or AVX-512 BF16 is emulated), so a bench, not a test."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from rswa_core.acting.policy import PolicyActor
from rswa_core.config import load_config
from rswa_core.acting.envs import make_env
from rswa_core.run.local import run_local
from rswa_core.run.evaluation import evaluate
from rswa_core.run.trainer import Trainer

ENV = "InvertedPendulum-v5"
CASES = {"td3-fp32": ("td3", "fp32"), "sac-fp32": ("sac", "fp32"), "td3-bf16": ("td3", "bf16")}
EVAL_EPISODES, EVAL_SEED, RANDOM_EPISODES = 5, 100, 20


def case_config(algo: str, precision: str, steps: int):
    """TD3 or SAC + RSWA, K=5 critics of 2x64, no early stop and no evaluations during the run. One
    torch thread: at this size a second gains nothing, and on a busy machine OpenMP's spin-waits stall it."""
    return load_config(None, {"algo": algo, "env": ENV, "total_env_steps": steps, "warmup_steps": min(500, steps // 2),
                              "seed": 0, "precision": precision, "ensemble": {"weighting": "rswa", "k": 5},
                              "network": {"hidden": [64, 64]}, "eval_every": 10**9, "eval_episodes": 0,
                              "stop_at_return": None, "threads": 1})


def random_policy_return(spec, episodes: int = RANDOM_EPISODES) -> float:
    """The mean return of uniform random actions: what learning must beat."""
    env, actor = make_env(ENV, 0), PolicyActor(spec, seed=0)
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


def learning_threshold(random_return: float) -> float:
    """Learned: four times the random policy's return, and at least 25 (a random policy gets ~5-10)."""
    return max(4 * random_return, 25.0)


def check(case: str, steps: int, run_dir: Path) -> dict:
    """One case trained for `steps` env steps in run_dir; its final policy evaluated on a fresh env."""
    algo, precision = CASES[case]
    start = time.perf_counter()
    trainer = Trainer.start(case_config(algo, precision, steps), run_dir, "local", log=lambda _: None)
    run_local(trainer, log=lambda _: None)
    wall_s = time.perf_counter() - start
    actor = PolicyActor(trainer.learner.spec, seed=0)
    actor.load_weights(trainer.learner.policy_state())
    trained = evaluate(actor, make_env(ENV, 1), episodes=EVAL_EPISODES, seed=EVAL_SEED)
    baseline = random_policy_return(trainer.learner.spec)
    return {"case": case, "env_steps": trainer.env_steps, "update_step": trainer.learner.update_step,
            "eval_return": round(trained, 2), "random_return": round(baseline, 2),
            "threshold": round(learning_threshold(baseline), 2), "learned": trained > learning_threshold(baseline),
            "wall_s": round(wall_s, 1)}


def main(cases: list[str], steps: int, log) -> dict:
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise ValueError(f"--cases: unknown {', '.join(unknown)}; the cases are {', '.join(CASES)}")
    if steps < 2:
        raise ValueError(f"--steps {steps}: a run needs at least 2 env steps")
    results = []
    with tempfile.TemporaryDirectory(prefix="rswa-bench-learning-") as tmp:
        for case in cases:
            log(f"learning: {case}, {steps} env steps on {ENV} ...")
            results.append(check(case, steps, Path(tmp) / case))
            r = results[-1]
            log(f"learning: {case}: eval return {r['eval_return']:.1f} against {r['threshold']:.1f} "
                f"(random policy {r['random_return']:.1f}) in {r['wall_s']:.0f} s")
    return {"bench": "learning", "env": ENV, "steps": steps, "cases": results,
            "checks": {f"{r['case']} learned": r["learned"] for r in results}}
