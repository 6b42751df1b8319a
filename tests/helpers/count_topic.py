"""Count TransitionBatch messages on rswa/transitions: `count_topic.py N TIMEOUT [KEY_FILE RUN_ID]`
prints "ready" once subscribed, then a JSON line. With a key, each batch is also checked as the
learner checks it, and the refusals are counted by reason."""

import json
import sys
import time

import rclpy

from rswa_ros import topics
from rswa_msgs.msg import TransitionBatch
from rswa_ros.signing import trust_from_params

want, timeout = int(sys.argv[1]), float(sys.argv[2])
_, verifier = trust_from_params(*(sys.argv[3:5] if len(sys.argv) > 3 else ("", "")))
rclpy.init()
node = rclpy.create_node("count_topic")
got = []


def on_batch(msg):
    verifier.check(msg, topics.TRANSITIONS)
    got.append((time.monotonic(), msg.obs[0]))


node.create_subscription(TransitionBatch, topics.TRANSITIONS, on_batch, topics.TRANSITIONS_QOS)
print("ready", flush=True)  # subscribed: the caller may start publishing
deadline = time.monotonic() + timeout
while len(got) < want and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"count": len(got), "first_obs": [int(o) for _, o in got], "refused": dict(verifier.refused),
                  # From the second message: replay's timeline starts once the first is acknowledged.
                  "span_s": got[-1][0] - got[1][0] if len(got) > 1 else None}), flush=True)
node.destroy_node()
rclpy.shutdown()
