"""The CLI's parsers. Every error is one line. A command whose choices read different flags (rswa
bench TARGET, rswa topic ACTION, rswa bag ACTION) has one subparser per choice, holding only the flags
that choice reads, with its own defaults: another flag is refused in a line that names the choices
that read it, never silently ignored."""

from __future__ import annotations

import argparse
from dataclasses import dataclass


def error_line(prog: str, message: str) -> str:
    """A CLI error in one line, naming the (sub)command and where its help is."""
    return f"{prog}: {message} (see {prog} --help)"


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line (error_line)."""

    def error(self, message: str):
        self.exit(2, error_line(self.prog, message) + "\n")


@dataclass(frozen=True)
class Flag:
    names: tuple[str, ...]
    what: str | dict[str, str]  # the help, or one per choice that reads it
    kwargs: dict

    @property
    def dest(self) -> str:
        return self.names[-1].lstrip("-").replace("-", "_")


def flag(*names: str, what: str | dict[str, str], **kwargs) -> Flag:
    return Flag(names, what, kwargs)


@dataclass(frozen=True)
class Choices:
    """What a command's parser keeps to refuse a flag: its choices' flags and their specs."""
    command: str  # "rswa bench"
    dest: str  # the choice's argparse dest
    flags: dict[str, dict]  # choice -> {flag dest: default}
    specs: tuple[Flag, ...]

    def refusal(self, choice: str, extra: list[str]) -> str:
        """The line for arguments `choice` does not take: the first flag that others read, by name."""
        dests = {name: f.dest for f in self.specs for name in f.names}
        for arg in extra:
            dest = dests.get(arg.split("=", 1)[0])
            if dest is not None:
                readers = [c for c, reads in self.flags.items() if dest in reads]
                readers = ", ".join(readers[:-1]) + " and " + readers[-1] if len(readers) > 1 else readers[0]
                return f"{self.command} {choice}: --{dest.replace('_', '-')} applies to {self.command} {readers} only"
        return error_line(f"{self.command} {choice}", f"unrecognized arguments: {' '.join(extra)}")


def add_choices(parser: argparse.ArgumentParser, command: str, dest: str, flags: dict[str, dict], specs: list[Flag],
                helps: dict[str, str], parents: tuple[argparse.ArgumentParser, ...] = ()) -> dict:
    """A subparser per choice of flags (choice -> {flag dest: default}), each with the flags it reads
    (their specs), its defaults shown in their help; parents: arguments every choice takes. Returns
    the subparsers, by choice."""
    by_dest = {f.dest: f for f in specs}
    sub = parser.add_subparsers(dest=dest, required=True, metavar=dest.upper())
    parsers = {}
    for choice, reads in flags.items():
        p = parsers[choice] = sub.add_parser(choice, help=helps[choice], parents=list(parents))
        for name, default in reads.items():
            f = by_dest[name]
            what = f.what[choice] if isinstance(f.what, dict) else f.what
            if default is None or isinstance(default, bool) or default == []:  # a switch, or no default to show
                shown = ""
            else:
                shown = f" (default {default:g})" if isinstance(default, float) else f" (default {default})"
            p.add_argument(*f.names, default=list(default) if isinstance(default, list) else default,
                           help=what + shown, **f.kwargs)
    parser.set_defaults(choices=Choices(command, dest, flags, tuple(specs)))
    return parsers
