"""The Gymnasium API over a robot's ROS 2 topics: the env of an actor whose env id is ros:CONFIG.yaml
(rswa_core.acting.topic_spec says what the config holds).

step(action) publishes the action, then waits for an observation on every observation topic received
after it (and for the reward/termination topics, where the config names topics), within `timeout`.
An observation later than `period`, in the robot's time (sim time where the node runs on use_sim_time),
counts as a missed deadline (info["late_s"] says by how much; the actor logs the count). Anything
that makes the step impossible, a robot gone quiet, a JointState without a named joint, an array of
the wrong length, a NaN, raises RobotUnavailable naming the topic and field: the actor takes no step
from it and waits for the robot.

A robot node that restarts starts a new life: a new writer (a new publisher GID) on its state
topics. A step that would join two lives raises RobotRestarted instead: its transition's next_obs
would come from another life than its obs. The episode ends at the old life's last step (the actor
ends it there, with no step) and the next reset starts in the new life. A new life that shows up
during a reset repeats the reset, so that its first (latched) state is not taken for the reset's.
One writer per state topic is assumed: two live publishers on one would end every episode.

The reset's state is the newest observation at the reset's response, of those received after the
request. Where the robot says when it took the request (its reset service's introspection events,
`<reset>/_service_event`) and stamps its states (a header), a state it stamped before that is not
the reset's: a tick published just before the reset can still be in flight when the reset is
called, and arrive after it (even after the response). The reset then waits for the first state
stamped after the request. `rswa bag transitions` applies the same rule to a bag.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import NamedTuple

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float32MultiArray, Float64, Float64MultiArray
from std_srvs.srv import Empty, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from rswa_core.acting.envs import make_env
from rswa_core.errors import EnvError
from rswa_core.acting.topic_spec import (ActionSink, TopicEnvSpec, TopicTask, after_reset, load_spec,
                                         observation_vector, robot_topic, stamp_ns, time_ns)
from rswa_ros.node import node_seconds
from rswa_ros.topics import first_unmatched, reader_qos

MESSAGE_TYPES = {"sensor_msgs/msg/JointState": JointState, "std_msgs/msg/Float32MultiArray": Float32MultiArray,
                 "std_msgs/msg/Float64MultiArray": Float64MultiArray,
                 "trajectory_msgs/msg/JointTrajectory": JointTrajectory}
SERVICE_TYPES = {"std_srvs/srv/Trigger": Trigger, "std_srvs/srv/Empty": Empty}


class RobotUnavailable(EnvError):
    """No usable observation from the robot; the message names the topic and the field."""


def make_actor_env(env_id: str, seed: int, robot_namespace: str = ""):
    """The actor's env: a topic env for ros: ids (its topics under robot_namespace), else make_env's."""
    if not env_id.startswith("ros:"):
        if robot_namespace:
            raise EnvError(f"robot_namespace {robot_namespace!r} applies to ros: envs only, not {env_id}")
        return make_env(env_id, seed)
    return TopicEnv(load_spec(env_id[4:]), robot_namespace)


def action_message(sink: ActionSink, action, period: float):
    """The action as the config's message: the array as it is, or one trajectory point of positions
    for the named joints, due one control period from now."""
    values = np.asarray(action, np.float64).tolist()
    if sink.type.endswith("JointTrajectory"):
        point = JointTrajectoryPoint(positions=values)
        point.time_from_start.sec, point.time_from_start.nanosec = int(period), int(period % 1 * 1e9)
        return JointTrajectory(joint_names=list(sink.joints), points=[point])
    return Float64MultiArray(data=values)


class RobotRestarted(RobotUnavailable):
    """The robot started a new life (a new writer) during the episode."""


class _Message(NamedTuple):
    count: int  # its number on the topic, from 1
    value: object
    error: str
    stamp: int | None


class _Latest:
    """The newest message of one topic: how many came, its value or why it is unusable, the robot's
    stamp of it (None: unstamped), and its writer's life: bumped when a message comes from another
    writer (publisher GID) than the last. The recent ones stay in `history`: the reset picks its
    state there, as of its response, however late the request's event comes."""

    def __init__(self):
        self.count, self.value, self.error, self.stamp = 0, None, "", None
        self.life, self.writer = 0, None
        self.history: deque[_Message] = deque(maxlen=256)

    def add(self, value, error: str, writer: bytes | None, stamp: int | None = None) -> None:
        if writer is not None:  # None: an rmw that does not say
            if self.writer is not None and writer != self.writer:
                self.life += 1
            self.writer = writer
        self.count, self.value, self.error, self.stamp = self.count + 1, value, error, stamp
        self.history.append(_Message(self.count, value, error, stamp))


