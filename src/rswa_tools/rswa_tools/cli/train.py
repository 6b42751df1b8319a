"""rswa train: one run, distributed over DDS on this machine (default) or on a Ray cluster (--ray), or
in one process (--local)."""

from __future__ import annotations

import sys
from pathlib import Path

from rswa_core.config import (ALGORITHMS, DEVICES, PRECISIONS, WEIGHTINGS, ConfigError, config_field, config_help,
                              load_config, merge, overrides_from_items, set_dotted)
from rswa_core.acting.envs import make_env
from rswa_core.options import add_option_flag
from rswa_core.run.run_dir import BAG, CONFIG, default_run_dir, new_run_dir, read_config
from rswa_runner.distributed import ACTOR_CPUS
from . import child


# The flags that set a config key: flag -> (key, argparse extras). Their help and type are the key's.
FLAG_KEYS = {"env": ("env", {}), "algo": ("algo", {"choices": ALGORITHMS}),
             "weighting": ("ensemble.weighting", {"choices": WEIGHTINGS}), "k": ("ensemble.k", {}),
             "steps": ("total_env_steps", {}), "seed": ("seed", {}),
             "precision": ("precision", {"choices": PRECISIONS}), "device": ("device", {"choices": DEVICES}),
             "stop_at_return": ("stop_at_return", {"metavar": "R"}),
             "seed_from": ("seed_from", {"metavar": "BAG"})}


def add_config_flag(p, flag: str) -> None:
    key, extras = FLAG_KEYS[flag]
    typ = config_field(key)[1]
    typ = next((t for t in (int, float) if t is typ or t in getattr(typ, "__args__", ())), None)
    p.add_argument(f"--{flag.replace('_', '-')}", help=f"{config_help(key)} (config key {key})",
                   **({"type": typ} if typ else {}), **extras)


def add_parser(sub):
    p = sub.add_parser("train", help="train a policy")
    p.add_argument("--config", default="default", help="YAML file or shipped config name (default: default)")
    for flag in FLAG_KEYS:
        if flag != "seed_from":
            add_config_flag(p, flag)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="any config key, e.g. td3.tau=0.01")
    p.add_argument("--actors", type=int, default=2, help="actor processes (default 2)")
    p.add_argument("--robots", metavar="NS,NS", help="ros: envs: one actor per robot, on the robot's topics "
                   "under each namespace (e.g. robot0,robot1)")
    p.add_argument("--out", help="run directory")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint "
                                                   "(one started --local or distributed)")
    p.add_argument("--local", action="store_true",
                   help="one process, no DDS: the same trainer and run directory (what experiments use)")
    add_option_flag(p, "checkpoint_every", metavar="STEPS")
    p.add_argument("--no-record", action="store_true", help=f"do not record the run to DIR/{BAG}")
    add_config_flag(p, "seed_from")
    add_option_flag(p, "save_replay")
    p.add_argument("--foxglove", action="store_true", help="also serve the topics to Foxglove on ws://127.0.0.1:8765")
    p.add_argument("--use-sim-time", action="store_true",
                   help="every node on /clock (use_sim_time): a simulator's time, e.g. the MuJoCo robot's "
                        "publish_clock")
    p.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                   help="let a Ray cluster place the nodes: the cluster at ADDRESS (HOST:PORT or auto), or without "
                        "one a local cluster (docs/cluster.md)")
    p.add_argument("--actor-cpus", type=float, metavar="N",
                   help=f"--ray: the CPUs each actor asks for (default {ACTOR_CPUS:g})")
    p.add_argument("--discovery-server", action="store_true",
                   help="--ray: start a Fast DDS discovery server beside the learner and point every node at it "
                        "(always on when the cluster spans hosts)")
    p.add_argument("--key", metavar="FILE", help="sign weights, transitions and flow control with this HMAC key "
                   "(rswa keygen FILE); every node refuses what is not signed for this run")
    return p


