"""How a run is driven, beside what it learns (the config, config.py): each option declared once,
with its default and help. `rswa train`'s flags, the learner's ROS parameters, experiment specs,
the launcher, the intake and the Trainer take their defaults and texts from here."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RunOption:
    default: object
    help: str

    def parameter(self) -> tuple[object, str]:
        """As a node's PARAMETERS entry (rswa_ros.params.declare_parameters)."""
        return self.default, self.help

    def launch_argument(self) -> tuple[str, str]:
        """As a launch file's argument (rswa_bringup.nodes): its default as text, and its help."""
        return str(self.default).lower() if isinstance(self.default, bool) else str(self.default), self.help


RUN_OPTIONS = {
    "checkpoint_every": RunOption(5000, "env steps between checkpoints (also written on shutdown)"),
    "save_replay": RunOption(False, "also checkpoint the replay buffer of a distributed run, so a resumed run "
                                    "continues with it (a --local run always does)"),
    "heartbeat_timeout": RunOption(5.0, "seconds of silence after which an actor counts as gone"),
}


def default(name: str):
    return RUN_OPTIONS[name].default


def add_option_flag(parser, name: str, **extras) -> None:
    """The option's command-line flag (argparse), with its declared default and help."""
    option, flag = RUN_OPTIONS[name], f"--{name.replace('_', '-')}"
    if isinstance(option.default, bool):  # a switch: off unless given
        parser.add_argument(flag, action="store_true", help=option.help, **extras)
    else:
        parser.add_argument(flag, type=type(option.default), default=option.default,
                            help=f"{option.help} (default {option.default})", **extras)
