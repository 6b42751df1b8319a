"""`make run`'s config against Stable-Baselines3's TD3 with its own defaults, on InvertedPendulum-v5,
alternating seed by seed in one command so that the machine's drift hits both (docs/results.md).

    pip install --target /tmp/sb3 --no-deps stable-baselines3==2.9.2   # its dependencies are rswa's
    PYTHONPATH=/tmp/sb3 .venv/bin/python docs/results/vs_sb3.py --seeds 0 1 2 --out /tmp/vs_sb3

Both are held to rswa's evaluation protocol: every 1000 env steps, 5 deterministic episodes on an
env of their own seeded seed + 10000 + i (as rswa's evaluations), stopping at the first mean return of 950 or more. Each run is a
fresh process, timed from its start to its exit; a JSON line per run, then a summary line.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from rswa_core import seeds
from rswa_core.run_dir import read_summary

THRESHOLD, EVAL_EVERY, EPISODES, BUDGET = 950.0, 1000, 5, 50_000


def sb3_run(seed: int) -> None:
    """One SB3 TD3 run with its defaults, in this process; prints its JSON line."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback

    eval_env = gym.make("InvertedPendulum-v5")

    def evaluate(model) -> float:
        returns = []
        for i in range(EPISODES):
            obs, _ = eval_env.reset(seed=seed + seeds.EVALUATION + i)  # as rswa evaluates seed `seed`
            done, total = False, 0.0
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, _ = eval_env.step(action)
                total, done = total + float(reward), terminated or truncated
            returns.append(total)
        return float(np.mean(returns))

    class StopAtThreshold(BaseCallback):
        def __init__(self):
            super().__init__()
            self.evaluations: list[tuple[int, float]] = []

        def _on_step(self) -> bool:
            if self.num_timesteps % EVAL_EVERY:
                return True
            self.evaluations.append((self.num_timesteps, evaluate(self.model)))
            return self.evaluations[-1][1] < THRESHOLD

    model = TD3("MlpPolicy", gym.make("InvertedPendulum-v5"), seed=seed)
    callback = StopAtThreshold()
    start = time.monotonic()
    model.learn(BUDGET, callback=callback)
    reached = [steps for steps, ret in callback.evaluations if ret >= THRESHOLD]
    print(json.dumps({"who": "sb3-td3", "seed": seed, "train_s": round(time.monotonic() - start, 1),
                      "env_steps": reached[0] if reached else None, "final_return": callback.evaluations[-1][1]}))


def timed(cmd: list[str]) -> tuple[float, str]:
    start = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return time.monotonic() - start, done.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, required=True, help="where rswa's run directories go")
    parser.add_argument("--sb3-run", type=int, help=argparse.SUPPRESS)  # one SB3 run, in a process of its own
    args = parser.parse_args()
    if args.sb3_run is not None:
        return sb3_run(args.sb3_run)
    rows = []
    for seed in args.seeds:
        wall, out = timed([sys.executable, __file__, "--out", str(args.out), "--sb3-run", str(seed)])
        rows.append({**json.loads(out.strip().splitlines()[-1]), "wall_s": round(wall, 1)})
        print(json.dumps(rows[-1]), flush=True)
        run = args.out / f"seed{seed}"
        wall, _ = timed([str(Path(sys.executable).parent / "rswa"), "train", "--config", "default", "--seed", str(seed),
                         "--out", str(run)])
        summary = read_summary(run)
        target = summary["stopped_at_target"] or {}
        rows.append({"who": "rswa-default", "seed": seed, "train_s": summary["wall_s"],
                     "env_steps": target.get("env_steps"), "final_return": summary["eval_return"],
                     "wall_s": round(wall, 1)})
        print(json.dumps(rows[-1]), flush=True)
    summary = {}
    for who in ("sb3-td3", "rswa-default"):
        mine = [r for r in rows if r["who"] == who]
        summary[who] = {"wall_s": [r["wall_s"] for r in mine], "env_steps": [r["env_steps"] for r in mine],
                        "final_return": [r["final_return"] for r in mine]}
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
