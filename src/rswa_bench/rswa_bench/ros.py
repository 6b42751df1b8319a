"""`rswa bench transport | actor | record`: DDS throughput into a learner-like subscriber, policy
broadcast latency, an actor node's env steps/s against the bare loop, and recorder throughput.
Each prints human lines to stderr and one JSON object last on stdout."""

from __future__ import annotations

import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time


OBS_DIM, ACTION_DIM = 17, 6  # HalfCheetah-v5


def _batch(n: int, seq: int, actor: str):
    from rswa_core.data.transitions import Transitions
    from rswa_ros.convert import transitions_to_msg

    return transitions_to_msg(Transitions.random(n, OBS_DIM, ACTION_DIM, seed=seq), actor, seq, 1, "HalfCheetah-v5")


def _trust(key_file: str):
    """(signer, verifier) of a bench process: key_file "-" is signing off."""
    from rswa_ros.signing import trust_from_params

    return trust_from_params("" if key_file == "-" else key_file, "bench")


def publisher_main(batch: int, seconds: float, actor: str, key_file: str = "-") -> None:
    """A publisher process: the same batch, new sequence numbers, as fast as DDS takes them; each
    one signed, as an actor signs, when key_file is given."""

    import rclpy

    from rswa_ros.node import publish_with_retry
    from rswa_msgs.msg import TransitionBatch

    from rswa_ros import topics

    rclpy.init()
    node = rclpy.create_node(f"bench_pub_{actor.replace('-', '_')}")
    pub = node.create_publisher(TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS)
    topics.wait_for_subscriber(pub, math.inf)
    msg, stop = _batch(batch, 0, actor), threading.Event()
    signer, _ = _trust(key_file)
    end, seq = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        msg.sequence = seq
        if signer is not None:
            signer.sign(msg, topics.TRANSITIONS)
        publish_with_retry(pub, msg, stop)
        seq += 1
    print(seq, flush=True)


