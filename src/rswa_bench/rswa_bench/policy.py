"""`rswa bench policy`: observation-to-action latency of the policy node across processes over DDS.

This process plays the robot: it sends observations at a fixed rate (500 Hz by default) and times
each action that comes back. The policy node runs in its own process with a 2x256 TD3 policy of
HalfCheetah's sizes (obs 17, action 6). Every observation is different, and this process knows the
deterministic action for each, so each action that comes back is matched to the observation it
answers; a missing answer is counted. The node's safe action (all zeros, sent while it has no
observation yet) is not an answer, and is counted apart.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

OBS_DIM, ACTION_DIM = 17, 6


def main(rate_hz: float, seconds: float, log) -> dict:
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from rswa_core.config import load_config
    from rswa_core.run.export import save_policy
    from rswa_core.agents.factory import make_learner

    if rate_hz <= 0 or seconds <= 0:
        raise ValueError("--rate and --seconds must be > 0")
    cfg = load_config("default", {"network": {"hidden": [256, 256]}, "ensemble": {"k": 2}})
    learner = make_learner(cfg, OBS_DIM, ACTION_DIM, [-1.0] * ACTION_DIM, [1.0] * ACTION_DIM)
    workdir = tempfile.TemporaryDirectory()
    path = os.path.join(workdir.name, "policy.safetensors")
    save_policy(path, learner.spec, learner.policy_state(), {"env": "bench"})
    node_proc = subprocess.Popen([sys.executable, "-m", "rswa_actor.policy_node", "--ros-args",
                                  "-p", f"policy_file:={path}", "-p", "obs_topic:=bench/observation",
                                  "-p", "action_topic:=bench/action", "-p", "max_obs_age:=1.0",
                                  "-p", "autostart:=true"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                 text=True, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("bench_policy_robot")
    executor = EventsExecutor()  # as the policy node spins: the robot side's own overhead kept small
    executor.add_node(node)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    received: dict[int, float] = {}  # observation index -> when its action came back
    safe, unknown = [0], [0]
    answer_of: dict[bytes, int] = {}

    def on_action(msg) -> None:
        now = time.perf_counter()
        if not any(msg.data):
            safe[0] += 1
            return
        index = answer_of.get(np.asarray(msg.data, np.float32).round(4).tobytes())
        if index is None:
            unknown[0] += 1
        else:
            received.setdefault(index, now)

    node.create_subscription(Float64MultiArray, "bench/action", on_action, qos)
    pub = node.create_publisher(Float64MultiArray, "bench/observation", qos)
    try:
        deadline = time.monotonic() + 60
        while not (pub.get_subscription_count() and node.count_publishers("bench/action")):
            if node_proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the policy node did not come up: {node_proc.stderr.read()[-500:]}")
            executor.spin_once(timeout_sec=0.05)
        from rswa_core.acting.policy import PolicyActor

        actor = PolicyActor(learner.spec)
        actor.load_weights(learner.policy_state())
        rng = np.random.default_rng(0)
        count = int(rate_hz * seconds) + 1
        obs = rng.standard_normal((count + 5, OBS_DIM)).astype(np.float32)
        for i, o in enumerate(obs):
            answer_of[actor.act(o, deterministic=True)[1].astype(np.float32).round(4).tobytes()] = i
        observations = [Float64MultiArray(data=o.astype(float).tolist()) for o in obs]
        # Warm-up round trips, not timed. Each is sent again until answered: the node may match this
        # publisher later than this side matched it.
        for i in range(count, count + 5):
            resend = time.monotonic()
            while i not in received:
                if time.monotonic() > deadline:
                    raise RuntimeError("the policy node did not answer an observation within 60 s of its start")
                if time.monotonic() >= resend:
                    pub.publish(observations[i])
                    resend = time.monotonic() + 0.1
                executor.spin_once(timeout_sec=0.01)
        gc.collect()
        gc.freeze()  # as the policy node does: this process's own collections are not the node's latency
        period, sent = 1.0 / rate_hz, []
        start = time.perf_counter()
        next_tick = start
        while next_tick - start < seconds:
            while (now := time.perf_counter()) < next_tick:
                executor.spin_once(timeout_sec=next_tick - now)
            if len(sent) == count:
                break
            sent.append(time.perf_counter())
            pub.publish(observations[len(sent) - 1])
            next_tick += period
        end = time.monotonic() + 2
        while sum(i < len(sent) for i in received) < len(sent) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        node_proc.send_signal(signal.SIGINT)
        try:
            node_proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            node_proc.kill()
        workdir.cleanup()
    latencies = sorted((received[i] - s) * 1e3 for i, s in enumerate(sent) if i in received)
    achieved = len(sent) / (sent[-1] - sent[0]) if len(sent) > 1 else math.nan
    result = {"policy": "td3 2x256", "obs_dim": OBS_DIM, "action_dim": ACTION_DIM, "rate_hz": rate_hz,
              "achieved_send_hz": round(achieved, 1), "sent": len(sent), "answered": len(latencies),
              "unmatched_actions": unknown[0],
              "latency_ms_p50": round(statistics.median(latencies), 3) if latencies else None,
              "latency_ms_p99": round(latencies[int(0.99 * (len(latencies) - 1))], 3) if latencies else None,
              "latency_ms_max": round(latencies[-1], 3) if latencies else None,
              "answers_later_than_one_period": sum(x > period * 1e3 for x in latencies),
              "safe_actions_before_the_first_observation": safe[0]}
    log(f"{len(latencies)} of {len(sent)} observations answered at {achieved:.0f} Hz: p50 "
        f"{result['latency_ms_p50']} ms, p99 {result['latency_ms_p99']} ms, max {result['latency_ms_max']} ms")
    return result