class TopicEnv:
    def __init__(self, spec: TopicEnvSpec, namespace: str = "", context=None):
        self.spec, self.context = spec, context
        self.observation_space, self.action_space = spec.spaces()
        self.node = rclpy.create_node("rswa_topic_env", context=context)
        self.seconds = node_seconds(self.node)  # the deadline's clock: the robot's (/clock on use_sim_time)

        def under(name: str) -> str:  # the robot's namespace, then absolute as in messages and logs
            return self.node.resolve_topic_name(robot_topic(name, namespace))

        term = spec.terminated
        self.observation_topics = [under(source.topic) for source in spec.observation]
        self.reward_topic = under(spec.reward.topic) if spec.reward.topic else ""
        self.terminated_topic = under(term.topic) if term is not None and term.topic else ""
        self.task = TopicTask(spec)
        self.changed = threading.Condition()
        self.latest: dict[str, _Latest] = {}
        self.subscriptions = {}
        self._unopened: list[tuple[str, type, object]] = []  # (topic, type, parse): opened by connect()
        for source, topic in zip(spec.observation, self.observation_topics):
            self._subscribe(topic, MESSAGE_TYPES[source.type], lambda msg, s=source: observation_vector(msg, s))
        if self.reward_topic:
            self._subscribe(self.reward_topic, Float64, lambda msg: float(msg.data))
        if self.terminated_topic:
            self._subscribe(self.terminated_topic, Bool, lambda msg: bool(msg.data))
        self.action_pub = self.node.create_publisher(MESSAGE_TYPES[spec.action.type], under(spec.action.topic), 10)
        self.reset_client = (self.node.create_client(SERVICE_TYPES[spec.reset_type], under(spec.reset_service))
                             if spec.reset_service else None)
        self.requests = _Latest()  # the reset service's requests as the robot took them: stamp, its time
        self._request_events = None  # the subscription to them, once the robot is seen to publish them
        self._warned_no_request_event = False
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._spinning = True
        self._spinner = threading.Thread(target=self._spin, name="rswa-topic-env", daemon=True)
        self._spinner.start()
        self.obs = None
        self.episode_steps, self.episode_lives = 0, {}
        self.steps, self.missed_deadlines, self.worst_late = 0, 0, 0.0
        self._reported_misses = 0
        if self.reset_client is None:
            self.node.get_logger().warning(f"ros:{spec.path} names no reset service: episodes continue where the "
                                           "last one ended")

    def _subscribe(self, name: str, msg_type, parse) -> None:
        self.latest.setdefault(name, _Latest())
        self._unopened.append((name, msg_type, parse))

    def connect(self) -> None:
        """Opens the readers once the robot's publishers are in the graph; the first reset calls it.
        A reader takes the QoS its publishers offer (rswa_ros.topics.reader_qos): best effort from a
        best-effort driver, and the latched history where every publisher offers one (as rosbag2
        does): DDS matches each direction on its own, and a state a lockstep robot sent before its
        writer had matched this reader is then still delivered. The history is awaited here, so that
        it is not taken for the reset's state."""
        unmatched = first_unmatched(
            [(f"publisher on {name}", lambda name=name: len(self.node.get_publishers_info_by_topic(name)))
             for name, _, _ in self._unopened], self.spec.timeout, lambda: not rclpy.ok(context=self.context))
        if unmatched is not None:
            raise RobotUnavailable(f"no {unmatched} within {self.spec.timeout:g} s (is the robot running?)")
        counts, latched = self._counts(), []
        for name, msg_type, parse in self._unopened:
            qos = reader_qos(self.node.get_publishers_info_by_topic(name), depth=10)
            if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                latched.append(name)
            self.subscriptions[name] = self.node.create_subscription(msg_type, name, self._receiver(name, parse), qos)
        self._unopened = []
        self._watch_requests()
        if latched:
            self._await_history(counts, latched)

    def _watch_requests(self) -> None:
        """Subscribes to the reset service's events, where the robot publishes them."""
        if self.reset_client is None or self._request_events is not None:
            return
        topic = self.reset_client.srv_name + "/_service_event"
        if not self.node.get_publishers_info_by_topic(topic):
            return

        def on_event(msg):
            info = msg.info
            if info.event_type == info.REQUEST_RECEIVED:
                with self.changed:
                    self.requests.add(None, "", None, time_ns(info.stamp))
                    self.changed.notify_all()

        self._request_events = self.node.create_subscription(self.reset_client.srv_type.Event, topic, on_event, 10)

    def _await_history(self, counts: dict[str, int], topics: list[str]) -> None:
        """A message on each topic after counts, then no new one for a control period (the history is
        a burst), within the timeout. An empty history is no error: the reset's own wait reports a
        robot that sends nothing."""
        deadline = time.monotonic() + self.spec.timeout
        with self.changed:
            while any(self.latest[n].count <= counts[n] for n in topics):
                if not self.changed.wait(max(0.0, deadline - time.monotonic())):
                    return
            before = -1
            while before != (before := sum(self.latest[n].count for n in topics)) and time.monotonic() < deadline:
                self.changed.wait(self.spec.period)

    def _receiver(self, name: str, parse):
        latest = self.latest[name]

        def on_message(msg, info):
            try:
                value, error = parse(msg), ""
            except ValueError as e:
                value, error = None, f"{name}: {e}"
            with self.changed:
                gid = info.get("publisher_gid")
                latest.add(value, error, bytes(gid["data"]) if gid else None, stamp_ns(msg))
                self.changed.notify_all()

        return on_message

    def _spin(self) -> None:
        while self._spinning and rclpy.ok(context=self.context):
            self.executor.spin_once(timeout_sec=0.05)

    # --- waiting for the robot ---
    def _counts(self) -> dict[str, int]:
        with self.changed:
            return {name: latest.count for name, latest in self.latest.items()}

    def _lives(self) -> dict[str, int]:
        with self.changed:
            return {name: self.latest[name].life for name in self.observation_topics}

    def _restarted(self, since: dict[str, int]) -> str | None:
        """The first observation topic whose writer started a new life since `since`, else None."""
        return next((name for name, life in self._lives().items() if life != since.get(name, life)), None)

    def _wait_after(self, counts: dict[str, int], started: float, what: str, topics: list[str],
                    request_stamp: int | None = None) -> dict:
        """Each topic's first message after counts (and stamped after the robot took the reset's
        request, where both are known), within the timeout; every topic's newest value."""
        deadline = started + self.spec.timeout
        with self.changed:
            while True:
                waiting = [n for n in topics if self.latest[n].count <= counts[n]
                           or not after_reset(self.latest[n].stamp, request_stamp)]
                if not waiting:
                    break
                left = deadline - time.monotonic()
                if left <= 0 or not rclpy.ok(context=self.context):
                    raise RobotUnavailable(f"no message on {waiting[0]} within {self.spec.timeout:g} s {what} "
                                           "(is the robot running?)")
                self.changed.wait(left)
            errors = [self.latest[n].error for n in topics if self.latest[n].error]
            if errors:
                raise RobotUnavailable(errors[0])
            return {name: latest.value for name, latest in self.latest.items()}

    def _observation(self, values: dict) -> np.ndarray:
        return np.concatenate([values[topic] for topic in self.observation_topics]).astype(np.float32)

    # --- the Gymnasium API ---
    def reset(self, seed=None):
        if self._unopened:
            self.connect()
        endpoints = [(f"publisher on {name}", sub.get_publisher_count) for name, sub in self.subscriptions.items()]
        endpoints.append((f"subscriber to {self.action_pub.topic_name}", self.action_pub.get_subscription_count))
        if self._request_events is not None:
            endpoints.append((f"publisher on {self._request_events.topic_name}",
                              self._request_events.get_publisher_count))
        unmatched = first_unmatched(endpoints, self.spec.timeout, lambda: not rclpy.ok(context=self.context))
        if unmatched is not None:
            raise RobotUnavailable(f"no {unmatched} within {self.spec.timeout:g} s (is the robot running?)")
        while True:
            started, counts, lives, requests = time.monotonic(), self._counts(), self._lives(), self.requests.count
            at_response = self._call_reset()
            values = self._reset_state(counts, at_response, started, self._request_stamp(requests))
            if self._restarted(lives) is None:  # else the state may be the new life's first, not the reset's
                break
        self.obs, self.episode_lives = self._observation(values), lives
        self.episode_steps = 0
        return self.obs.copy(), {}

    def _request_stamp(self, before: int) -> int | None:
        """The robot's time of taking the reset's request: its event's stamp (the robot publishes it
        before the response, but on another writer: it may come after), within the timeout; None
        where the robot publishes no events, or a stamp of 0."""
        if self._request_events is None:
            return None
        with self.changed:
            if self.changed.wait_for(lambda: self.requests.count > before, self.spec.timeout):
                return self.requests.stamp
        if not self._warned_no_request_event:
            self._warned_no_request_event = True
            self.node.get_logger().warning(
                f"no request event on {self._request_events.topic_name} within {self.spec.timeout:g} s of the "
                "reset's response: this reset's state is the newest after the response")
        return None

    def _call_reset(self) -> dict[str, int] | None:
        """Calls the reset service; each topic's message count when its response came (counted on
        the spinner's thread, as the messages are), or None where the config names no service."""
        if self.reset_client is None:
            return None
        name = self.reset_client.srv_name
        if not self.reset_client.wait_for_service(timeout_sec=self.spec.timeout):
            raise RobotUnavailable(f"reset service {name} not available within {self.spec.timeout:g} s")
        self._watch_requests()
        done, at_response = threading.Event(), {}

        def on_response(_):
            at_response.update(self._counts())
            done.set()

        future = self.reset_client.call_async(self.reset_client.srv_type.Request())
        future.add_done_callback(on_response)
        if not done.wait(self.spec.timeout):
            raise RobotUnavailable(f"reset service {name} did not answer within {self.spec.timeout:g} s")
        result = future.result()
        if getattr(result, "success", True) is False:
            raise RobotUnavailable(f"reset service {name} refused: {result.message}")
        return at_response

    def _reset_state(self, counts: dict[str, int], at_response: dict[str, int] | None, started: float,
                     request_stamp: int | None) -> dict:
        """Every topic's newest value, each observation topic's as the module's docstring says: the
        newest message received by the response, of those after the request; else the first after."""
        values = self._wait_after(counts, started, "after the reset", self.observation_topics, request_stamp)
        if at_response is None:
            return values
        with self.changed:
            for name in self.observation_topics:
                usable = [m for m in self.latest[name].history
                          if m.count > counts[name] and after_reset(m.stamp, request_stamp)]
                by_response = [m for m in usable if m.count <= at_response[name]]
                chosen = by_response[-1] if by_response else usable[0]
                if chosen.error:
                    raise RobotUnavailable(chosen.error)
                values[name] = chosen.value
        return values

    def _check_life(self) -> None:
        restarted = self._restarted(self.episode_lives)
        if restarted is not None:
            raise RobotRestarted(f"the robot restarted (a new writer on {restarted}) after {self.episode_steps} steps "
                                 "of the episode: it ends there")

    def step(self, action):
        action = np.asarray(action, np.float64)
        counts = self._counts()
        self._check_life()  # a new life already: the action would go to a robot in another state
        self.action_pub.publish(action_message(self.spec.action, action, self.spec.period))
        started, sent = time.monotonic(), self.seconds()
        values = self._wait_after(counts, started, "after the action", list(self.latest))
        self._check_life()
        latency = self.seconds() - sent  # in the robot's time: sim time on use_sim_time
        next_obs = self._observation(values)
        late = latency - self.spec.period
        if late > 0:
            self.missed_deadlines += 1
            self.worst_late = max(self.worst_late, late)
        obs, self.obs = self.obs, next_obs
        self.steps += 1
        self.episode_steps += 1
        reward, terminated, truncated = self.task.outcome(
            obs, action, next_obs, self.episode_steps, values.get(self.reward_topic),
            values.get(self.terminated_topic, False))
        return next_obs.copy(), reward, terminated, truncated, {"latency_s": latency, "late_s": max(late, 0.0)}

    def deadline_report(self) -> str | None:
        """A line when steps missed the deadline since the last report, else None."""
        if self.missed_deadlines == self._reported_misses:
            return None
        self._reported_misses = self.missed_deadlines
        return (f"{self.missed_deadlines} of {self.steps} steps missed the {self.spec.period * 1e3:g} ms deadline "
                f"for the next observation (worst {self.worst_late * 1e3:.1f} ms late)")

    def close(self) -> None:
        self._spinning = False
        self._spinner.join(timeout=1.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()
