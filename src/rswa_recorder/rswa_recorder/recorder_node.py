"""The recorder node: raw (still serialised) messages of the rswa topics, and of any other topic
with an installed message type (a robot's joint states and commands, a service's events), into a
rosbag2 MCAP bag.

    ros2 run rswa_recorder recorder --ros-args -p bag:=runs/demo/bag
    rswa record runs/demo/bag
    rswa record robot.bag --topics /robot0/joint_states /robot0/command /robot0/reset/_service_event

A topic that is not rswa's is recorded once it appears in the graph, with the type and QoS its
publishers offer (as `ros2 bag record` does), so the recorder may start before the robot.

Messages are written exactly as received (`raw=True`: nothing is re-encoded). A writer thread takes
them from a bounded queue, so a slow disk makes the recorder drop (counted, logged), never the
learner wait: the recorder is its own process with its own subscriptions.
"""

from __future__ import annotations

import queue
import sys
import threading

from rclpy.node import Node
from rclpy.qos import QoSProfile

from rswa_ros import topics
from rswa_ros.topics import RECORDABLE
from rswa_ros.node import node_main, spin_until
from rswa_ros.params import Param, declare_parameters

from .bag import BagWriter
from .bag_io import qos_to_yaml

DEFAULT_TOPICS = [topics.TRANSITIONS, topics.POLICY, topics.STATS, topics.ACTOR_STATUS, topics.EPISODES]

PARAMETERS = {
    "bag": ("", "bag directory to create (must not exist or be empty)"),
    "topics": (DEFAULT_TOPICS, f"topics to record: rswa's ({', '.join(sorted(RECORDABLE))}) or any other"),
    "weights_every": Param(10, "record every Nth PolicyWeights message (the first always)", range=(1, 10**9)),
    "compression": Param("zstd", "chunk compression", choices=("zstd", "lz4", "none")),
    "split_megabytes": Param(0, "start a new .mcap file after this many MB (0: never)", range=(0, 10**7)),
    "split_seconds": Param(0.0, "start a new .mcap file after this many seconds (0: never)", range=(0.0, 1e9)),
    "queue_megabytes": Param(256, "bytes held for the writer before the recorder drops", range=(1, 10**6)),
}


def offered_qos(infos) -> QoSProfile:
    """A reader every publisher matches, and that gets their history: reliable and transient local
    where all of them offer it."""
    return topics.reader_qos(infos, depth=1000)


class RecorderNode(Node):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_recorder")
        self.stop = stop
        p = declare_parameters(self, PARAMETERS)
        self.clock = self.get_clock()  # a message's log time: ROS time, the robot's /clock on use_sim_time
        if not p["bag"]:
            raise ValueError("parameter bag (the bag directory) is required")
        if p["weights_every"] < 1:
            raise ValueError("weights_every must be >= 1")
        self.writer = BagWriter(p["bag"], p["compression"], split_bytes=p["split_megabytes"] * 2**20,
                                split_seconds=p["split_seconds"])
        self.queue: queue.Queue = queue.Queue()
        self.queued_bytes, self.limit = 0, p["queue_megabytes"] * 2**20
        self.dropped = 0
        self.weights_seen, self.weights_every = 0, p["weights_every"]
        self.lock = threading.Lock()
        self.waiting = [self.resolve_topic_name(t) for t in p["topics"] if t not in RECORDABLE]
        for topic in (t for t in p["topics"] if t in RECORDABLE):
            cls, qos = RECORDABLE[topic]
            self.writer.add_topic(topics.qualified(topic), topics.type_name(cls), qos_to_yaml(qos))
            self.create_subscription(cls, topic, lambda data, t=topics.qualified(topic): self.on_message(t, data), qos,
                                     raw=True)
        self.thread = threading.Thread(target=self._write_loop, name="rswa-bag-writer", daemon=True)
        self.thread.start()
        self.get_logger().info(f"recording {', '.join(p['topics'])} to {self.writer.dir}")
        if self.waiting:
            self.get_logger().info(f"waiting for {', '.join(self.waiting)} to appear")
            self.discovery = self.create_timer(0.1, self.discover)

    def discover(self) -> None:
        """Subscribe to each awaited topic once a publisher offers it, with its type and QoS."""
        types = dict(self.get_topic_names_and_types())
        for name in [n for n in self.waiting if n in types]:
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue
            self.waiting.remove(name)
            msgtype = types[name][0]
            cls = topics.type_class(msgtype)
            if cls is None:
                self.get_logger().error(f"cannot record {name}: its type {msgtype} is not installed here")
                continue
            qos = offered_qos(infos)
            self.writer.add_topic(name, msgtype, qos_to_yaml(qos))
            self.create_subscription(cls, name, lambda data, t=name: self.on_message(t, data), qos, raw=True)
            self.get_logger().info(f"recording {name} ({msgtype})")
        if not self.waiting:
            self.discovery.cancel()

    def on_message(self, topic: str, data: bytes) -> None:
        if topic == topics.qualified(topics.POLICY):
            self.weights_seen += 1
            if (self.weights_seen - 1) % self.weights_every:
                return
        with self.lock:
            if self.queued_bytes + len(data) > self.limit:
                self.dropped += 1
                self.get_logger().warning(f"disk too slow: dropped {self.dropped} messages so far",
                                          throttle_duration_sec=5.0)
                return
            self.queued_bytes += len(data)
        self.queue.put((topic, data, self.clock.now().nanoseconds))  # ROS time: sim time on use_sim_time

    def _write_loop(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                return
            topic, data, stamp = item
            self.writer.write(topic, data, stamp)
            with self.lock:
                self.queued_bytes -= len(data)

    def run(self) -> None:
        print("rswa-recorder: ready", flush=True)
        spin_until(self, self.stop)

    def close(self) -> None:
        self.queue.put(None)
        self.thread.join()
        self.writer.close()
        counts = {t.name: t.count for t in self.writer.topics.values()}
        self.get_logger().info(f"bag closed: {counts}; dropped {self.dropped}")


def main(args=None) -> int:
    return node_main("rswa-recorder", RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
