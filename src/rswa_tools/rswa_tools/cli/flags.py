"""Subcommands whose choices read different flags (rswa bench TARGET, rswa topic ACTION, rswa bag
ACTION): a flag the choice does not read is refused, never silently ignored."""

from __future__ import annotations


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
