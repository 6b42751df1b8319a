"""The actor node: steps one env with the latest policy and publishes transition batches.

    ros2 run rswa_actor actor --ros-args -p env:=InvertedPendulum-v5 -p actor_id:=actor-0
"""

from __future__ import annotations

import math
import os
import signal
import socket
import sys
import threading
import time
from collections import deque

import numpy as np
import rclpy
import torch
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rswa_learner.core.acting import PolicyActor
from rswa_learner.core.networks import PolicySpec
from rswa_learner.ros import topics
from rswa_learner.ros.convert import Transitions, WeightsError, msg_to_weights, transitions_to_msg
from rswa_learner.ros.params import declare_parameters
from rswa_msgs.msg import ActorStatus, EpisodeReturn, FlowControl, PolicyWeights, TransitionBatch

from .envs import make_env
from .flow import SendBudget

# rosidl constants are class properties, slow to read in the step loop.
STATE_WARMUP, STATE_RUNNING, STATE_PAUSED, STATE_STOPPING = (
    ActorStatus.STATE_WARMUP, ActorStatus.STATE_RUNNING, ActorStatus.STATE_PAUSED, ActorStatus.STATE_STOPPING)

PARAMETERS = {
    "env": ("InvertedPendulum-v5", "Gymnasium id or dmc:DOMAIN-TASK"),
    "seed": (0, "env and exploration seed"),
    "actor_id": ("", "unique id (default: actor-<host>-<pid>, unique across containers too)"),
    "batch_size": (64, "transitions per TransitionBatch message"),
    "status_period": (1.0, "seconds between ActorStatus heartbeats"),
    "flow_timeout": (3.0, "seconds without FlowControl after which the actor pauses (no learner)"),
    "min_subscribers": (1, "transition subscribers (learner, recorder) to wait for before stepping"),
}


