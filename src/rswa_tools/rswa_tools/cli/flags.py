"""Subcommands whose choices read different flags (rswa bench TARGET, rswa topic ACTION, rswa bag
ACTION): a flag the choice does not read is refused, never silently ignored."""

from __future__ import annotations


def add_flag(parser, flags: dict[str, dict], *names: str, what: str | dict[str, str], **kwargs) -> None:
    """An argparse flag for apply_flags (default None: given or not is known), whose help names the
    choices that read it and their defaults, from flags. what: the help, or one per choice."""
    dest = names[-1].lstrip("-").replace("-", "_")
    readers = [choice for choice, reads in flags.items() if dest in reads]
    texts = what if isinstance(what, dict) else dict.fromkeys(readers, what)
    groups: dict[str, list[str]] = {}
    for choice in readers:
        default = flags[choice][dest]
        if default is None or isinstance(default, bool) or default == []:  # a switch, or no default to show
            shown = ""
        else:
            shown = f" (default {default:g})" if isinstance(default, float) else f" (default {default})"
        groups.setdefault(texts[choice] + shown, []).append(choice)
    parser.add_argument(*names, default=None, help="; ".join(f"{', '.join(choices)}: {text}"
                                                             for text, choices in groups.items()), **kwargs)


def apply_flags(args, command: str, choice: str, flags: dict[str, dict]) -> None:
    """flags: for each choice, the flags (argparse dests, given as default None) it reads, with their
    defaults. ValueError names a given flag the choice does not read; the rest get their defaults."""
    reads = flags[choice]
    for name in dict.fromkeys(n for names in flags.values() for n in names):
        if getattr(args, name) is not None and name not in reads:
            readers = [c for c, names in flags.items() if name in names]
            readers = ", ".join(readers[:-1]) + " and " + readers[-1] if len(readers) > 1 else readers[0]
            raise ValueError(f"--{name.replace('_', '-')} applies to {command} {readers} only")
    for name, default in reads.items():
        if getattr(args, name) is None:
            setattr(args, name, list(default) if isinstance(default, list) else default)
