"""One run of a peer library (Stable-Baselines3 or SBX) at rswa's settings, for `rswa bench peers`.

It runs in the peers' own venv, so it imports neither rswa nor ROS: the settings come as flags, and
one JSON line comes back. The evaluation is rswa's protocol: deterministic episodes on a separate
env whose episode i is seeded eval_seed + i.
"""

from __future__ import annotations

import argparse
import json
import os
import time


def evaluate(model, env, episodes: int, seed: int) -> float:
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    return sum(returns) / len(returns)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--library", choices=("sb3", "sbx"), required=True)
    p.add_argument("--algo", choices=("td3", "sac"), required=True)
    p.add_argument("--env", required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--warmup", type=int, required=True)
    p.add_argument("--eval-every", type=int, required=True)
    p.add_argument("--eval-episodes", type=int, required=True)
    p.add_argument("--eval-seed", type=int, required=True)
    p.add_argument("--hidden", type=int, nargs="+", required=True)
    p.add_argument("--batch-size", type=int, required=True)
    p.add_argument("--lr", type=float, required=True)
    p.add_argument("--gamma", type=float, required=True)
    p.add_argument("--tau", type=float, required=True)
    p.add_argument("--policy-delay", type=int, required=True)
    p.add_argument("--policy-noise", type=float, required=True)
    p.add_argument("--noise-clip", type=float, required=True)
    p.add_argument("--exploration-noise", type=float, required=True)
    p.add_argument("--init-alpha", type=float, required=True)
    return p


def main() -> None:
    args = parser().parse_args()
    if args.library == "sbx":  # XLA on one thread, as torch gets one
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    start = time.monotonic()
    import gymnasium as gym
    import numpy as np
    if args.library == "sb3":
        import torch
        from stable_baselines3 import SAC, TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
        torch.set_num_threads(1)
    else:
        from sbx import SAC, TD3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise

    env, eval_env = gym.make(args.env), gym.make(args.env)
    common = dict(learning_rate=args.lr, buffer_size=1_000_000, learning_starts=args.warmup,
                  batch_size=args.batch_size, tau=args.tau, gamma=args.gamma, train_freq=1, gradient_steps=1,
                  policy_kwargs=dict(net_arch=list(args.hidden)), seed=args.seed, verbose=0)
    if args.algo == "td3":
        actions = env.action_space.shape[0]
        model = TD3("MlpPolicy", env, policy_delay=args.policy_delay, target_policy_noise=args.policy_noise,
                    target_noise_clip=args.noise_clip,
                    action_noise=NormalActionNoise(np.zeros(actions), args.exploration_noise * np.ones(actions)),
                    **common)
    else:
        model = SAC("MlpPolicy", env, ent_coef=f"auto_{args.init_alpha}", **common)

    evaluations, eval_seconds = [], [0.0]

    class Evaluations(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                t = time.monotonic()
                evaluations.append({"env_steps": self.num_timesteps,
                                    "return": evaluate(self.model, eval_env, args.eval_episodes, args.eval_seed)})
                eval_seconds[0] += time.monotonic() - t
            return True

    learn_start = time.monotonic()
    model.learn(args.steps, callback=Evaluations())
    learn_s = time.monotonic() - learn_start
    updates = int(getattr(model, "_n_updates", max(args.steps - args.warmup, 0)))  # gradient steps taken
    print(json.dumps({"library": args.library, "evaluations": evaluations, "updates": updates,
                      "learn_s": round(learn_s, 2), "eval_s": round(eval_seconds[0], 2),
                      "start_s": round(learn_start - start, 2)}), flush=True)


if __name__ == "__main__":
    main()