class ActorNode(Node):
    def __init__(self):
        super().__init__("rswa_actor")
        p = declare_parameters(self, PARAMETERS)
        self.params = p
        if p["batch_size"] < 1:
            raise ValueError("batch_size must be >= 1")
        self.actor_id = p["actor_id"] or f"actor-{socket.gethostname()}-{os.getpid()}"
        self.env_id = p["env"]
        self.env = make_env(self.env_id, p["seed"])
        self.obs_dim = self.env.observation_space.shape[0]
        self.action_dim = self.env.action_space.shape[0]
        self.rng_seed = p["seed"]
        self.policy: PolicyActor | None = None
        self.policy_version = 0
        self.weights_rejected, self.last_rejection = 0, ""
        self.flow: FlowControl | None = None
        # Handed over by the executor thread, applied by the acting loop between steps (read, never
        # cleared, so nothing the other thread writes meanwhile is lost).
        self._flow_inbox: tuple[FlowControl, float] | None = None
        self._policy_inbox: tuple[PolicyActor, int, str] | None = None
        self._wake = threading.Event()
        self._spinning = threading.Event()
        self._can_act, self._next_refresh = False, -math.inf  # see refresh()
        self._random, self._flow_open, self._unclipped_actions = True, False, False
        self.budget = SendBudget()
        self._last_graph_check = -math.inf
        self.subscribers_ready = False
        self.flow_time = -math.inf
        self.sequence = 0
        self.env_steps, self.episodes = 0, 0
        self.returns: deque[float] = deque(maxlen=10)
        self.state = STATE_WARMUP
        self._status_clock = (time.monotonic(), 0)
        self.batch_size = p["batch_size"]
        self._batch = {  # one batch of steps, reused: filled by step(), sent by flush()
            "obs": np.zeros((self.batch_size, self.obs_dim), np.float32),
            "next_obs": np.zeros((self.batch_size, self.obs_dim), np.float32),
            "action": np.zeros((self.batch_size, self.action_dim), np.float32),
            "reward": np.zeros(self.batch_size, np.float32), "terminated": np.zeros(self.batch_size, bool),
            "truncated": np.zeros(self.batch_size, bool), "log_prob": np.zeros(self.batch_size, np.float32),
            "episode_id": np.zeros(self.batch_size, np.uint64)}
        self._n = 0  # steps pending in self._batch
        self._batch_msg, self._clock = TransitionBatch(), self.get_clock()
        self._episode_msg = EpisodeReturn(actor_id=self.actor_id, env_id=self.env_id, evaluation=False)
        self._pending_version = 0
        self.stop_event = threading.Event()

        self.batch_pub = self.create_publisher(TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS)
        self.status_pub = self.create_publisher(ActorStatus, topics.ACTOR_STATUS, topics.TELEMETRY_QOS)
        self.episode_pub = self.create_publisher(EpisodeReturn, topics.EPISODES, topics.TELEMETRY_QOS)
        self.create_subscription(PolicyWeights, topics.POLICY, self.on_weights, topics.LATCHED_QOS)
        self.create_subscription(FlowControl, topics.FLOW, self.on_flow, topics.LATCHED_QOS)
        self.create_timer(p["status_period"], self.publish_status)
        self.get_logger().info(f"{self.actor_id} on {self.env_id} (obs {self.obs_dim}, action {self.action_dim})")

    # --- policy: rebuilt from the message's spec, refused when it does not fit ---
    def on_weights(self, msg: PolicyWeights) -> None:
        """Executor thread: check and build the policy here, off the acting loop; hand it over."""
        try:
            spec = PolicySpec.from_json(msg.network_spec)
            if (spec.obs_dim, spec.action_dim) != (self.obs_dim, self.action_dim):
                raise WeightsError(f"policy is for obs {spec.obs_dim} / action {spec.action_dim}, "
                                   f"{self.env_id} has {self.obs_dim} / {self.action_dim}")
            tensors = msg_to_weights(msg)
            policy = PolicyActor(spec, seed=self.rng_seed + msg.version)  # never the one acting now
            policy.load_weights(tensors)
        except (ValueError, TypeError, KeyError) as e:  # WeightsError, JSON and shape errors
            self.weights_rejected += 1
            self.last_rejection = f"version {msg.version}: {e}"
            self.get_logger().error(f"refused weights {self.last_rejection}; keeping version {self.policy_version}")
            return
        self._policy_inbox = (policy, msg.version, spec.kind)
        self._wake.set()

    def on_flow(self, msg: FlowControl) -> None:
        """Executor thread: hand the grant over to the acting loop."""
        self._flow_inbox = (msg, time.monotonic())
        self._wake.set()

    def apply_messages(self) -> None:
        """Acting loop, between steps: take the newest policy and grant."""
        inbox = self._policy_inbox
        if inbox is not None and inbox[0] is not self.policy:
            policy, version, kind = inbox
            if kind == "gaussian" and self._n:  # PPO: a batch holds one policy version only
                self.flush()
            self.policy, self.policy_version = policy, version
            self._unclipped_actions = kind == "gaussian"
        inbox = self._flow_inbox
        if inbox is not None and inbox[0] is not self.flow:
            self.apply_flow(*inbox)

    def apply_flow(self, msg: FlowControl, received: float) -> None:
        """Turn the learner's grant into a fixed limit on this actor's sent steps. The limit is set here,
        once per message, so a stale or repeated grant can never let the actor run on unbounded."""
        self.flow, self.flow_time = msg, received
        self._random = msg.env_steps < msg.warmup_steps
        self._flow_open = msg.env_steps < msg.total_env_steps
        ids = list(msg.actor_ids)
        if self.actor_id in ids:
            i = ids.index(self.actor_id)
            self.budget.on_grant(msg.actor_last_sequence[i], msg.actor_steps_granted[i])
        else:  # not yet live at the learner: its heartbeat registers it
            self.budget.on_grant(None, 0)

    # --- flow control ---
    def refresh(self) -> None:
        """The checks that do not change from step to step, made every 10 ms and after each message, so
        the step loop tests one flag (a rosidl field read or rclpy.ok() costs microseconds)."""
        self.apply_messages()
        now = time.monotonic()
        if now - self._last_graph_check >= 0.1:  # a graph query
            self.subscribers_ready = self.batch_pub.get_subscription_count() >= self.params["min_subscribers"]
            self._last_graph_check = now
        flow = self.flow
        self._next_refresh = now + 0.01
        # subscribers_ready: e.g. the recorder matched, or its bag would miss the first batches.
        self._can_act = (flow is not None and now - self.flow_time <= self.params["flow_timeout"]
                         and self.policy is not None and self._flow_open and self.subscribers_ready)
        if not rclpy.ok():  # the context was shut down under us
            self.stop_event.set()

    def may_step(self) -> bool:
        return self._can_act and self.budget.allows(self._n)

    # --- acting ---
    def step(self) -> None:
        random = self._random
        a_norm, a_env, log_prob = self.policy.act(self.obs, random=random)
        next_obs, reward, terminated, truncated, _ = self.env.step(a_env)
        i, b = self._n, self._batch
        if i == 0:
            self._pending_version = 0 if random else self.policy_version
        b["obs"][i], b["next_obs"][i] = self.obs, next_obs
        # PPO's log-prob is of the unclipped sample; TD3 and SAC actions are inside the box already.
        b["action"][i] = self.policy.scale.to_env(a_norm) if self._unclipped_actions else a_env
        b["reward"][i], b["terminated"][i], b["truncated"][i] = reward, terminated, truncated
        b["log_prob"][i], b["episode_id"][i] = log_prob, self.episodes
        self._n = i + 1
        self.env_steps += 1
        self.episode_return += float(reward)
        self.episode_length += 1
        self.state = STATE_WARMUP if random else STATE_RUNNING
        if terminated or truncated:
            self.end_episode()
            self.obs, _ = self.env.reset()
        else:
            self.obs = next_obs
        if self._n >= self.batch_size:
            self.flush()

    def end_episode(self) -> None:
        msg = self._episode_msg  # reused: random warm-up episodes can end every few steps
        msg.header.stamp = self._clock.now().to_msg()
        msg.episode_id, msg.policy_version = self.episodes, self.policy_version
        msg.episode_return, msg.length, msg.actor_env_steps = self.episode_return, self.episode_length, self.env_steps
        self.episode_pub.publish(msg)
        self.returns.append(self.episode_return)
        self.episodes += 1
        self.episode_return, self.episode_length = 0.0, 0

    def flush(self) -> None:
        n = self._n
        if not n:
            return
        b = self._batch
        with_log_prob = self._pending_version and not math.isnan(b["log_prob"][0])
        t = Transitions(obs=b["obs"][:n], action=b["action"][:n], reward=b["reward"][:n], next_obs=b["next_obs"][:n],
                        terminated=b["terminated"][:n], truncated=b["truncated"][:n],
                        log_prob=b["log_prob"][:n] if with_log_prob else np.zeros(0, np.float32),
                        episode_id=b["episode_id"][:n])
        # Copies out of the reused arrays into the reused message; publish() serialises it at once.
        transitions_to_msg(t, self.actor_id, self.sequence, self._pending_version, self.env_id,
                           self._clock.now().to_msg(), msg=self._batch_msg)
        publish_with_retry(self.batch_pub, self._batch_msg, self.stop_event)
        self.budget.on_sent(self.sequence, n)
        self.sequence += 1
        self._n = 0

    def publish_status(self) -> None:
        now = time.monotonic()
        t0, s0 = self._status_clock
        self._status_clock = (now, self.env_steps)
        msg = ActorStatus()
        msg.header.stamp = self._clock.now().to_msg()
        msg.actor_id, msg.env_id, msg.state = self.actor_id, self.env_id, self.state
        msg.policy_version, msg.env_steps, msg.episodes = self.policy_version, self.env_steps, self.episodes
        msg.last_sequence = max(self.sequence - 1, 0)
        msg.env_steps_per_s = (self.env_steps - s0) / max(now - t0, 1e-9)
        msg.last_episode_return = self.returns[-1] if self.returns else math.nan
        msg.mean_episode_return = float(np.mean(self.returns)) if self.returns else math.nan
        msg.weights_rejected, msg.last_rejection = self.weights_rejected, self.last_rejection
        self.status_pub.publish(msg)

    def run(self, max_steps: int | None = None) -> tuple[int, float]:
        """The acting loop, on this thread; the executor (messages, status timer) spins on its own, so
        the loop never stops for it. max_steps: return after that many env steps (benchmarks).
        Returns the env steps taken and the seconds the loop ran (start and shutdown not counted)."""
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
        executor.add_node(self)
        self._spinning.set()
        spinner = threading.Thread(target=self._spin, args=(executor,), name="rswa-actor-executor", daemon=True)
        spinner.start()
        self.obs, _ = self.env.reset(seed=self.rng_seed)
        self.episode_return, self.episode_length = 0.0, 0
        steps_before, started = self.env_steps, time.perf_counter()
        try:
            while not self.stop_event.is_set():  # rclpy.ok() is in refresh()
                if max_steps is not None and self.env_steps >= max_steps:
                    break
                self.run_once()
            self.flush()
            return self.env_steps - steps_before, time.perf_counter() - started
        finally:
            self._spinning.clear()
            spinner.join(timeout=2.0)
            executor.remove_node(self)
            if max_steps is None:
                self.state = STATE_STOPPING
                self.publish_status()

    def _spin(self, executor) -> None:
        while rclpy.ok() and self._spinning.is_set():
            executor.spin_once(timeout_sec=0.1)

    def run_once(self) -> None:
        """One turn of the acting loop: a step when flow control allows one, else wait for messages."""
        if time.monotonic() >= self._next_refresh:
            self.refresh()
        if self.may_step():
            self.step()
        else:
            self.flush()  # a partial batch must not wait: the learner needs it to grant more
            if self.policy is not None and self.state != STATE_STOPPING:
                self.state = STATE_PAUSED
            self._wake.wait(0.1)  # messages set _wake; the timeout covers flow_timeout and the graph check
            self._wake.clear()
            self.refresh()


def publish_with_retry(publisher, msg, stop_event: threading.Event, timeout: float = 10.0) -> None:
    """publish() raises RCLError when a reliable writer's history is full; wait and retry, never drop."""
    from rclpy._rclpy_pybind11 import RCLError

    deadline = time.monotonic() + timeout
    while True:
        try:
            publisher.publish(msg)
            return
        except RCLError:
            if stop_event.is_set() or time.monotonic() > deadline:
                raise
            time.sleep(0.005)


def main(args=None) -> int:
    torch.set_num_threads(1)  # actors share cores with the learner; 2 threads each thrash OpenMP
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None

    def on_signal(signum, frame):
        if node is not None:
            node.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = ActorNode()
    except ValueError as e:  # EnvError included: a bad env id is one clear line
        print(f"rswa-actor: {e}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        steps, seconds = node.run()
        node.get_logger().info(f"{node.actor_id}: {steps} env steps in {seconds:.1f} s, "
                               f"{steps / max(seconds, 1e-9):.0f} steps/s including pauses")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
