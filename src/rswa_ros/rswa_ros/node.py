"""How an rswa node process runs, written once for the learner, actor and recorder.

A node class takes a stop Event, and has run() (returns when the event is set or its work is done)
and close() (flush, checkpoint, close files). node_main gives every node the same signal handling
and the same one-line error for a bad parameter.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from rswa_core.signals import stop_on_signals

# rclpy exports no public name for its C layer's error (a publish refused by a full history); its
# own modules reach it through this singleton.
RCLError = _rclpy.RCLError


def node_main(program: str, make_node: Callable[[threading.Event], object], args=None) -> int:
    """rclpy without its own signal handlers: SIGINT and SIGTERM set the stop event, so run() ends
    and close() still runs (a checkpoint, a closed bag). A bad parameter, config or env is one line
    on stderr and exit code 2."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    try:
        node = make_node(stop)
    except (ValueError, OSError) as e:  # ConfigError, EnvError, BagError, bad parameters; an unwritable path
        print(f"{program}: {e}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        node.run()
    except ExternalShutdownException:
        pass
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def node_seconds(node) -> Callable[[], float]:
    """A clock in seconds that follows the robot's: ROS time where the node runs on sim time
    (use_sim_time: /clock), else a steady clock, which a step of the wall clock does not move."""
    if node.get_parameter("use_sim_time").value:
        clock = node.get_clock()
        return lambda: clock.now().nanoseconds / 1e9
    return time.monotonic


def spin_until(node, stop: threading.Event) -> None:
    """Spin the node's callbacks until stop is set. The EventsExecutor: measured ~8x the
    single-threaded executor's intake of transition batches."""
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)


def publish_with_retry(publisher, msg, stop: threading.Event, timeout: float = 10.0) -> None:
    """publish() raises RCLError when a reliable writer's history is full; wait and retry, never drop."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            publisher.publish(msg)
            return
        except RCLError:
            if stop.is_set() or time.monotonic() > deadline:
                raise
            time.sleep(0.005)
