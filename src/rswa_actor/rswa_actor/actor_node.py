"""The actor node: steps one env with the latest policy and publishes transition batches.

    ros2 run rswa_actor actor --ros-args -p env:=InvertedPendulum-v5 -p actor_id:=actor-0
    ros2 run rswa_actor actor --ros-args -p env:=ros:robot.yaml -p robot_namespace:=robot0   # a robot's topics

It steps through rswa_core's EnvironmentLoop and adder, as a local run does. Its own roles live
beside it, free of ROS: the weights client (policy swaps), the flow gate (may it step?) and its
progress (what ActorStatus reports). This file turns messages into calls on them and back.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import threading
import time

import rclpy
import torch
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.time import Time

from rswa_core.data.adder import TransitionAdder
from rswa_core.acting.environment_loop import EnvironmentLoop
from rswa_core.data.transitions import Transitions
from rswa_msgs.msg import ActorStatus, FlowControl, PolicyWeights, TransitionBatch
from rswa_ros import topics
from rswa_ros.convert import BATCH_SIZE, msg_to_weights, transitions_to_msg
from rswa_ros.node import node_main, publish_with_retry, spin_until
from rswa_ros.params import Param, declare_parameters
from rswa_ros.signing import trust_from_params

from .flow import FlowGate, Grant
from .status import ActorProgress
from .topic_env import RobotRestarted, RobotUnavailable, make_actor_env
from .weights_client import WeightsClient

# rosidl constants are class properties, slow to read in the step loop.
STATE_WARMUP, STATE_RUNNING, STATE_PAUSED, STATE_STOPPING = (
    ActorStatus.STATE_WARMUP, ActorStatus.STATE_RUNNING, ActorStatus.STATE_PAUSED, ActorStatus.STATE_STOPPING)

ACK_TIMEOUT_S = 10.0  # at the stop: how long the last batches may take to be acknowledged (a reliable writer's
# heartbeat, every 3 s in Fast DDS, asks for the acknowledgement)
PARAMETERS = {
    "env": ("InvertedPendulum-v5", "Gymnasium id, dmc:DOMAIN-TASK or ros:CONFIG.yaml (a robot's topics)"),
    "robot_namespace": ("", "ros: envs: the namespace of the robot's topics and services (e.g. robot0)"),
    "seed": (0, "env and exploration seed"),
    "actor_id": ("", "unique id (default: actor-<host>-<pid>, unique across containers too)"),
    "batch_size": Param(BATCH_SIZE, "transitions per TransitionBatch message", range=(1, 1_000_000)),
    "status_period": Param(1.0, "seconds between ActorStatus heartbeats", range=(0.01, 3600.0)),
    "flow_timeout": Param(3.0, "seconds without FlowControl after which the actor pauses (no learner)",
                          range=(0.1, 3600.0)),
    "min_subscribers": Param(1, "transition subscribers (learner, recorder) to wait for before stepping",
                             range=(0, 1000)),
    "key_file": ("", "the run's HMAC key (rswa keygen): sign transitions, act only on signed weights and flow control"),
    "run_id": ("", "the run's id, the same on every node; needed with key_file"),
}


def grant_from_msg(msg: FlowControl, actor_id: str, incarnation: int) -> Grant:
    ids = list(msg.actor_ids)
    if actor_id in ids:  # else not yet live at the learner: its heartbeat registers it
        i = ids.index(actor_id)
        # A grant made for this id's previous start is not ours (a learner from before schema 3 names none).
        ours = i >= len(msg.actor_incarnation) or msg.actor_incarnation[i] == incarnation
        last_sequence, granted = (msg.actor_last_sequence[i], msg.actor_steps_granted[i]) if ours else (None, 0)
    else:
        last_sequence, granted = None, 0
    return Grant(msg.env_steps, msg.warmup_steps, msg.total_env_steps, last_sequence, granted)


class ActorNode(Node):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_actor")
        p = self.params = declare_parameters(self, PARAMETERS)
        self.stop = stop
        self.actor_id = p["actor_id"] or f"actor-{socket.gethostname()}-{os.getpid()}"
        # This start of the process: a restart under the same id rejoins as a newer incarnation.
        self.incarnation = time.time_ns()
        self.env_id, self.seed = p["env"], p["seed"]
        self.signer, self.trust = trust_from_params(p["key_file"], p["run_id"])
        self.env = make_actor_env(self.env_id, self.seed, p["robot_namespace"])
        self.obs_dim, self.action_dim = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        self.adder = TransitionAdder(p["batch_size"], self.obs_dim, self.action_dim, self._send)
        self.loop = EnvironmentLoop(self.env, self.adder, self.seed)
        self.weights = WeightsClient(self.obs_dim, self.action_dim, self.env_id, self.seed)
        self.gate = FlowGate(p["flow_timeout"])
        self.progress = ActorProgress()
        self.policy, self.policy_version = None, 0
        self.policy_latency_s = math.nan
        self.sequence, self.robot_missing = 0, ""
        self.state = STATE_WARMUP
        self.subscribers_ready, self._last_graph_check = False, -math.inf
        self._can_act, self._next_refresh = False, -math.inf  # see refresh()
        self._wake = threading.Event()  # set by every message: the paused loop wakes at once
        self._batch_msg, self._clock = TransitionBatch(), self.get_clock()  # reused: a constructor costs ~17 us

        self.batch_pub = self.create_publisher(TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS)
        self.status_pub = self.create_publisher(ActorStatus, topics.ACTOR_STATUS, topics.TELEMETRY_QOS)
        self.create_subscription(PolicyWeights, topics.POLICY, self.on_weights, topics.LATCHED_QOS)
        self.create_subscription(FlowControl, topics.FLOW, self.on_flow, topics.LATCHED_QOS)
        self.create_timer(p["status_period"], self.publish_status)
        if hasattr(self.env, "deadline_report"):
            self.create_timer(10.0, self.report_deadlines)
        self.get_logger().info(f"{self.actor_id} (incarnation {self.incarnation}) on {self.env_id} "
                               f"(obs {self.obs_dim}, action {self.action_dim})")

    # --- messages in (executor thread): checked here, applied by the acting loop between steps ---
    def on_weights(self, msg: PolicyWeights) -> None:
        if not self.trusted(msg, topics.POLICY):
            return
        refused = self.weights.offer(msg.network_spec, lambda: msg_to_weights(msg), msg.version)
        if refused:
            self.get_logger().error(f"refused weights {refused}; keeping version {self.policy_version}")
            return
        # Its age at arrival, in ROS time (the learner's stamp): one machine's clock, or hosts' in sync.
        self.policy_latency_s = (self._clock.now() - Time.from_msg(msg.header.stamp)).nanoseconds / 1e9
        self._wake.set()

    def on_flow(self, msg: FlowControl) -> None:
        if not self.trusted(msg, topics.FLOW):
            return
        self.gate.offer(grant_from_msg(msg, self.actor_id, self.incarnation), time.monotonic())
        self._wake.set()

    def trusted(self, msg, topic: str) -> bool:
        return self.trust.accept(msg, topic, self.get_logger().error, "ActorStatus refused_counts")

    def refresh(self) -> None:
        """What does not change from step to step, made every 10 ms and after each message, so the
        step loop tests one flag (a rosidl field read or rclpy.ok() costs microseconds)."""
        new = self.weights.take()
        if new is not None:
            policy, version, kind = new
            if kind == "gaussian":  # PPO: a batch holds one policy version only
                self.adder.flush()
            self.policy, self.policy_version = policy, version
        self.gate.apply()
        now = time.monotonic()
        if now - self._last_graph_check >= 0.1:  # a graph query
            # e.g. the recorder matched, or its bag would miss the first batches.
            self.subscribers_ready = self.batch_pub.get_subscription_count() >= self.params["min_subscribers"]
            self._last_graph_check = now
        self._next_refresh = now + 0.01
        self._can_act = self.gate.live(now) and self.policy is not None and self.subscribers_ready
        if not rclpy.ok():  # the context was shut down under us
            self.stop.set()

    def room(self) -> int:
        """Steps it may take now: what the newest grant leaves."""
        return self.gate.budget.room(self.adder.pending) if self._can_act else 0

    # --- acting ---
    def step(self) -> bool:
        """One env step, added to the batch. True when it ended the episode: the next acting turn resets."""
        return self.loop.step(self.policy, self.gate.random, self.policy_version)

    def _send(self, t: Transitions, policy_version: int) -> None:
        """The adder's sink: copies the batch into the reused message; publish() serialises it at once."""
        transitions_to_msg(t, self.actor_id, self.sequence, policy_version, self.env_id, self._clock.now().to_msg(),
                           msg=self._batch_msg, incarnation=self.incarnation)
        if self.signer is not None:
            self.signer.sign(self._batch_msg, topics.TRANSITIONS)
        publish_with_retry(self.batch_pub, self._batch_msg, self.stop)
        self.gate.budget.on_sent(self.sequence, len(t))
        self.progress.record(t.reward, t.terminated | t.truncated)
        self.sequence += 1

    def publish_status(self) -> None:
        msg = ActorStatus()
        msg.header.stamp = self._clock.now().to_msg()
        msg.actor_id, msg.env_id, msg.state, msg.incarnation = self.actor_id, self.env_id, self.state, self.incarnation
        msg.batch_size = self.adder.batch_size
        msg.policy_version, msg.last_sequence = self.policy_version, max(self.sequence - 1, 0)
        msg.policy_latency_s = self.policy_latency_s
        for key, value in self.progress.snapshot(self.loop.episodes, self.adder.pending).items():
            setattr(msg, key, value)
        msg.weights_rejected, msg.last_rejection = self.weights.rejected, self.weights.last_rejection
        msg.refused_reasons = sorted(self.trust.refused)
        msg.refused_counts = [self.trust.refused[r] for r in msg.refused_reasons]
        self.status_pub.publish(msg if self.signer is None else self.signer.sign(msg, topics.ACTOR_STATUS))

    # --- the node process (rswa_ros.node.node_main) ---
    def run(self, max_steps: int | None = None) -> tuple[int, float]:
        """The acting loop, on this thread; the executor (messages, status timer) spins on its own, so
        the loop never stops for it. max_steps: return after that many env steps (benchmarks).
        Returns the env steps taken and the seconds the loop ran (start and shutdown not counted)."""
        acted = threading.Event()
        spinner = threading.Thread(target=spin_until, args=(self, acted), name="rswa-actor-executor", daemon=True)
        spinner.start()
        steps_before, started = self.steps_taken(), time.perf_counter()
        try:
            while not self.stop.is_set():  # rclpy.ok() is in refresh()
                left = None if max_steps is None else max_steps - (self.steps_taken() - steps_before)
                if left is not None and left <= 0:
                    break
                self.run_once(left)
            self.adder.flush()
            steps, seconds = self.steps_taken() - steps_before, time.perf_counter() - started
        finally:
            acted.set()
            spinner.join(timeout=2.0)
        if max_steps is None:
            self.get_logger().info(f"{self.actor_id}: {steps} env steps in {seconds:.1f} s, "
                                   f"{steps / max(seconds, 1e-9):.0f} steps/s including pauses")
        return steps, seconds

    def steps_taken(self) -> int:
        return self.progress.env_steps + self.adder.pending

    def run_once(self, max_steps: int | None = None) -> None:
        """One turn of the acting loop: the steps flow control allows, up to the next refresh, else
        wait for messages."""
        if time.monotonic() >= self._next_refresh:
            self.refresh()
        room = self.room() if max_steps is None else min(self.room(), max_steps)
        if room > 0 and self.loop.obs is None:  # reset when it may act: a robot is not held waiting
            self.reset_env()
            room = room if self.loop.obs is not None else 0
        if room > 0:
            self.state = STATE_WARMUP if self.gate.random else STATE_RUNNING
            step, clock, refresh_at = self.step, time.monotonic, self._next_refresh
            try:
                for _ in range(room):  # the hot loop: nothing here but the step and one clock read
                    if step() or clock() >= refresh_at:
                        break
            except RobotRestarted as e:  # nor this one: it would join two lives of the robot
                self.get_logger().warning(f"{self.actor_id}: {e}; resetting")
                self.loop.end_episode()
            except RobotUnavailable as e:  # that step never happened: nothing is added for it
                self.robot_lost(str(e))
        else:
            self.adder.flush()  # a partial batch (an exact grant's remainder) must not wait: the learner needs it
            if self.policy is not None:
                self.state = STATE_PAUSED
            self._wake.wait(0.1)  # messages set _wake; the timeout covers flow_timeout and the graph check
            self._wake.clear()
            self.refresh()

    # --- a robot's topics (ros: envs) can go quiet; a simulator's cannot ---
    def reset_env(self) -> None:
        try:
            self.loop.reset()
        except RobotUnavailable as e:  # the reset waited for the robot up to the config's timeout
            self.robot_lost(str(e))
            return
        if self.robot_missing:
            self.get_logger().info(f"{self.actor_id}: the robot is back; acting again")
            self.robot_missing = ""

    def robot_lost(self, why: str) -> None:
        """Pause: the episode ends here, what was sent stays sent, and no step is made up."""
        if not self.robot_missing:  # once per outage: what failed first says most
            self.get_logger().error(f"{self.actor_id}: no usable robot: {why}; paused until it is back")
        if self.loop.obs is not None:  # mid-episode; a failed reset has no episode to end
            self.loop.end_episode()
        self.robot_missing, self.state = why, STATE_PAUSED
        self.adder.flush()

    def report_deadlines(self) -> None:
        line = self.env.deadline_report()
        if line:
            self.get_logger().warning(f"{self.actor_id}: {line}")

    def close(self) -> None:
        """The last batch (flushed as the loop ended) is acknowledged before the process goes, within
        ACK_TIMEOUT_S: on a lossy link its retransmissions may still be under way."""
        self.state = STATE_STOPPING
        self.publish_status()
        if not self.batch_pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
            self.get_logger().warning(f"{self.actor_id}: the learner did not acknowledge the last batches within "
                                      f"{ACK_TIMEOUT_S:g} s")
        self.env.close()


def main(args=None) -> int:
    torch.set_num_threads(1)  # actors share cores with the learner; 2 threads each thrash OpenMP
    return node_main("rswa-actor", ActorNode, args)


if __name__ == "__main__":
    sys.exit(main())
