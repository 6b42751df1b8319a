"""This CLI's own subcommands as child processes: the packages below the CLI are handed these to
start (the launcher its Foxglove bridge, the benches the user's train and bag commands)."""

from __future__ import annotations

import sys


def rswa(*words: str) -> list[str]:
    return [sys.executable, "-m", "rswa_tools.cli", *words]
