"""How every rswa process stops: SIGINT and SIGTERM set one event, and the process finishes its step
(an update, a batch, a checkpoint) before it ends, where a KeyboardInterrupt would land anywhere."""

from __future__ import annotations

import signal
import threading


def stop_on_signals() -> threading.Event:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