def refuse_ignored_flags(args) -> None:
    """A flag that would do nothing is an error, not a silent no-op."""
    given = [f"--{flag.replace('_', '-')}" for flag in FLAG_KEYS if getattr(args, flag) is not None]
    given += ["--set"] * bool(args.set) + ["--out"] * bool(args.out) + ["--config"] * (args.config != "default")
    if args.resume and given:
        raise ConfigError(f"{', '.join(given)} cannot change a resumed run: it continues with the config in "
                          f"{Path(args.resume) / CONFIG}")
    if args.local:
        ignored = ["--no-record"] * args.no_record + ["--foxglove"] * args.foxglove + \
                  ["--actors"] * (args.actors != 2) + ["--save-replay"] * args.save_replay + \
                  ["--key"] * bool(args.key) + ["--robots"] * bool(args.robots) + ["--use-sim-time"] * args.use_sim_time
        if ignored:
            raise ConfigError(f"{', '.join(ignored)} apply to distributed runs only (--local has no actors, "
                              f"no DDS, and always checkpoints its replay buffer)")
    elif args.actors < 1:
        raise ConfigError("--actors must be >= 1")
    if args.ray is None:
        ray_only = ["--actor-cpus"] * (args.actor_cpus is not None) + ["--discovery-server"] * args.discovery_server
        if ray_only:
            raise ConfigError(f"{', '.join(ray_only)} apply to --ray runs only")
    else:
        cannot = ["--local"] * args.local + ["--robots"] * bool(args.robots) + ["--foxglove"] * args.foxglove
        if cannot:
            raise ConfigError(f"--ray cannot honour {', '.join(cannot)}: Ray places a distributed run's nodes on "
                              f"any host (robots are bound to theirs; run `rswa foxglove` where you watch)")
        if args.actor_cpus is not None and args.actor_cpus <= 0:
            raise ConfigError("--actor-cpus must be > 0")
    if args.robots is not None:
        robots = args.robots.split(",")
        if not all(robots) or len(set(robots)) != len(robots):
            raise ConfigError(f"--robots takes distinct namespaces separated by commas, not {args.robots!r}")
        if args.actors not in (2, len(robots)):
            raise ConfigError(f"--actors {args.actors} and --robots: one actor runs per robot ({len(robots)})")
    if args.checkpoint_every < 1:
        raise ConfigError("--checkpoint-every must be >= 1")


def run(args) -> int:
    try:
        refuse_ignored_flags(args)
        if args.seed_from:
            if not Path(args.seed_from).exists():
                raise ConfigError(f"--seed-from {args.seed_from}: no such bag")
            args.seed_from = str(Path(args.seed_from).resolve())  # the run's config holds it, for every node
        if args.key:
            from rswa_ros.signing import read_key

            read_key(args.key)  # a missing or open key file fails here, before any process starts
        if args.resume:
            run_dir = Path(args.resume)
            make_env(read_config(run_dir).env).close()
        else:
            over: dict = {}
            for flag, (key, _) in FLAG_KEYS.items():
                if getattr(args, flag) is not None:
                    set_dotted(over, key, getattr(args, flag))
            cfg = load_config(args.config, merge(over, overrides_from_items(args.set)))
            make_env(cfg.env).close()  # a bad env fails here, before a run directory or a process exists
            if args.robots and not cfg.env.startswith("ros:"):
                raise ConfigError(f"--robots drives ros: envs, not {cfg.env}")
            run_dir = new_run_dir(args.out or default_run_dir(cfg), cfg)
        if args.local:
            from rswa_runner import local

            return local.train(run_dir, args.checkpoint_every)
        return train_distributed(run_dir, args)
    except ValueError as e:  # ConfigError, EnvError, BagError: one line
        print(f"rswa train: {e}", file=sys.stderr)
        return 2


def train_distributed(run_dir: Path, args) -> int:
    from rswa_runner.distributed import train
    from rswa_runner.placement import connect

    robots = args.robots.split(",") if args.robots else []
    hosts = connect(args.ray)
    if args.ray is not None:  # every node sees the same paths, wherever it was started from
        run_dir = run_dir.resolve()
    try:
        return train(run_dir, len(robots) or args.actors, record=not args.no_record, robots=robots,
                     save_replay=args.save_replay, foxglove=child.rswa("foxglove") if args.foxglove else None,
                     checkpoint_every=args.checkpoint_every,
                     key_file=args.key, hosts=hosts, discovery_server=args.discovery_server,
                     actor_cpus=args.actor_cpus or ACTOR_CPUS, use_sim_time=args.use_sim_time)
    finally:
        hosts.close()
