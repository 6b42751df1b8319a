"""The `rswa` command line."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .core.config import ConfigError, merge, overrides_from_items, set_dotted


def _overrides(args) -> dict:
    over: dict = {}
    for flag, key in (("env", "env"), ("algo", "algo"), ("weighting", "ensemble.weighting"), ("k", "ensemble.k"),
                      ("steps", "total_env_steps"), ("seed", "seed")):
        value = getattr(args, flag, None)
        if value is not None:
            set_dotted(over, key, value)
    return merge(over, overrides_from_items(getattr(args, "set", None) or []))


def cmd_train(args) -> int:
    from .launch import train

    overrides = [f"{key}={value}" for key, value in _flat(_overrides(args))]
    if args.local:
        return _train_local(args)
    try:
        return train(args.config, overrides, Path(args.out) if args.out else None, args.actors, args.resume,
                     record=not args.no_record, seed_from=args.seed_from, save_replay=args.save_replay,
                     foxglove=args.foxglove)
    except ConfigError as e:
        print(f"rswa train: {e}", file=sys.stderr)
        return 2


def _train_local(args) -> int:
    from .core.config import load_config
    from .local_run import run_local

    try:
        if args.resume:
            summary = run_local(Path(args.resume), None, args.checkpoint_every)
        else:
            cfg = load_config(args.config, _overrides(args))
            out = Path(args.out) if args.out else Path("runs") / (
                f"{cfg.algo}-{cfg.ensemble.weighting}-{cfg.env.replace(':', '_')}-{time.strftime('%Y%m%d-%H%M%S')}")
            summary = run_local(out, cfg, args.checkpoint_every)
    except ConfigError as e:
        print(f"rswa train: {e}", file=sys.stderr)
        return 2
    print(f"rswa train --local: finished after {summary['env_steps']} env steps and {summary['update_step']} "
          f"updates; eval return {summary['eval_return']:.1f}", flush=True)
    return 0


def _spec_names() -> str:
    from .experiment import SPEC_DIR

    return ", ".join(sorted(p.stem for p in SPEC_DIR.glob("*.yaml")))


def cmd_experiment(args) -> int:
    from .experiment import run_experiment

    def log(line):
        print(line, flush=True)

    try:
        return run_experiment(args.spec, Path(args.out) if args.out else None, args.parallel, log)
    except ConfigError as e:
        print(f"rswa experiment: {e}", file=sys.stderr)
        return 2


def cmd_report(args) -> int:
    from .report import write_report

    try:
        results = write_report(Path(args.experiment_dir), Path(args.out) if args.out else None,
                               figure=not args.no_figure)
    except (ValueError, FileNotFoundError) as e:
        print(f"rswa report: {e}", file=sys.stderr)
        return 2
    print((Path(results["written"][0])).read_text())
    for path in results["written"]:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def _flat(tree: dict, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield prefix + key, json.dumps(value)


def cmd_record(args) -> int:
    from .ros.recorder_node import main as recorder_main

    ros_args = ["--ros-args", "-p", f"bag:={args.bag}", "-p", f"weights_every:={args.weights_every}"]
    if args.topics:
        ros_args += ["-p", "topics:=[" + ",".join(f"'{t.lstrip('/')}'" for t in args.topics) + "]"]
    return recorder_main(["rswa-recorder", *ros_args])


def cmd_bag(args) -> int:
    from .bag import BagError, reindex

    try:
        if args.action == "reindex":
            report = reindex(args.bag)
            print(f"rswa bag reindex: {args.bag}: {report.messages} messages in {report.files} files; "
                  + (f"repaired {'; '.join(report.truncated)}" if report.truncated else "nothing was truncated"))
            return 0
        from .ros.bag_io import bag_info

        info = bag_info(args.bag)
    except BagError as e:
        print(f"rswa bag {args.action}: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"bag:       {info['bag']} ({info['files']} files, {info['messages']} messages, {info['duration_s']} s)")
    for topic, t in sorted(info["topics"].items()):
        print(f"  {topic:<22} {t['type']:<32} {t['count']:>8}")
    print(f"env ids:   {info['env_ids']}")
    print(f"actors:    {info['actors']}")
    print(f"policies:  versions {info['policy_versions']}")
    if "episode_return" in info:
        r = info["episode_return"]
        print(f"episodes:  {info['episodes']}, return mean {r['mean']:.1f} (min {r['min']:.1f}, max {r['max']:.1f}, "
              f"last 10 {r['last10_mean']:.1f})")
    for note in info.get("truncated", []):
        print(f"truncated: {note} (the messages before it were read; `rswa bag reindex` repairs the bag)")
    return 0


def cmd_replay(args) -> int:
    import signal
    import threading

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .bag import BagError
    from .ros.bag_io import replay

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        topics = {"/" + t.lstrip("/") for t in args.topics} if args.topics else None
        replay(args.bag, args.rate, topics, args.loop, stop, wait_for_subscribers=args.wait_for_subscribers)
    except BagError as e:
        print(f"rswa replay: {e}", file=sys.stderr)
        return 2
    finally:
        rclpy.try_shutdown()
    return 0


def _ros_node(name: str):
    import rclpy

    rclpy.init(args=[])
    return rclpy, rclpy.create_node(name)


def cmd_topic(args) -> int:
    from .ros import topic_tools

    rclpy, node = _ros_node("rswa_topic")
    try:
        if args.action == "list":
            for topic, types in topic_tools.list_topics(node):
                print(f"{topic} [{types}]" if args.show_types else topic)
            return 0
        if not args.topic:
            print("rswa topic: echo and hz need a TOPIC", file=sys.stderr)
            return 2
        try:
            cls = topic_tools.resolve_type(node, args.topic, args.wait)
        except LookupError as e:
            print(f"rswa topic {args.action}: {e}", file=sys.stderr)
            return 2
        from .ros.recorder_node import RECORDABLE

        qos = RECORDABLE.get(args.topic.strip("/"), (None, 10))[1]
        meter = topic_tools.RateMeter(args.window)
        seen = []

        def on_message(msg):
            seen.append(1)
            if args.action == "echo":
                print(topic_tools.message_to_yaml(msg, args.truncate_length) + "---", flush=True)
            else:
                meter.tick()

        node.create_subscription(cls, args.topic, on_message, qos)
        last_print = time.monotonic()
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            if args.action == "echo" and args.once and seen:
                return 0
            if args.action == "hz" and time.monotonic() - last_print >= 1.0:
                last_print = time.monotonic()
                print(meter.text(), flush=True)
                if args.count and len(seen) >= args.count:
                    return 0
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def cmd_monitor(args) -> int:
    import os

    from .ros.monitor import run_monitor

    if args.domain is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    return run_monitor(int(os.environ.get("ROS_DOMAIN_ID", "0")), duration=args.duration)


def cmd_plot(args) -> int:
    from .plot import make_figure, save

    try:
        fig, groups = make_figure(args.paths)
    except (ValueError, FileNotFoundError) as e:
        print(f"rswa plot: {e}", file=sys.stderr)
        return 2
    for path in save(fig, args.output):
        print(f"wrote {path}")
    for (env, label), (grid, mean, std, n) in sorted(groups.items()):
        print(f"  {env:<24} {label:<20} {n} seed(s), final {mean[-1]:.1f} +- {std[-1]:.1f} at {int(grid[-1])} steps")
    return 0


def cmd_foxglove(args) -> int:
    from .ros.foxglove_bridge import run_bridge

    return run_bridge(args.host, args.port, args.duration)


def cmd_bench(args) -> int:
    log = (lambda *_: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.target == "learner":
        from . import bench

        return bench.main(args)
    from . import bench_ros

    if args.target == "transport":
        result = bench_ros.transport([int(b) for b in args.batch_sizes.split(",")],
                                     [int(p) for p in args.publishers.split(",")], args.seconds, log)
    elif args.target == "actor":
        result = bench_ros.actor(args.env, args.steps, log, args.repeats)
    else:
        transport = bench_ros.transport([256], [1], args.seconds, log)
        result = bench_ros.record(args.seconds, 256, log)
        result["transport_transitions_per_s"] = transport["transitions_per_s"]
        result["record_vs_transport"] = round(result["record_transitions_per_s"] /
                                              max(transport["transitions_per_s"], 1), 3)
    print(json.dumps(result), flush=True)
    return 0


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
    train.add_argument("--local", action="store_true",
                       help="one process, no DDS: the same updates and run directory (what experiments use)")
    train.add_argument("--checkpoint-every", type=int, default=5000, metavar="STEPS",
                       help="with --local: env steps between checkpoints (default 5000)")
    train.add_argument("--no-record", action="store_true", help="do not record the run to DIR/bag")
    train.add_argument("--seed-from", metavar="BAG", help="fill the replay buffer from a recorded bag first")
    train.add_argument("--save-replay", action="store_true", help="checkpoint the replay buffer too")
    train.add_argument("--foxglove", action="store_true", help="also serve the topics to Foxglove on ws://127.0.0.1:8765")

    record = sub.add_parser("record", help="record the rswa topics to a rosbag2 MCAP bag")
    record.add_argument("bag", help="bag directory to create")
    record.add_argument("--topics", nargs="+", help="topics (default: transitions, policy, stats, status, episodes)")
    record.add_argument("--weights-every", type=int, default=10, help="keep every Nth PolicyWeights")
    record.set_defaults(func=cmd_record)

    bag = sub.add_parser("bag", help="inspect or repair a bag")
    bag.add_argument("action", choices=["info", "reindex"])
    bag.add_argument("bag")
    bag.add_argument("--json", action="store_true")
    bag.set_defaults(func=cmd_bag)

    replay = sub.add_parser("replay", help="re-publish a bag's messages with their recorded timing")
    replay.add_argument("bag")
    replay.add_argument("--rate", type=float, default=1.0)
    replay.add_argument("--topics", nargs="+")
    replay.add_argument("--loop", action="store_true")
    replay.add_argument("--wait-for-subscribers", type=float, default=2.0, metavar="S",
                        help="wait up to S seconds for a subscriber on each topic before its first message")
    replay.set_defaults(func=cmd_replay)
    train.set_defaults(func=cmd_train)

    topic = sub.add_parser("topic", help="list, echo or measure the rate of topics (like ros2 topic)")
    topic.add_argument("action", choices=["list", "echo", "hz"])
    topic.add_argument("topic", nargs="?")
    topic.add_argument("-t", "--show-types", action="store_true")
    topic.add_argument("--once", action="store_true", help="echo: print one message and exit")
    topic.add_argument("--truncate-length", type=int, default=128, help="echo: longest array shown")
    topic.add_argument("--window", type=int, default=100, help="hz: messages in the rate window")
    topic.add_argument("--count", type=int, default=0, help="hz: exit after this many messages")
    topic.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the topic to appear")
    topic.set_defaults(func=cmd_topic)

    monitor = sub.add_parser("monitor", help="live dashboard of a running training")
    monitor.add_argument("--domain", type=int, help="ROS_DOMAIN_ID (default: the environment's)")
    monitor.add_argument("--duration", type=float, help="exit after this many seconds")
    monitor.set_defaults(func=cmd_monitor)

    plot = sub.add_parser("plot", help="learning curves from run directories or bags")
    plot.add_argument("paths", nargs="+", metavar="RUN_OR_BAG")
    plot.add_argument("-o", "--output", default="curves.png", help="PNG (an SVG is written beside it)")
    plot.set_defaults(func=cmd_plot)

    fox = sub.add_parser("foxglove", help="serve the rswa topics to Foxglove over its WebSocket protocol")
    fox.add_argument("--host", default="127.0.0.1")
    fox.add_argument("--port", type=int, default=8765)
    fox.add_argument("--duration", type=float, help="exit after this many seconds")
    fox.set_defaults(func=cmd_foxglove)

    experiment = sub.add_parser("experiment", help="run a grid of training runs (env x algo x weighting x seed)")
    experiment.add_argument("spec", help="experiment YAML, or a shipped spec name: " + _spec_names())
    experiment.add_argument("--out", help="experiment directory (default runs/experiments/NAME)")
    experiment.add_argument("--parallel", type=int, help="cells at a time (default: the spec's)")
    experiment.set_defaults(func=cmd_experiment)

    report = sub.add_parser("report", help="results of an experiment: Markdown table, curves, bootstrap CIs")
    report.add_argument("experiment_dir")
    report.add_argument("--out", help="output directory (default EXPERIMENT_DIR/report)")
    report.add_argument("--no-figure", action="store_true", help="skip the curves")
    report.set_defaults(func=cmd_report)

    bench = sub.add_parser("bench", help="benchmarks that print JSON")
    bench.add_argument("target", choices=["learner", "transport", "actor", "record"])
    bench.add_argument("--json", action="store_true", help="print only the JSON result line")
    bench.add_argument("--threads", type=int, default=2)
    bench.add_argument("--ks", default="2,10,100")
    bench.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    bench.add_argument("--batch-sizes", default="64,256,1024", help="transport: transitions per message")
    bench.add_argument("--publishers", default="1,3", help="transport: publisher process counts")
    bench.add_argument("--env", default="HalfCheetah-v5", help="actor: env id")
    bench.add_argument("--steps", type=int, default=5000, help="actor: env steps per measurement")
    bench.add_argument("--repeats", type=int, default=9, help="actor: interleaved measurements of each loop")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
