"""Publish EpisodeReturn on rswa/episodes at a fixed rate: `rate_publisher.py HZ SECONDS`."""

import sys
import time

import rclpy

from rswa_ros import topics
from rswa_msgs.msg import EpisodeReturn

hz, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("rate_publisher")
pub = node.create_publisher(EpisodeReturn, topics.EPISODES, topics.TELEMETRY_QOS)
node.create_timer(1.0 / hz, lambda: pub.publish(EpisodeReturn(actor_id="metronome", episode_return=1.0)))
end = time.monotonic() + seconds
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.01)
node.destroy_node()
rclpy.shutdown()
