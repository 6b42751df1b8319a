"""`rswa replay`: a bag's messages re-published on their topics with their recorded timing.

Every message reaches a reliable subscriber that is up when the replay starts:
- each topic's publisher offers the QoS the bag recorded (as `ros2 bag play` does), so a
  transient-local topic stays latched;
- a topic's first message waits for a matched subscriber: a volatile writer gives nothing to a
  reader it does not know yet;
- and that first message must be acknowledged before the topic's timeline starts. Matching is
  asymmetric: the writer can see its reader before the reader sees the writer, and a reader only
  acknowledges what it holds, so the acknowledgement is the sign that both sides are matched;
- at the end the replay waits for every message to be acknowledged before its node goes.

Signed messages go out with the signatures they were recorded with, or re-signed for a new run by
a signer (`rswa replay --key FILE --run-id ID`).
"""

from __future__ import annotations

import time

from rclpy.duration import Duration
from rclpy.qos import ReliabilityPolicy

from rswa_ros.topics import wait_for_subscriber

from .bag import BagError, read_messages
from .bag_io import SIGNED_TOPICS, decode, message_class, qos_from_yaml


def replay(bag, rate: float = 1.0, topics: set[str] | None = None, loop: bool = False, stop=None, log=print,
           wait_for_subscribers: float = 10.0, ack_timeout: float = 30.0, signer=None) -> int:
    """Re-publish the bag's messages with their recorded spacing divided by rate; returns how many.

    wait_for_subscribers: seconds a topic's first message waits for a subscriber to match (then the
    replay says so and goes on). ack_timeout: seconds to wait for acknowledgements, of each topic's
    first message and of everything at the end. signer: re-sign the signed topics' messages."""
    import rclpy

    if rate <= 0:
        raise BagError("rate must be > 0")
    node = rclpy.create_node("rswa_replay")
    publishers: dict[str, object] = {}
    unacknowledged: list[str] = []
    sent = 0
    try:
        while True:
            start_wall, start_bag = None, None
            for m in read_messages(bag, topics):
                first = m.topic not in publishers
                if first:
                    qos = qos_from_yaml(m.qos, m.topic)
                    publishers[m.topic] = node.create_publisher(message_class(m.msgtype), m.topic, qos)
                    if not wait_for_subscriber(publishers[m.topic], wait_for_subscribers, stop):
                        log(f"{m.topic}: no subscriber after {wait_for_subscribers:g} s; replaying anyway")
                        first = False
                    first = first and qos.reliability == ReliabilityPolicy.RELIABLE
                if start_wall is None:
                    start_wall, start_bag = time.monotonic(), m.log_time_ns
                delay = (m.log_time_ns - start_bag) / 1e9 / rate - (time.monotonic() - start_wall)
                if delay > 0:
                    time.sleep(delay)
                if stop is not None and stop.is_set():
                    return sent
                if signer is not None and m.topic in SIGNED_TOPICS:
                    msg = decode(m.data, message_class(m.msgtype))
                    publishers[m.topic].publish(signer.sign(msg, m.topic))
                else:
                    publishers[m.topic].publish(m.data)  # serialised bytes go out as they were recorded
                sent += 1
                if first:
                    if not publishers[m.topic].wait_for_all_acked(Duration(seconds=ack_timeout)):
                        unacknowledged.append(m.topic)
                    start_wall, start_bag = time.monotonic(), m.log_time_ns  # the timeline resumes after the handshake
            if not loop or sent == 0:
                break
        for topic, pub in publishers.items():
            if not pub.wait_for_all_acked(Duration(seconds=ack_timeout)) and topic not in unacknowledged:
                unacknowledged.append(topic)
        log(f"replayed {sent} messages from {bag}" + (
            f"; not acknowledged within {ack_timeout:g} s on {', '.join(unacknowledged)}" if unacknowledged else ""))
        return sent
    finally:
        node.destroy_node()
