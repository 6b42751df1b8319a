"""rswa monitor: a live dashboard of a running training (rswa_tools.monitor)."""

from __future__ import annotations

import os


def add_parser(sub):
    p = sub.add_parser("monitor", help="live dashboard of a running training")
    p.add_argument("--domain", type=int, help="ROS_DOMAIN_ID (default: the environment's)")
    p.add_argument("--duration", type=float, help="exit after this many seconds")
    return p


def run(args) -> int:
    from rswa_tools.monitor import run_monitor

    if args.domain is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    return run_monitor(int(os.environ.get("ROS_DOMAIN_ID", "0")), duration=args.duration)
