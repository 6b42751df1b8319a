"""Bags and ROS messages: decoding recorded transitions, `rswa bag info`, and `rswa replay`."""

from __future__ import annotations

import importlib
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from rclpy.serialization import deserialize_message

from ..bag import BagError, ReadReport, read_messages
from .convert import BatchError, msg_to_transitions
from .topics import wait_for_subscriber


def message_class(msgtype: str):
    """rswa_msgs/msg/TransitionBatch -> the class; only rswa types (a bag names its own types)."""
    package, _, name = msgtype.partition("/msg/")
    if package != "rswa_msgs" or not name.isidentifier():
        raise BagError(f"topic type {msgtype!r} is not an rswa type")
    try:
        return getattr(importlib.import_module("rswa_msgs.msg"), name)
    except AttributeError:
        raise BagError(f"rswa_msgs has no message {name} (bag from a newer rswa?)") from None


@dataclass
class LoadReport:
    batches: int = 0
    transitions: int = 0
    skipped: Counter = field(default_factory=Counter)
    read: ReadReport = field(default_factory=ReadReport)


def transitions_from_bag(bag, env_id: str, obs_dim: int, action_dim: int, report: LoadReport,
                         topic: str = "/rswa/transitions"):
    """Yield (msg, Transitions) for every batch of the bag that fits env_id and the dims; count the rest."""
    for m in read_messages(bag, {topic}, report.read):
        cls = message_class(m.msgtype)
        try:
            msg = deserialize_message(m.data, cls)
            t = msg_to_transitions(msg, obs_dim, action_dim, env_id)
        except BatchError as e:
            report.skipped[e.reason] += 1
            continue
        except Exception as e:  # bytes that are not a valid CDR TransitionBatch
            report.skipped[f"undecodable ({type(e).__name__})"] += 1
            continue
        report.batches += 1
        report.transitions += len(t)
        yield msg, t


def bag_info(bag) -> dict:
    read = ReadReport()
    topics: dict[str, dict] = {}
    envs, actors, versions, returns = Counter(), Counter(), [], []
    first = last = None
    for m in read_messages(bag, report=read):
        entry = topics.setdefault(m.topic, {"type": m.msgtype, "count": 0})
        entry["count"] += 1
        first = m.log_time_ns if first is None else min(first, m.log_time_ns)
        last = m.log_time_ns if last is None else max(last, m.log_time_ns)
        if m.msgtype.endswith("/TransitionBatch"):
            msg = deserialize_message(m.data, message_class(m.msgtype))
            envs[msg.env_id] += msg.num_steps
            actors[msg.actor_id] += msg.num_steps
            versions.append(msg.policy_version)
        elif m.msgtype.endswith("/EpisodeReturn"):
            msg = deserialize_message(m.data, message_class(m.msgtype))
            if not msg.evaluation:
                returns.append(msg.episode_return)
    if not topics:
        raise BagError(f"{bag}: no readable messages" + (f" ({'; '.join(read.truncated)})" if read.truncated else ""))
    info = {"bag": str(bag), "files": read.files, "duration_s": round((last - first) / 1e9, 3),
            "messages": read.messages, "topics": topics, "env_ids": dict(envs), "actors": dict(actors),
            "policy_versions": [min(versions), max(versions)] if versions else None,
            "episodes": len(returns)}
    if returns:
        info["episode_return"] = {"mean": float(np.mean(returns)), "min": float(np.min(returns)),
                                  "max": float(np.max(returns)), "last10_mean": float(np.mean(returns[-10:]))}
    if read.truncated:
        info["truncated"] = read.truncated
    return info


def replay(bag, rate: float = 1.0, topics: set[str] | None = None, loop: bool = False, stop=None, log=print,
           wait_for_subscribers: float = 2.0) -> int:
    """Re-publish the bag's messages on their topics with their recorded spacing divided by rate.

    A new topic's first message waits up to wait_for_subscribers seconds for a subscriber to match:
    DDS drops what a volatile writer sends before matching, so a fixed pause lost messages."""
    import rclpy
    from rclpy.duration import Duration

    from .recorder_node import RECORDABLE

    if rate <= 0:
        raise BagError("rate must be > 0")
    node = rclpy.create_node("rswa_replay")
    publishers: dict[str, object] = {}
    sent = 0
    try:
        while True:
            start_wall, start_bag = None, None
            for m in read_messages(bag, topics):
                if m.topic not in publishers:
                    cls = message_class(m.msgtype)
                    qos = RECORDABLE.get(m.topic.lstrip("/"), (None, 10))[1]
                    publishers[m.topic] = node.create_publisher(cls, m.topic, qos)
                    if not wait_for_subscriber(publishers[m.topic], wait_for_subscribers, stop):
                        log(f"{m.topic}: no subscriber after {wait_for_subscribers:g} s; replaying anyway")
                    start_wall = None  # the timeline starts after the wait
                if start_wall is None:
                    start_wall, start_bag = time.monotonic(), m.log_time_ns
                delay = (m.log_time_ns - start_bag) / 1e9 / rate - (time.monotonic() - start_wall)
                if delay > 0:
                    time.sleep(delay)
                if stop is not None and stop.is_set():
                    return sent
                publishers[m.topic].publish(m.data)  # serialised bytes go out as they were recorded
                sent += 1
            if not loop or sent == 0:
                break
        for pub in publishers.values():  # reliable subscribers get the last messages before the node goes
            pub.wait_for_all_acked(Duration(seconds=5))
        log(f"replayed {sent} messages from {bag}")
        return sent
    finally:
        node.destroy_node()
