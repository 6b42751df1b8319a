"""rswa topic list | echo | hz: what a pip user needs of `ros2 topic` (rswa_tools.topic_tools)."""

from __future__ import annotations

import sys
import time

from .flags import add_choices, flag


# The flags each action reads, with their defaults; a flag given to an action that does not read it is refused.
FLAGS = {
    "list": {"show_types": False},
    "echo": {"once": False, "truncate_length": 128, "wait": 5.0},
    "hz": {"window": 100, "count": 0, "wait": 5.0},
}


HELP = {"list": "the topics in the graph", "echo": "print a topic's messages", "hz": "measure a topic's rate"}


def add_parser(sub):
    p = sub.add_parser("topic", help="list, echo or measure the rate of topics (like ros2 topic)")
    parsers = add_choices(p, "rswa topic", "action", FLAGS, [
        flag("-t", "--show-types", action="store_true", what="with each topic's type"),
        flag("--once", action="store_true", what="print one message and exit"),
        flag("--truncate-length", type=int, what="longest array shown"),
        flag("--window", type=int, what="messages in the rate window"),
        flag("--count", type=int, what="exit after this many messages (0: run until Ctrl-C)"),
        flag("--wait", type=float, what="seconds to wait for the topic to appear"),
    ], HELP)
    for action in ("echo", "hz"):
        parsers[action].add_argument("topic", help="the topic")
    return p


def run(args) -> int:
    import rclpy

    from rswa_ros.topics import RECORDABLE, TELEMETRY_QOS
    from rswa_tools import topic_tools

    rclpy.init(args=[])
    node = rclpy.create_node("rswa_topic")
    try:
        if args.action == "list":
            for topic, types in topic_tools.list_topics(node):
                print(f"{topic} [{types}]" if args.show_types else topic)
            return 0
        try:
            cls = topic_tools.resolve_type(node, args.topic, args.wait)
        except LookupError as e:
            print(f"rswa topic {args.action}: {e}", file=sys.stderr)
            return 2
        qos = RECORDABLE.get(args.topic.strip("/"), (None, TELEMETRY_QOS))[1]
        meter = topic_tools.RateMeter(args.window) if args.action == "hz" else None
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
