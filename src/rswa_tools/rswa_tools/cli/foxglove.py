"""rswa foxglove: the rswa topics served to Foxglove over its WebSocket protocol."""

from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("foxglove", help="serve the rswa topics to Foxglove over its WebSocket protocol")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--duration", type=float, help="exit after this many seconds")
    return p


def run(args) -> int:
    from rswa_tools.foxglove_bridge import run_bridge

    return run_bridge(args.host, args.port, args.duration)
