"""rswa topic list | echo | hz: what a pip user needs of `ros2 topic` (rswa_tools.topic_tools)."""

from __future__ import annotations

import sys
import time


def add_parser(sub):
    p = sub.add_parser("topic", help="list, echo or measure the rate of topics (like ros2 topic)")
    p.add_argument("action", choices=["list", "echo", "hz"])
    p.add_argument("topic", nargs="?")
    p.add_argument("-t", "--show-types", action="store_true")
    p.add_argument("--once", action="store_true", help="echo: print one message and exit")
    p.add_argument("--truncate-length", type=int, default=128, help="echo: longest array shown")
    p.add_argument("--window", type=int, default=100, help="hz: messages in the rate window")
    p.add_argument("--count", type=int, default=0, help="hz: exit after this many messages")
    p.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the topic to appear")
    return p


def run(args) -> int:
    import rclpy

    from rswa_ros.topics import RECORDABLE, TELEMETRY_QOS
    from rswa_tools import topic_tools

    if args.action != "list" and not args.topic:
        print("rswa topic: echo and hz need a TOPIC", file=sys.stderr)
        return 2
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
