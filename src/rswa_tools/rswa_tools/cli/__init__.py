"""The `rswa` command line: one module per subcommand, each with add_parser(subparsers) and run(args)."""

from __future__ import annotations

import argparse

from . import bag, bench, experiment, export, foxglove, keygen, monitor, plot, record, replay, report, topic, train

COMMANDS = (train, experiment, report, record, bag, replay, topic, monitor, plot, foxglove, bench, keygen, export)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rswa", description="RSWA ensemble-critic RL over ROS 2")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(func=command.run)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)
