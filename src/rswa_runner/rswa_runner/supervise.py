"""Child processes, started and stopped one way for `rswa train` (its nodes) and `rswa experiment`
(its cells): they never outlive their parent, and they stop with Ctrl-C first, so each can write its
checkpoint, before they are killed."""

from __future__ import annotations

import ctypes
import signal
import subprocess
from pathlib import Path
from typing import Sequence

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """preexec_fn for subprocess.Popen (Linux): the child gets SIGKILL when its parent dies, so a
    killed launcher leaves no orphaned nodes or cells running; and it takes SIGINT and SIGTERM
    whatever its parent blocked or ignored (a Ray worker's threads block them)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: children may outlive a killed parent
        pass


def spawn(cmd: Sequence[str], log_path: Path, env: dict | None = None, own_session: bool = False,
          append: bool = False) -> subprocess.Popen:
    """Start cmd with stdout and stderr to log_path. own_session: a terminal's Ctrl-C reaches the
    parent only, which then stops its children in order (stop_in_order)."""
    with open(log_path, "a" if append else "w") as log:
        return subprocess.Popen(list(cmd), stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=own_session, preexec_fn=die_with_parent)


def stop_in_order(procs: Sequence[subprocess.Popen], timeout: float) -> None:
    """SIGINT each running process in turn and wait up to timeout s for it; then SIGKILL."""
    for proc in procs:
        if proc.poll() is not None:
            continue
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
