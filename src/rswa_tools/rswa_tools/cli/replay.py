"""rswa replay: a bag's messages re-published with their recorded timing (rswa_recorder.replay)."""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("replay", help="re-publish a bag's messages with their recorded timing")
    p.add_argument("bag")
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--topics", nargs="+")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--wait-for-subscribers", type=float, default=10.0, metavar="S",
                   help="wait up to S seconds for a subscriber on each topic before its first message (default 10)")
    p.add_argument("--ack-timeout", type=float, default=30.0, metavar="S",
                   help="wait up to S seconds for reliable subscribers to acknowledge (default 30)")
    p.add_argument("--key", metavar="FILE", help="re-sign weights, transitions and flow control with this key "
                                                 "(default: they go out with the signatures they were recorded with)")
    p.add_argument("--run-id", help="with --key: the run the re-signed messages belong to")
    return p


def run(args) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rswa_recorder.bag import BagError
    from rswa_recorder.replay import replay
    from rswa_core.signals import stop_on_signals
    from rswa_ros.topics import qualified
    from rswa_ros.signing import Signer, read_key

    if (args.key is None) != (args.run_id is None):
        print("rswa replay: --key and --run-id go together (re-signing is for a new run)", file=sys.stderr)
        return 2
    try:
        signer = Signer(read_key(args.key), args.run_id) if args.key else None
    except ValueError as e:
        print(f"rswa replay: {e}", file=sys.stderr)
        return 2
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        topics = {qualified(t) for t in args.topics} if args.topics else None
        if args.rate <= 0 or args.wait_for_subscribers < 0 or args.ack_timeout <= 0:
            raise BagError("--rate and --ack-timeout must be > 0, --wait-for-subscribers >= 0")
        replay(args.bag, args.rate, topics, args.loop, stop, wait_for_subscribers=args.wait_for_subscribers,
               ack_timeout=args.ack_timeout, signer=signer)
    except BagError as e:
        print(f"rswa replay: {e}", file=sys.stderr)
        return 2
    finally:
        rclpy.try_shutdown()
    return 0
