"""Topic names and QoS profiles: one place, so every node and tool agrees."""

import importlib
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rswa_msgs.msg import ActorStatus, EpisodeReturn, FlowControl, LearnerStats, PolicyWeights, TransitionBatch

def type_name(cls) -> str:
    """A message class -> its ROS type name, pkg/msg/Name."""
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def type_class(name: str):
    """A ROS type name, pkg/msg/Name (or pkg/srv/Name_Event) -> its class; None when not installed here."""
    package, kind, short = (name.split("/") + ["", ""])[:3]
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), short)
    except (ImportError, AttributeError, ValueError):
        return None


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


RECORDABLE = {  # topic: (type, QoS), what the recorder, replay and the topic tools agree on
    TRANSITIONS: (TransitionBatch, TRANSITIONS_QOS),
    POLICY: (PolicyWeights, LATCHED_QOS),
    STATS: (LearnerStats, TELEMETRY_QOS),
    ACTOR_STATUS: (ActorStatus, TELEMETRY_QOS),
    EPISODES: (EpisodeReturn, TELEMETRY_QOS),
    FLOW: (FlowControl, LATCHED_QOS),
}

SIGNED = (TRANSITIONS, POLICY, FLOW, ACTOR_STATUS)  # what a node with a key signs and checks (rswa_ros.signing)


RELIABILITIES = ("auto", "reliable", "best_effort")  # how a reader of another node's topic reads it


def all_latched(publishers) -> bool:
    """Whether every publisher of a topic (get_publishers_info_by_topic) offers transient local: a
    reader that asks for it then gets their history and still matches them all."""
    return all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)


def reader_qos(publishers, depth: int, reliability: str = "auto", history: bool = True) -> QoSProfile:
    """A reader of a topic other nodes publish (a robot's driver, a sensor), from what its
    publishers offer (get_publishers_info_by_topic): best effort where any offers only that (a
    sensor driver's SensorDataQoS), reliable otherwise; with history, transient local where all are
    latched (a controller takes none: an old state would look fresh on arrival). reliability: auto,
    or reliable or best_effort to override what they offer."""
    if reliability not in RELIABILITIES:
        raise ValueError(f"reliability must be one of {', '.join(RELIABILITIES)}, not {reliability!r}")
    qos = QoSProfile(depth=depth)
    offered_best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers)
    if reliability == "best_effort" or (reliability == "auto" and offered_best_effort):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if history and publishers and all_latched(publishers):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def qos_text(qos) -> str:
    return f"{qos.reliability.name.lower()}, {qos.durability.name.lower()}"


def unmatched_publisher(publishers, reader: QoSProfile):
    """The first publisher that cannot match this reader (a reliable reader of a best-effort
    publisher, a transient-local reader of a volatile one), else None."""
    for p in publishers:
        offered = p.qos_profile
        if (reader.reliability == ReliabilityPolicy.RELIABLE and offered.reliability == ReliabilityPolicy.BEST_EFFORT) \
                or (reader.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and offered.durability == DurabilityPolicy.VOLATILE):
            return p
    return None


def mismatch_text(topic: str, publisher, reader: QoSProfile) -> str:
    """The one line that names both profiles."""
    return (f"{topic}: its publisher {publisher.node_name} offers {qos_text(publisher.qos_profile)}, and this "
            f"reader asks {qos_text(reader)}: they cannot match")


def qualified(topic: str) -> str:
    """The fully qualified name, as a bag, `ros2 topic` and Foxglove show it: rswa/stats -> /rswa/stats."""
    return "/" + topic.lstrip("/")


def first_unmatched(endpoints, timeout: float, stopped=lambda: False) -> str | None:
    """Wait until every endpoint (name, match count function) has matched: DDS gives a volatile
    reader nothing sent before it matched. The first name still unmatched after timeout seconds or
    once stopped() is true, else None."""
    deadline = time.monotonic() + timeout
    while True:
        unmatched = [name for name, count in endpoints if count() == 0]
        if not unmatched:
            return None
        if time.monotonic() > deadline or stopped():
            return unmatched[0]
        time.sleep(0.01)


def wait_for_subscriber(publisher, timeout: float, stop=None) -> bool:
    """Wait until the publisher has matched a subscriber. False after timeout seconds, or when stop
    (an Event) is set."""
    stopped = stop.is_set if stop is not None else (lambda: False)
    return first_unmatched([(publisher.topic_name, publisher.get_subscription_count)], timeout, stopped) is None
