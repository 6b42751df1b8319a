"""Topic names and QoS profiles: one place, so every node and tool agrees."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

TRANSITIONS = "rswa/transitions"
POLICY = "rswa/policy"
STATS = "rswa/stats"
ACTOR_STATUS = "rswa/actor_status"
EPISODES = "rswa/episodes"
FLOW = "rswa/flow"

# Data: reliable, so nothing is dropped on the wire; the learner's flow control bounds the queue.
TRANSITIONS_QOS = QoSProfile(depth=64, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# Latched: a late subscriber gets the latest message at once.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST)
# Telemetry: standard reliable depth 10, what `ros2 topic echo` uses by default.
TELEMETRY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
