"""The `rswa` command line: train, bench."""

from __future__ import annotations

import argparse
import json
import sys
import time

from .core.config import ConfigError, load_config, set_dotted


def _overrides(args) -> dict:
    over: dict = {}
    for flag, key in (("env", "env"), ("algo", "algo"), ("weighting", "ensemble.weighting"), ("k", "ensemble.k"),
                      ("steps", "total_env_steps"), ("seed", "seed")):
        value = getattr(args, flag, None)
        if value is not None:
            set_dotted(over, key, value)
    for item in getattr(args, "set", None) or []:
        key, _, raw = item.partition("=")
        import yaml

        set_dotted(over, key, yaml.safe_load(raw))
    return over


def cmd_train(args) -> int:
    from rswa_actor.envs import EnvError, make_env

    from .core.loop import train_local

    try:
        cfg = load_config(args.config, _overrides(args))
        env, eval_env = make_env(cfg.env, cfg.seed), make_env(cfg.env, cfg.seed + 1000)
    except (ConfigError, EnvError) as e:
        print(f"rswa train: {e}", file=sys.stderr)
        return 2
    print(f"rswa train: {cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, "
          f"{cfg.total_env_steps} env steps, seed {cfg.seed}", flush=True)
    start = time.perf_counter()
    every = max(cfg.total_env_steps // 20, 1)

    def progress(step, result):
        if step % every and step != cfg.total_env_steps:
            return
        rets = result.episode_returns[-10:]
        mean = sum(rets) / len(rets) if rets else float("nan")
        ev = f"{result.evaluations[-1][1]:.1f}" if result.evaluations else "-"
        print(f"  step {step:>8}/{cfg.total_env_steps}  {step / (time.perf_counter() - start):6.0f} steps/s  "
              f"updates {result.updates:>7}  episodes {len(result.episode_returns):>5}  "
              f"return(last10) {mean:8.1f}  eval {ev}", flush=True)

    result, _ = train_local(cfg, env, eval_env, progress)
    print(json.dumps({"env_steps": cfg.total_env_steps, "updates": result.updates,
                      "seconds": round(result.seconds, 1), "evaluations": result.evaluations}))
    return 0


def cmd_bench(args) -> int:
    from . import bench

    return bench.main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rswa", description="RSWA ensemble-critic RL over ROS 2")
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="train a policy")
    train.add_argument("--config", default="default", help="YAML file or shipped config name (default: default)")
    train.add_argument("--env", help="Gymnasium id or dmc:DOMAIN-TASK")
    train.add_argument("--algo", choices=["td3", "sac", "ppo"])
    train.add_argument("--weighting", choices=["rswa", "rswu", "averaged", "bootstrapped", "none"])
    train.add_argument("--k", type=int, help="critics per ensemble")
    train.add_argument("--steps", type=int, help="total env steps")
    train.add_argument("--seed", type=int)
    train.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config key, e.g. td3.tau=0.01")
    train.set_defaults(func=cmd_train)

    bench = sub.add_parser("bench", help="benchmarks that print JSON")
    bench.add_argument("target", choices=["learner"])
    bench.add_argument("--json", action="store_true", help="print only the JSON result line")
    bench.add_argument("--threads", type=int, default=2)
    bench.add_argument("--ks", default="2,10,100")
    bench.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