def _spawn(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rswa_bench.ros", *args], stdout=subprocess.PIPE, text=True)


def transport(batch_sizes: list[int], publishers: list[int], seconds: float, log, signing=(False, True)) -> dict:
    """Each cell runs once per signing mode, back to back, so that on a drifting machine the signed and
    unsigned rates of a cell compare (signed_vs_unsigned)."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from rswa_msgs.msg import TransitionBatch

    from rswa_core.config import load_config
    from rswa_core.agents.factory import make_learner
    from rswa_ros import topics
    from rswa_ros.convert import msg_to_transitions

    rclpy.init()
    node = rclpy.create_node("bench_transport")
    executor = EventsExecutor()
    executor.add_node(node)
    from rswa_ros.signing import write_key

    received = {"steps": 0, "refused": 0}
    keydir = tempfile.TemporaryDirectory()
    key_file = str(write_key(os.path.join(keydir.name, "bench.key")))
    trust = {}

    def on_batch(msg):  # the learner's check, decode and validation: what a learner takes in
        if trust["verifier"].check(msg, topics.TRANSITIONS) is not None:
            received["refused"] += 1
            return
        received["steps"] += len(msg_to_transitions(msg, OBS_DIM, ACTION_DIM, "HalfCheetah-v5"))

    node.create_subscription(TransitionBatch, topics.TRANSITIONS, on_batch, topics.TRANSITIONS_QOS)
    result: dict = {"seconds": seconds, "obs_dim": OBS_DIM, "action_dim": ACTION_DIM, "runs": []}
    best = 0.0
    for n_pub in publishers:
        for batch in batch_sizes:
            rates = {}
            for signed in signing:
                rates[signed] = _transport_cell(n_pub, batch, seconds, key_file if signed else "-", executor,
                                                received, trust)
                result["runs"].append({"publishers": n_pub, "batch": batch, "signed": signed,
                                       "transitions_per_s": round(rates[signed]),
                                       "mb_per_s": round(rates[signed] * (2 * OBS_DIM + ACTION_DIM + 3) * 4 / 1e6, 1)})
                log(f"{n_pub} publisher(s), batch {batch}, {'signed' if signed else 'unsigned'}: "
                    f"{rates[signed]:,.0f} transitions/s into the subscriber")
                best = max(best, rates[signed]) if not signed else best
            if len(rates) == 2:
                result["runs"][-1]["signed_vs_unsigned"] = round(rates[True] / max(rates[False], 1e-9), 3)
    result["transitions_per_s"] = round(best)
    result["refused"] = received["refused"]  # a signed batch the subscriber refused: a bug, never the cost

    # Policy broadcast latency: the K=100 TD3 config's actor network, stamped at publish.
    cfg = load_config("td3-rswa")
    learner = make_learner(cfg, OBS_DIM, ACTION_DIM, [-1.0] * ACTION_DIM, [1.0] * ACTION_DIM)
    for signed in signing:
        latencies, size = _weights_latency(node, executor, learner, key_file if signed else "-")
        suffix = "_signed" if signed else ""
        result["weights_bytes"] = size
        result[f"weights_latency_ms_p50{suffix}"] = round(statistics.median(latencies), 3) if latencies else None
        result[f"weights_latency_ms_max{suffix}"] = round(max(latencies), 3) if latencies else None
        log(f"policy broadcast ({size / 1e3:.0f} kB safetensors), {'signed' if signed else 'unsigned'}: p50 "
            f"{result[f'weights_latency_ms_p50{suffix}']} ms over {len(latencies)} messages")
    if result.get("weights_latency_ms_p50_signed") is not None and result.get("weights_latency_ms_p50") is not None:
        result["signed_minus_unsigned_weights_latency_ms_p50"] = round(
            result["weights_latency_ms_p50_signed"] - result["weights_latency_ms_p50"], 3)
    node.destroy_node()
    rclpy.shutdown()
    keydir.cleanup()
    return result


def _transport_cell(n_pub: int, batch: int, seconds: float, key_file: str, executor, received: dict,
                    trust: dict) -> float:
    """Transitions/s that n_pub publisher processes get through to this process's subscriber."""
    trust["verifier"] = _trust(key_file)[1]
    procs = [_spawn(["pub", str(batch), str(seconds), f"bench-{i}", key_file]) for i in range(n_pub)]
    received["steps"] = 0
    start = None
    deadline = time.monotonic() + seconds + 20
    while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        if start is None and received["steps"]:
            start, base = time.monotonic(), received["steps"]
    elapsed = time.monotonic() - start if start else float("nan")
    for p in procs:
        p.wait()
    return (received["steps"] - base) / elapsed if start else 0.0


def _weights_latency(node, executor, learner, key_file: str) -> tuple[list[float], int]:
    """Publish-to-usable latencies of 20 policy broadcasts: the stamp is taken before signing, and
    the listener checks the signature and the checksum and parses, as an actor does."""
    from rswa_msgs.msg import PolicyWeights

    from rswa_core.acting.topic_spec import set_time_ns
    from rswa_ros import topics
    from rswa_ros.convert import weights_to_msg

    sub = _spawn(["weights", "20", key_file])
    pub = node.create_publisher(PolicyWeights, "rswa/bench_policy", topics.LATCHED_QOS)
    signer, _ = _trust(key_file)
    topics.wait_for_subscriber(pub, 10.0)
    time.sleep(0.5)  # discovery: the subscriber's side of the match
    size = 0
    for version in range(1, 21):
        msg = weights_to_msg(learner.policy_state(), version, 0, "td3", "rswa", learner.spec.to_json())
        set_time_ns(msg.header.stamp, time.time_ns())
        if signer is not None:
            signer.sign(msg, "rswa/bench_policy")
        pub.publish(msg)
        size = len(msg.safetensors)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    out, _ = sub.communicate(timeout=60)
    node.destroy_publisher(pub)
    return json.loads(out.strip().splitlines()[-1]), size


def weights_listener_main(count: int, key_file: str = "-") -> None:
    import rclpy

    from rswa_msgs.msg import PolicyWeights

    from rswa_ros import topics
    from rswa_ros.convert import msg_to_weights

    rclpy.init()
    node = rclpy.create_node("bench_weights_listener")
    latencies: list[float] = []
    _, verifier = _trust(key_file)

    def on_weights(msg):
        if verifier.check(msg, "rswa/bench_policy") is not None:
            return
        msg_to_weights(msg)  # checksum and parse: what an actor does before it can act
        latencies.append((time.time_ns() - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)) / 1e6)

    node.create_subscription(PolicyWeights, "rswa/bench_policy", on_weights, topics.LATCHED_QOS)
    end = time.monotonic() + 40
    while len(latencies) < count and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps(latencies[1:]))  # the first may be the latched one from before the clock started


