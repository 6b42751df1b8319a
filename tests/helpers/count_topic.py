"""Count TransitionBatch messages on rswa/transitions: `count_topic.py N TIMEOUT` prints "ready" once
subscribed, then a JSON line."""

import json
import sys
import time

import rclpy

from rswa_ros import topics
from rswa_msgs.msg import TransitionBatch

want, timeout = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("count_topic")
got = []
node.create_subscription(TransitionBatch, topics.TRANSITIONS, lambda m: got.append((time.monotonic(), m.obs[0])),
                         topics.TRANSITIONS_QOS)
print("ready", flush=True)  # subscribed: the caller may start publishing
deadline = time.monotonic() + timeout
while len(got) < want and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"count": len(got), "first_obs": [int(o) for _, o in got],
                  # From the second message: replay's timeline starts once the first is acknowledged.
                  "span_s": got[-1][0] - got[1][0] if len(got) > 1 else None}))
