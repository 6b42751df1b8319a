"""`rswa foxglove`: serve the rswa telemetry topics over the Foxglove WebSocket protocol
(foxglove-sdk), so Foxglove's plot panels show a training live. Messages go out as JSON with a
JSON schema, so no ROS install is needed on the viewing side."""

from __future__ import annotations

import math
import time

from rswa_ros import topics
from rswa_ros.topics import qualified
from rswa_tools.topic_tools import message_to_dict

BRIDGED = (topics.STATS, topics.ACTOR_STATUS, topics.EPISODES)


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN; Foxglove plots a gap
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def run_bridge(host: str = "127.0.0.1", port: int = 8765, duration: float | None = None, ready=None) -> int:
    import foxglove
    import rclpy

    from rswa_msgs.msg import ActorStatus, EpisodeReturn, LearnerStats

    classes = {topics.STATS: LearnerStats, topics.ACTOR_STATUS: ActorStatus, topics.EPISODES: EpisodeReturn}
    server = foxglove.start_server(name="rswa", host=host, port=port)
    channels = {t: foxglove.Channel(qualified(t), schema={"type": "object"}, message_encoding="json") for t in BRIDGED}
    rclpy.init(args=[])
    node = rclpy.create_node("rswa_foxglove_bridge")
    for t in BRIDGED:
        node.create_subscription(classes[t], t, lambda msg, t=t: channels[t].log(_json_safe(message_to_dict(msg, 0))),
                                 topics.TELEMETRY_QOS)
    print(f"rswa foxglove: serving {', '.join(map(qualified, BRIDGED))} on ws://{host}:{server.port}", flush=True)
    if ready is not None:
        ready(server.port)
    start = time.monotonic()
    try:
        while rclpy.ok() and (duration is None or time.monotonic() - start < duration):
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        server.stop()
    return 0
