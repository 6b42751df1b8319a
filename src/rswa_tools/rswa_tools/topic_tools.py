"""`rswa topic list | echo | hz`: the part of ros2cli a pip user needs for the rswa topics."""

from __future__ import annotations

import array
import math
import statistics
import time

import yaml

from rswa_ros import topics


def message_to_dict(msg, truncate: int = 128):
    """A ROS message as plain data, the way `ros2 topic echo` shows it (arrays cut to `truncate`; 0: never)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: message_to_dict(getattr(msg, name), truncate) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (array.array, list, tuple)) or type(msg).__module__ == "numpy":
        values = list(msg)
        shown = [message_to_dict(v, truncate) for v in values[:truncate or None]]
        return shown + ["..."] if truncate and len(values) > truncate else shown
    if isinstance(msg, float) and math.isnan(msg):
        return float("nan")
    return msg


def message_to_yaml(msg, truncate: int = 128) -> str:
    return yaml.safe_dump(message_to_dict(msg, truncate), sort_keys=False, default_flow_style=None, width=120)


def resolve_type(node, topic: str, wait: float = 3.0):
    """The message class of a topic, from the ROS graph (waits up to `wait` s for discovery)."""
    name = topics.qualified(topic)
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        for t, types in node.get_topic_names_and_types():
            if t == name and types:
                cls = topics.type_class(types[0])
                if cls is None:
                    raise LookupError(f"topic {name}'s type {types[0]} is not installed here")
                return cls
        time.sleep(0.1)
    raise LookupError(f"topic {name} not found on ROS_DOMAIN_ID (nothing publishes it)")


def list_topics(node, wait: float = 2.0) -> list[tuple[str, str]]:
    time.sleep(wait)  # discovery
    return sorted((t, ", ".join(types)) for t, types in node.get_topic_names_and_types())


class RateMeter:
    """What `ros2 topic hz` prints: mean rate over a window of inter-arrival times."""

    def __init__(self, window: int = 100):
        self.times: list[float] = []
        self.window = window

    def tick(self, now: float | None = None) -> None:
        self.times.append(time.monotonic() if now is None else now)
        del self.times[:-(self.window + 1)]

    def summary(self) -> dict | None:
        if len(self.times) < 2:
            return None
        gaps = [b - a for a, b in zip(self.times[:-1], self.times[1:])]
        mean = statistics.fmean(gaps)
        return {"rate": 1.0 / mean if mean > 0 else math.inf, "min": min(gaps), "max": max(gaps),
                "std_dev": statistics.pstdev(gaps), "window": len(gaps)}

    def text(self) -> str:
        s = self.summary()
        if s is None:
            return "no new messages"
        return (f"average rate: {s['rate']:.3f}\n\tmin: {s['min']:.3f}s max: {s['max']:.3f}s "
                f"std dev: {s['std_dev']:.5f}s window: {s['window']}")
