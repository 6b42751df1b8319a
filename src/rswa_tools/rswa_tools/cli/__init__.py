"""The `rswa` command line: one module per subcommand, each with add_parser(subparsers) and run(args)."""

from __future__ import annotations

import sys

from . import bag, bench, experiment, export, foxglove, keygen, monitor, plot, record, replay, report, topic, train
from .flags import Parser, error_line

COMMANDS = (train, experiment, report, record, bag, replay, topic, monitor, plot, foxglove, bench, keygen, export)


def build_parser() -> Parser:
    parser = Parser(prog="rswa", description="RSWA ensemble-critic RL over ROS 2")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(func=command.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
    except SystemExit as e:  # argparse's one line, or its --help, went out
        return e.code
    if extra:
        choices = getattr(args, "choices", None)
        if choices is not None:  # a flag of another choice of a command such as rswa bench: refused by name
            print(choices.refusal(getattr(args, choices.dest), extra), file=sys.stderr)
        else:
            print(error_line(f"rswa {args.command}", f"unrecognized arguments: {' '.join(extra)}"), file=sys.stderr)
        return 2
    return args.func(args)
