"""The policy node: a trained policy on a robot. Observations in, deterministic actions out.

    rswa export runs/RUN -o policy.safetensors
    ros2 run rswa_actor policy --ros-args -p policy_file:=policy.safetensors \
        -p obs_topic:=robot/observation -p action_topic:=robot/command -p autostart:=true
    ros2 run rswa_actor policy --ros-args -p policy_file:=policy.safetensors \
        -p env_config:=robot.yaml -p robot_namespace:=robot0 -p autostart:=true   # the robot's own topics

A lifecycle (managed) node, as ROS 2 robot stacks bring up controllers: configure loads the policy
and checks it against the configured sizes (a mismatch fails the transition), activate starts
publishing, deactivate stops. `autostart` runs configure and activate at start-up.

With env_config (the ros: YAML the policy trained on) it reads the robot's own topics as the actor
did, JointState included, acts on each message of the first observation source, and publishes the
config's action type; without it, Float64MultiArray in and out.

Safety: every action is clipped to the configured bounds; an observation that is NaN, of the
wrong length (a JointState without a named joint), or older than max_obs_age (or none yet) makes
it publish the safe action instead, and say why, once, until observations are good again. When it
stops acting (deactivate, shutdown, an error in a transition, SIGINT or SIGTERM) it sends the stop
command, never "hold", and waits up to stop_timeout for the robot to acknowledge it.
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.timer import Timer
from std_msgs.msg import Float64MultiArray

from rswa_core.run.export import PolicyFileError, load_policy
from rswa_core.acting.topic_spec import ActionSink, load_spec, observation_vector, robot_topic
from rswa_msgs.msg import PolicyWeights
from rswa_ros import topics
from rswa_ros.topics import RELIABILITIES, mismatch_text, qos_text, reader_qos, unmatched_publisher
from rswa_ros.convert import msg_to_weights
from rswa_ros.node import node_main, node_seconds, spin_until
from rswa_ros.params import Param, declare_parameters
from rswa_ros.signing import trust_from_params

from .topic_env import MESSAGE_TYPES, action_message
from .weights_client import WeightsClient

SAFE_ACTIONS = ("zero", "hold")
READER_CHECK_PERIOD = 0.5  # s between looks at the observation topics' publishers (their QoS)
PARAMETERS = {
    "policy_file": ("", "exported policy (rswa export RUN -o FILE); empty: follow the live rswa/policy topic"),
    "pin_version": Param(0, "following rswa/policy: act only with this policy version (0: always the newest)",
                         range=(0, 2**62)),
    "obs_topic": ("rswa/robot/observation", "std_msgs/Float64MultiArray observations"),
    "action_topic": ("rswa/robot/action", "std_msgs/Float64MultiArray actions"),
    "env_config": ("", "the topic env config the policy trained on (ros:CONFIG.yaml's file): the robot's "
                       "observation and action topics, types and bounds, in place of obs_topic/action_topic"),
    "robot_namespace": ("", "with env_config: the namespace of the robot's topics (e.g. robot0)"),
    "obs_dim": Param(0, "observation size the robot sends (0: the policy's); a policy of another size is refused",
                     range=(0, 1_000_000)),
    "action_dim": Param(0, "action size the robot takes (0: the policy's); a policy of another size is refused",
                        range=(0, 1_000_000)),
    "action_low": ([math.nan], "lower action bounds, one per dimension ([nan]: the policy's)"),
    "action_high": ([math.nan], "upper action bounds, one per dimension ([nan]: the policy's)"),
    "max_obs_age": Param(0.1, "seconds; with no observation newer than this, the safe action goes out",
                         range=(1e-4, 3600.0), dynamic=True),
    "safe_action": Param("zero", "what goes out on a stale or bad observation: zero, or hold (the last good "
                                 "action)", choices=SAFE_ACTIONS, dynamic=True),
    "safety_period": Param(0.01, "seconds between checks for a stale observation", range=(1e-4, 10.0)),
    "stop_action": ([math.nan], "the command sent when the node stops acting (deactivate, shutdown, error, "
                                "SIGINT): within the action bounds ([nan]: zeros, clipped into them)"),
    "stop_timeout": Param(5.0, "seconds to wait for the robot to acknowledge the stop command (a reliable "
                               "subscriber acknowledges at the writer's next heartbeat: Fast DDS sends one every "
                               "3 s)", range=(0.0, 60.0), dynamic=True),
    "autostart": (False, "configure and activate at start-up"),
    "reliability": Param("auto", "how the observation topics are read: auto (as their publishers offer: best "
                                 "effort from a sensor driver), reliable or best_effort", choices=RELIABILITIES),
    "key_file": ("", "following a signed run: its key file"),
    "run_id": ("", "following a signed run: its run id"),
}


@dataclass
class Reader:
    """An observation topic's subscription, made again when its publishers need another QoS."""
    type: type
    callback: object
    subscription: object = None
    qos: tuple = ()  # (reliability, durability) it reads with
    profile: object = None
    told: set = field(default_factory=set)  # the offered profiles a mismatch was told of
    unmatched: bool = False  # a mismatch DDS reported, not told yet
    tries: int = 0


