"""rswa bench bag: how fast `rswa bag transitions` converts a robot's bag, and whether its memory
stays flat as the bag grows.

It writes a bag of the InvertedPendulum robot's topics as `rswa record` would: a JointState and a
command each control period, and a reset (its service events) every `episode` periods. Each size is
converted in a child process of its own, whose peak resident memory is read when it exits.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rswa_sim import config_path

CONFIG = config_path("inverted_pendulum")


def write_robot_bag(path: Path, periods: int, period: float, episode: int = 500) -> None:
    """A bag of /robot0/joint_states, /robot0/command and /robot0/reset/_service_event."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from rswa_core.acting.topic_spec import set_time_ns
    from rswa_recorder.bag import BagWriter, qos_yaml

    topics = {"/robot0/joint_states": "sensor_msgs/msg/JointState", "/robot0/command": "std_msgs/msg/Float64MultiArray",
              "/robot0/reset/_service_event": "std_srvs/srv/Trigger_Event"}
    writer = BagWriter(path)
    for topic, msgtype in topics.items():
        writer.add_topic(topic, msgtype, qos_yaml(True, False, 10))
    state = JointState(name=["slider", "hinge"])
    event = Trigger.Event()
    start = 1_000_000_000_000
    step = int(period * 1e9)
    for k in range(periods):
        at = start + k * step
        if k % episode == 0:  # the service's two events of each reset, its request and its response
            event.info.sequence_number = k // episode
            for event.info.event_type, before in ((event.info.REQUEST_RECEIVED, 1_000_000),
                                                  (event.info.RESPONSE_SENT, 500_000)):
                writer.write("/robot0/reset/_service_event", serialize_message(event), at - before)
        set_time_ns(state.header.stamp, at)
        phase = 0.05 * k
        state.position = [0.1 * math.sin(phase), 0.1 * math.cos(phase)]
        state.velocity = [0.1 * math.cos(phase), -0.1 * math.sin(phase)]
        writer.write("/robot0/joint_states", serialize_message(state), at)
        writer.write("/robot0/command", serialize_message(Float64MultiArray(data=[math.sin(phase)])), at + 2_000_000)
    writer.close()


def _convert_in_child(command: list[str], bag: Path, out: Path) -> dict:
    """The conversion in a child process: its summary, and its peak resident memory."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    done = subprocess.run([*command, str(bag), "--env",
                           f"ros:{CONFIG}", "--namespace", "robot0", "-o", str(out), "--json"],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"rswa bag transitions failed: {done.stderr.strip().splitlines()[-1:]}")
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    summary["peak_rss_mb"] = round(max(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, before) / 1024, 1)
    return summary


def main(command: list[str], periods: int) -> dict:
    """command: the user's `rswa bag transitions`, as the CLI starts it (this package sits below the CLI)."""
    from rswa_core.acting.topic_spec import load_spec

    period = load_spec(str(CONFIG)).period
    sizes = sorted({max(periods // 10, 1000), periods})
    results = []
    with tempfile.TemporaryDirectory(prefix="rswa-bench-bag-") as tmp:
        for size in sizes:
            bag = Path(tmp) / f"robot-{size}"
            started = time.perf_counter()
            write_robot_bag(bag, size, period)
            written = time.perf_counter() - started
            bag_mb = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
            summary = _convert_in_child(command, bag, Path(tmp) / f"transitions-{size}")
            results.append({"periods": size, "bag_mb": round(bag_mb, 1), "write_s": round(written, 2),
                            "periods_per_s": summary["periods_per_s"], "convert_s": summary["seconds"],
                            "transitions": summary["transitions"], "episodes": summary["episodes"],
                            "boundaries": summary["boundaries"], "peak_rss_mb": summary["peak_rss_mb"]})
            print(f"{size} periods ({bag_mb:.1f} MB): {summary['periods_per_s']} periods/s, peak RSS "
                  f"{summary['peak_rss_mb']} MB", file=sys.stderr, flush=True)
    return {"bench": "bag", "config": str(CONFIG), "sizes": results,
            "peak_rss_ratio": round(results[-1]["peak_rss_mb"] / results[0]["peak_rss_mb"], 3)}
