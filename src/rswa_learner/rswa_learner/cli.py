"""The `rswa` command line: train, bench."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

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
    from .launch import train

    overrides = [f"{key}={value}" for key, value in _flat(_overrides(args))]
    try:
        return train(args.config, overrides, Path(args.out) if args.out else None, args.actors, args.resume)
    except ConfigError as e:
        print(f"rswa train: {e}", file=sys.stderr)
        return 2


def _flat(tree: dict, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield prefix + key, json.dumps(value)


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
    train.add_argument("--actors", type=int, default=2, help="actor processes (default 2)")
    train.add_argument("--out", help="run directory")
    train.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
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