class PolicyNode(LifecycleNode):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_policy")
        p = self.params = declare_parameters(self, PARAMETERS, self.on_parameters)  # dynamic ones act at once
        self.seconds = node_seconds(self)  # observation ages in the robot's time (sim time on use_sim_time)
        self.stop = stop
        self.trust = trust_from_params(p["key_file"], p["run_id"])[1]
        self.policy = None
        self.version = 0
        self.low = self.high = self.stop_command = None
        self.last_action = None
        self.last_obs_time = -math.inf
        self.told: set[str] = set()  # why the safe action went out since the last good action (logged once each)
        self.action_pub = None
        self.entities: list = []
        self.sent = 0
        self.configure_error = ""
        self.spec = self.sink = None
        self.sources, self.latest = [], []
        self.readers: dict[str, Reader] = {}  # the observation topics' subscriptions
        self.stopped = False  # the stop command went out: nothing follows it until activated again
        if p["autostart"]:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ValueError(f"configure refused: {self.configure_error}")  # node_main's one line
            if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
                raise ValueError("activate refused: the node is not acting (see its log)")

    def on_parameters(self, values: dict) -> None:
        self.get_logger().info(f"parameters now: max_obs_age {values['max_obs_age']:g} s, safe_action "
                               f"{values['safe_action']}, stop_timeout {values['stop_timeout']:g} s")

    # --- lifecycle transitions ---
    def on_configure(self, state) -> TransitionCallbackReturn:
        p = self.params
        try:
            self.spec = self._env_config()
            obs_dim = p["obs_dim"] or (self.spec.obs_dim if self.spec else 0)
            action_dim = p["action_dim"] or (len(self.spec.action.low) if self.spec else 0)
            if not p["policy_file"] and not (obs_dim > 0 and action_dim > 0):
                raise ValueError("following rswa/policy needs obs_dim and action_dim (the robot's sizes) or env_config")
            if p["policy_file"]:
                self.policy, meta = load_policy(p["policy_file"], obs_dim or None, action_dim or None)
                self.version = int(meta.get("policy_version", 0))
            self.low, self.high = self._bounds(action_dim)
            self.stop_command = self._stop_command()
            if p["policy_file"]:
                self.get_logger().info(f"policy from {p['policy_file']}: {meta.get('env', '?')}, "
                                       f"update {meta.get('update_step', '?')}")
        except (PolicyFileError, ValueError) as e:
            self.configure_error = str(e)
            if not p["autostart"]:  # a managed bring-up: the node stays, unconfigured, and says why
                self.get_logger().error(f"configure refused: {e}")
            return TransitionCallbackReturn.FAILURE
        if self.spec is None:
            self.sink = ActionSink(p["action_topic"], "std_msgs/msg/Float64MultiArray", (), ())
            self.sources = [p["obs_topic"]]
            self.readers = {p["obs_topic"]: Reader(Float64MultiArray, self.on_observation)}
        else:
            self.sink = replace(self.spec.action, topic=robot_topic(self.spec.action.topic, p["robot_namespace"]))
            self.sources = [robot_topic(source.topic, p["robot_namespace"]) for source in self.spec.observation]
            self.latest = [None] * len(self.sources)
            self.readers = {topic: Reader(MESSAGE_TYPES[source.type], lambda msg, i=i: self.on_source(i, msg))
                            for i, (source, topic) in enumerate(zip(self.spec.observation, self.sources))}
        self.entities = []
        self.read_as_offered()
        self.action_pub = self.create_lifecycle_publisher(MESSAGE_TYPES[self.sink.type], self.sink.topic, 10)
        # A steady timer: it checks for stale observations even while /clock stands still.
        self.entities.append(self.create_timer(p["safety_period"], self.check_stale,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME)))
        self.entities.append(self.create_timer(READER_CHECK_PERIOD, self.read_as_offered))
        if not p["policy_file"]:
            self.weights = WeightsClient(obs_dim, action_dim, "the robot", 0)
            self.entities.append(self.create_subscription(PolicyWeights, topics.POLICY, self.on_weights,
                                                          topics.LATCHED_QOS))
        gc.collect()
        gc.freeze()  # what is loaded now lives on: no collection scans it again, none stalls the control loop
        return TransitionCallbackReturn.SUCCESS

    def _env_config(self):
        p = self.params
        if not p["env_config"]:
            if p["robot_namespace"]:
                raise ValueError("robot_namespace applies with env_config only")
            return None
        if (p["obs_topic"], p["action_topic"]) != (PARAMETERS["obs_topic"][0], PARAMETERS["action_topic"][0]):
            raise ValueError("obs_topic/action_topic and env_config exclude each other: the config names the topics")
        return load_spec(p["env_config"])

    def read_as_offered(self) -> None:
        """Each observation topic read with the QoS its publishers offer (or `reliability`'s): at
        configure, and again when a publisher appears or leaves and the QoS it needs changes. A
        publisher that cannot match the reader gets one warning naming both profiles."""
        for topic, reader in self.readers.items():
            publishers = self.get_publishers_info_by_topic(topic)
            qos = reader_qos(publishers, 10, self.params["reliability"], history=False)  # no old state
            wanted = (qos.reliability, qos.durability)
            if reader.subscription is None or wanted != reader.qos:
                if reader.subscription is not None:
                    self.destroy_subscription(reader.subscription)
                events = SubscriptionEventCallbacks(incompatible_qos=lambda _, topic=topic: self.on_incompatible(topic))
                reader.subscription = self.create_subscription(reader.type, topic, reader.callback, qos,
                                                               event_callbacks=events)
                reader.qos, reader.profile = wanted, qos
                offered = f"as its {len(publishers)} publisher{'s' * (len(publishers) != 1)} offer"
                self.get_logger().info(f"reading {topic} {qos_text(qos)}, "
                                       + (offered if self.params["reliability"] == "auto" else "as configured"))
            if reader.unmatched:
                self.tell_mismatch(topic, reader)

    def on_incompatible(self, topic: str) -> None:
        """DDS found a publisher this reader cannot match (in place of rclpy's own warning). auto:
        read the topic again as offered; a configured reliability: say so, once per profile."""
        if self.params["reliability"] == "auto":
            return self.read_as_offered()
        if topic in self.readers:
            self.readers[topic].unmatched = True
            self.tell_mismatch(topic, self.readers[topic])

    def tell_mismatch(self, topic: str, reader: "Reader") -> None:
        """The one warning line, with the publisher's node once the graph knows its name (it may not
        yet as DDS reports the mismatch: the check every READER_CHECK_PERIOD tells it then)."""
        publisher = unmatched_publisher(self.get_publishers_info_by_topic(topic), reader.profile)
        if publisher is None:
            reader.unmatched = False
            return
        reader.tries += 1
        if publisher.node_name.startswith("_NODE_NAME_UNKNOWN") and reader.tries < 10:
            return
        reader.unmatched = False
        key = qos_text(publisher.qos_profile)
        if key not in reader.told:
            reader.told.add(key)
            self.get_logger().warning(mismatch_text(topic, publisher, reader.profile))

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        """Back to unconfigured: the policy and the topics go, so configure can load anew."""
        for reader in self.readers.values():
            self.destroy_subscription(reader.subscription)
        self.readers = {}
        for entity in self.entities:
            (self.destroy_timer if isinstance(entity, Timer) else self.destroy_subscription)(entity)
        self.destroy_lifecycle_publisher(self.action_pub)
        self.entities, self.action_pub, self.policy, self.last_action = [], None, None, None
        return TransitionCallbackReturn.SUCCESS

    @property
    def active(self) -> bool:
        """The lifecycle state, as the action publisher (a managed entity) holds it, until the stop."""
        return self.action_pub is not None and self.action_pub.is_activated and not self.stopped

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.get_logger().info(f"active: {', '.join(self.sources)} -> {self.sink.topic}")
        self.stopped = False
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.send_stop("deactivate")
        return super().on_deactivate(state)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.send_stop("shutdown")
        return super().on_shutdown(state)

    def on_error(self, state) -> TransitionCallbackReturn:
        """A transition failed with an exception: stop the robot, then back to unconfigured."""
        self.send_stop("error")
        if self.action_pub is not None:
            self.on_cleanup(state)
        return TransitionCallbackReturn.SUCCESS

    def send_stop(self, why: str) -> None:
        """While acting: publish the stop command and wait, bounded, for the robot's acknowledgement;
        nothing is published after it."""
        if not self.active:
            return
        self.action_pub.publish(action_message(self.sink, self.stop_command, self._period()))
        self.stopped = True
        timeout, start = self.params["stop_timeout"], time.monotonic()
        acked = self.action_pub.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9)))
        if not self.action_pub.get_subscription_count():
            outcome = "but no robot subscribes to it"
        elif acked:
            outcome = f"acknowledged in {time.monotonic() - start:.3f} s"
        else:
            outcome = f"not acknowledged within stop_timeout {timeout:g} s"
        self.get_logger().info(f"{why}: stop command {self.stop_command.tolist()} sent, {outcome}")

    def _stop_command(self) -> np.ndarray:
        given = self.params["stop_action"]
        if len(given) == 1 and math.isnan(given[0]):
            return np.clip(np.zeros(len(self.low)), self.low, self.high)
        command = np.asarray(given, np.float64)
        if command.shape != self.low.shape or not (np.isfinite(command).all() and (self.low <= command).all()
                                                   and (command <= self.high).all()):
            raise ValueError(f"stop_action {given} must have {len(self.low)} values within the action bounds "
                             f"{self.low.tolist()} .. {self.high.tolist()}")
        return command

    def _bounds(self, action_dim: int) -> tuple[np.ndarray, np.ndarray]:
        """Given bounds, else the env config's, else the policy's."""
        p = self.params
        dim = self.policy.spec.action_dim if self.policy is not None else action_dim
        if self.spec is not None:
            default_low, default_high = self.spec.action.low, self.spec.action.high
        elif self.policy is not None:
            default_low, default_high = self.policy.spec.action_low, self.policy.spec.action_high
        else:
            default_low = default_high = None
        bounds = []
        for name, given, default in (("action_low", p["action_low"], default_low),
                                     ("action_high", p["action_high"], default_high)):
            if len(given) == 1 and math.isnan(given[0]):
                if default is None:
                    raise ValueError(f"following rswa/policy needs {name} (the robot's bounds) and action_dim")
                given = default
            if len(given) != dim:
                raise ValueError(f"{name} has {len(given)} values, the action has {dim}")
            bounds.append(np.asarray(given, np.float64))
        if not (bounds[0] <= bounds[1]).all():
            raise ValueError("action_low must be <= action_high")
        return bounds[0], bounds[1]

    # --- policies from rswa/policy (follow mode) ---
    def on_weights(self, msg: PolicyWeights) -> None:
        if not self.trust.accept(msg, topics.POLICY, self.get_logger().error):
            return
        pin = self.params["pin_version"]
        if pin and msg.version != pin:
            return
        refused = self.weights.offer(msg.network_spec, lambda: msg_to_weights(msg), msg.version)
        if refused:
            self.get_logger().error(f"refused policy {refused}")
            return
        self.policy, self.version, _ = self.weights.take()
        self.get_logger().info(f"acting with policy version {self.version}")

    # --- observations in, actions out ---
    def on_observation(self, msg: Float64MultiArray) -> None:
        self.act(np.asarray(msg.data, np.float32), self.sources[0])

    def on_source(self, i: int, msg) -> None:
        """env_config: a message of observation source i. The first source paces the actions; the
        others give their newest message, which must be fresh too."""
        try:
            values = observation_vector(msg, self.spec.observation[i])
        except ValueError as e:
            return self.safe("bad", f"{self.sources[i]}: {e}")
        now = self.seconds()
        self.latest[i] = (values, now)
        if i:
            return
        stale = [j for j, got in enumerate(self.latest) if got is None or now - got[1] > self.params["max_obs_age"]]
        if stale:
            return self.safe("stale", f"no message on {self.sources[stale[0]]} for max_obs_age")
        self.act(np.concatenate([values for values, _ in self.latest]).astype(np.float32), self.sources[0])

    def act(self, obs: np.ndarray, where: str) -> None:
        if not self.active:  # inactive, or stopped: nothing goes out, so nothing is computed
            return
        if self.policy is None:
            return self.safe("no_policy", "no policy yet")
        if obs.shape != (self.policy.spec.obs_dim,):
            return self.safe("length", f"observation of {obs.size} values on {where}, "
                                       f"the policy takes {self.policy.spec.obs_dim}")
        if not np.isfinite(obs).all():
            return self.safe("nan", f"NaN or inf in the observation on {where}")
        self.last_obs_time = self.seconds()
        _, action, _ = self.policy.act(obs, deterministic=True)
        if not np.isfinite(action).all():  # clip keeps a NaN
            return self.safe("nan_action", f"the policy gave a NaN or inf action for the observation on {where}")
        action = np.clip(action.astype(np.float64), self.low, self.high)
        if self.told:
            self.get_logger().info("acting again: observations are good")
            self.told.clear()
        self.last_action = action
        self.publish(action)

    def check_stale(self) -> None:
        age = self.seconds() - self.last_obs_time
        if self.active and age > self.params["max_obs_age"]:
            self.safe("stale", "no observation yet" if math.isinf(age) else
                      f"the newest observation is {age:.3f} s old (max_obs_age {self.params['max_obs_age']} s)")

    def safe(self, key: str, reason: str) -> None:
        """Publish the safe action; say why once per kind of reason, until acting resumes."""
        if key not in self.told:
            self.get_logger().warning(f"safe action ({self.params['safe_action']}): {reason}")
            self.told.add(key)
        dim = len(self.low)
        hold = self.params["safe_action"] == "hold" and self.last_action is not None
        self.publish(self.last_action if hold else np.clip(np.zeros(dim), self.low, self.high))

    def publish(self, action: np.ndarray) -> None:
        if self.active:
            self.action_pub.publish(action_message(self.sink, action, self._period()))
            self.sent += 1

    def _period(self) -> float:
        return self.spec.period if self.spec is not None else self.params["safety_period"]

    # --- the node process (rswa_ros.node.node_main) ---
    def run(self) -> None:
        spin_until(self, self.stop)

    def close(self) -> None:
        """SIGINT or SIGTERM: stop the robot before the process ends."""
        self.send_stop("signal")


def main(args=None) -> int:
    return node_main("rswa-policy", PolicyNode, args)


if __name__ == "__main__":
    sys.exit(main())