def actor(env_id: str, steps: int, log, repeats: int = 9) -> dict:
    """Env steps/s of the real actor node against the same work without it, in two pairs that take the
    same actions: uniform random actions (warm-up; the bare env loop) and the policy (env + numpy
    policy). The four loops run interleaved, `repeats` times, so drift on a shared machine hits all
    of them; the medians are compared."""
    import rclpy
    import torch

    from rswa_actor.actor_node import ActorNode
    from rswa_core.acting.envs import make_env
    from rswa_msgs.msg import FlowControl

    from rswa_core.acting.policy import PolicyActor
    from rswa_core.config import load_config
    from rswa_core.agents.factory import make_learner
    from rswa_ros import topics
    from rswa_ros.convert import weights_to_msg

    torch.set_num_threads(1)
    env = make_env(env_id, 0)
    cfg = load_config("default")
    learner = make_learner(cfg, env.observation_space.shape[0], env.action_space.shape[0], env.action_space.low,
                           env.action_space.high)
    policy = PolicyActor(learner.spec, seed=0)
    policy.load_weights(learner.policy_state())

    def loop(random: bool) -> float:
        obs, _ = env.reset(seed=0)
        start = time.perf_counter()
        for _ in range(steps):
            obs, _, term, trunc, _ = env.step(policy.act(obs, random=random)[1])
            if term or trunc:
                obs, _ = env.reset()
        return steps / (time.perf_counter() - start)

    rclpy.init(args=["--ros-args", "-p", f"env:={env_id}", "-p", "actor_id:=bench", "-p", "flow_timeout:=1e9"])
    node = ActorNode(threading.Event())
    node.on_weights(weights_to_msg(learner.policy_state(), 1, 0, "td3", "rswa", learner.spec.to_json()))
    sink = _spawn(["sink"])  # a real subscriber, so every batch really goes out
    topics.wait_for_subscriber(node.batch_pub, math.inf)

    def node_loop(random: bool) -> float:
        node.on_flow(FlowControl(env_steps=0, env_steps_allowed=10**12, warmup_steps=10**12 if random else 0,
                                 total_env_steps=10**12, actor_ids=["bench"], actor_last_sequence=[-1],
                                 actor_steps_granted=[10**12]))
        taken, seconds = node.run(max_steps=steps)  # the real loop, executor thread included
        return taken / seconds  # the loop alone, as loop() times it: not the thread start and join

    runs = {"bare_env": [], "actor_node_random": [], "env_with_policy": [], "actor_node_policy": []}
    for _ in range(repeats):
        runs["bare_env"].append(loop(True))
        runs["actor_node_random"].append(node_loop(True))
        runs["env_with_policy"].append(loop(False))
        runs["actor_node_policy"].append(node_loop(False))
    sink.kill()
    node.destroy_node()
    rclpy.shutdown()
    med = {k: statistics.median(v) for k, v in runs.items()}
    loss_random = 1 - med["actor_node_random"] / med["bare_env"]
    loss_policy = 1 - med["actor_node_policy"] / med["env_with_policy"]
    log(f"{env_id}, medians of {repeats}: bare env {med['bare_env']:,.0f} steps/s, actor node (random actions) "
        f"{med['actor_node_random']:,.0f} ({loss_random:.1%} below); env + policy {med['env_with_policy']:,.0f}, "
        f"actor node (policy) {med['actor_node_policy']:,.0f} ({loss_policy:.1%} below)")
    return {"env": env_id, "steps": steps, "repeats": repeats,
            **{f"{k}_steps_per_s": round(v) for k, v in med.items()},
            "runs_steps_per_s": {k: [round(x) for x in v] for k, v in runs.items()},
            "actor_node_overhead_us_per_step": round(1e6 / med["actor_node_random"] - 1e6 / med["bare_env"], 1),
            "actor_node_loss_vs_bare_env": round(loss_random, 4),
            "actor_node_loss_vs_env_with_policy": round(loss_policy, 4)}

def sink_main() -> None:
    """A subscriber that takes every batch and keeps none, until it is stopped."""
    import rclpy

    from rswa_msgs.msg import TransitionBatch

    from rswa_ros import topics

    rclpy.init()
    node = rclpy.create_node("bench_sink")
    node.create_subscription(TransitionBatch, topics.TRANSITIONS, lambda m: None, topics.TRANSITIONS_QOS)
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)


def record(seconds: float, batch: int, log) -> dict:
    """Recorder throughput: publishers flood transitions; the real recorder node writes the bag."""
    from rswa_recorder.bag import ReadReport, read_messages

    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, "bag")
        rec = subprocess.Popen([sys.executable, "-m", "rswa_recorder.recorder_node", "--ros-args", "-p",
                                f"bag:={bag}", "-p", "topics:=['rswa/transitions']"], stdout=subprocess.PIPE, text=True)
        rec.stdout.readline()  # "ready"
        pub = _spawn(["pub", str(batch), str(seconds), "bench-rec", "-"])
        sent = int(pub.communicate(timeout=seconds + 60)[0].strip())
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=60)
        report = ReadReport()
        recorded = sum(1 for _ in read_messages(bag, report=report))
        size = sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag))
    rate = recorded * batch / seconds
    log(f"recorder: {recorded} of {sent} batches of {batch} written in a {seconds:.0f} s flood: {rate:,.0f} "
        f"transitions/s, {size / seconds / 1e6:.1f} MB/s on disk (zstd)")
    return {"batch": batch, "batches_sent": sent, "batches_recorded": recorded,
            "record_transitions_per_s": round(rate), "disk_mb_per_s": round(size / seconds / 1e6, 2)}


if __name__ == "__main__":  # helper processes of the benchmarks
    role = sys.argv[1]
    if role == "pub":
        publisher_main(int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], sys.argv[5])
    elif role == "weights":
        weights_listener_main(int(sys.argv[2]), sys.argv[3])
    elif role == "sink":
        sink_main()
