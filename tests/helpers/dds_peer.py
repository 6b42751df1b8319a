"""One side of the DDS round-trip test: `pub OUT.npz` publishes a seeded TransitionBatch until killed;
`sub OUT.npz` receives one and saves its fields. Both save what they saw, for a bitwise comparison."""

import sys
import time

import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rswa_core.data.transitions import Transitions
from rswa_ros.convert import msg_to_transitions, transitions_to_msg
from rswa_msgs.msg import TransitionBatch

QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def save(path, msg):
    t = msg_to_transitions(msg)
    np.savez(path, actor_id=msg.actor_id, sequence=msg.sequence, policy_version=msg.policy_version,
             env_id=msg.env_id, **{k: getattr(t, k) for k in Transitions.__dataclass_fields__})


def main(role, path):
    rclpy.init()
    node = rclpy.create_node(f"dds_peer_{role}")
    if role == "pub":
        rng = np.random.default_rng(7)
        n, od, ad = 300, 17, 6
        t = Transitions(obs=rng.standard_normal((n, od), np.float32),
                        action=rng.uniform(-1, 1, (n, ad)).astype(np.float32),
                        reward=rng.standard_normal(n, np.float32), next_obs=rng.standard_normal((n, od), np.float32),
                        terminated=rng.random(n) < 0.1, truncated=rng.random(n) < 0.1,
                        log_prob=rng.standard_normal(n, np.float32), episode_id=rng.integers(0, 2**63, n, np.uint64))
        t.obs[0, 0] = np.float32(np.nextafter(np.float32(1), np.float32(2)))  # a value that survives only bit-exact
        msg = transitions_to_msg(t, "actor-7", 42, 3, "HalfCheetah-v5")
        save(path, msg)
        pub = node.create_publisher(TransitionBatch, "rswa/transitions", QOS)
        pub.publish(msg)
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
    got = []
    node.create_subscription(TransitionBatch, "rswa/transitions", got.append, QOS)
    deadline = time.monotonic() + 30
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if not got:
        sys.exit("no message received in 30 s")
    save(path, got[0])
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
