"""Failures with real processes: SIGKILLed actors and learners, crafted weights, floods."""

from __future__ import annotations

import array
import json
import os
import pickle
import signal
import time

import psutil
import pytest
from rswa_ros.node import RCLError
from helpers import learner_params, rswa_train, spin_until, start_node, stats_records, stop, wait_for
from rswa_core.run.run_dir import CHECKPOINT, STATS
from rswa_core.run.checkpoint import STATE_FILE

pytestmark = pytest.mark.process  # real processes over real DDS


def rss_bytes(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


def subscribe_all(node):
    from rswa_ros import topics
    from rswa_msgs.msg import ActorStatus, LearnerStats

    seen = {"stats": [], "status": {}, "heartbeats": []}

    def on_status(msg):
        seen["status"][msg.actor_id] = msg
        seen["heartbeats"].append(msg)

    node.create_subscription(LearnerStats, topics.STATS, seen["stats"].append, topics.TELEMETRY_QOS)
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, on_status, topics.TELEMETRY_QOS)
    return seen


def test_killed_actor_is_noticed_and_replaced(ros_env, tmp_path, listener):
    node, executor = listener
    seen = subscribe_all(node)
    params = learner_params(tmp_path / "run") + ["heartbeat_timeout:=3.0"]
    learner = start_node("rswa_learner.learner_node", params, ros_env, tmp_path / "learner.log")
    a = start_node("rswa_actor.actor_node", ["actor_id:=a"], ros_env, tmp_path / "a.log")
    b = start_node("rswa_actor.actor_node", ["actor_id:=b", "seed:=1"], ros_env, tmp_path / "b.log")
    c = None
    try:
        spin_until(executor, lambda: seen["stats"] and seen["stats"][-1].num_actors == 2
                   and seen["stats"][-1].update_step > 200, 90, "two actors training")
        os.killpg(a.pid, signal.SIGKILL)
        spin_until(executor, lambda: seen["stats"][-1].num_actors == 1, 20, "the learner to notice the dead actor")
        noticed = seen["stats"][-1].update_step
        spin_until(executor, lambda: seen["stats"][-1].update_step > noticed + 200, 60,
                   "training to go on with one actor (no flow-control deadlock)")
        version_at_join = seen["stats"][-1].policy_version
        c = start_node("rswa_actor.actor_node", ["actor_id:=c", "seed:=2"], ros_env, tmp_path / "c.log")
        # The replacement starts from the learner's current policy (latched), not from version 1. Its
        # status is up to status_period old, so it is compared with the version when it started.
        spin_until(executor, lambda: "c" in seen["status"] and seen["status"]["c"].policy_version >= version_at_join
                   and seen["stats"][-1].num_actors == 2, 60, "the replacement to join with the current policy")
    finally:
        stop(*(p for p in (a, b, c, learner) if p is not None))


def test_an_actor_restarted_under_its_own_id_rejoins_and_its_old_start_is_refused(ros_env, tmp_path, listener):
    """SIGKILL an actor and start it again under the same id: the learner accepts the new start from
    its sequence 0, and every transition once (the recorder's bag holds just what the learner
    accepted). The bag's batches, replayed into the learner, are all refused: the old start's as
    stale_incarnation, the new one's as duplicates."""
    import subprocess
    import sys

    from rswa_core.run.run_dir import read_summary
    from rswa_msgs.msg import TransitionBatch
    from rswa_recorder.bag import read_messages
    from rswa_recorder.bag_io import bag_info, decode
    from rswa_ros.topics import TRANSITIONS, qualified

    node, executor = listener
    seen = subscribe_all(node)
    out, bag = tmp_path / "run", tmp_path / "bag"
    learner = start_node("rswa_learner.learner_node", learner_params(out), ros_env, tmp_path / "learner.log")
    recorder = start_node("rswa_recorder.recorder_node", [f"bag:={bag}"], ros_env, tmp_path / "recorder.log")
    actor = ["actor_id:=a", "min_subscribers:=2"]  # learner and recorder matched before its first batch
    first = start_node("rswa_actor.actor_node", actor, ros_env, tmp_path / "first.log")
    second = None
    try:
        spin_until(executor, lambda: seen["stats"] and seen["stats"][-1].env_steps >= 600 and "a" in seen["status"],
                   90, "the first start training and its status heard")
        first_incarnation = seen["status"]["a"].incarnation
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
        killed_at = seen["stats"][-1].env_steps
        second = start_node("rswa_actor.actor_node", [*actor, "seed:=1"], ros_env, tmp_path / "second.log")
        spin_until(executor, lambda: seen["status"]["a"].incarnation > first_incarnation
                   and seen["stats"][-1].env_steps >= killed_at + 600, 90, "the second start accepted")
        stop(second)
        stop(recorder)
        batches = [decode(m.data, TransitionBatch) for m in read_messages(bag, {qualified(TRANSITIONS)})]
        starts = {b.incarnation for b in batches}
        assert len(starts) == 2 and first_incarnation in starts, starts
        keys = [(b.incarnation, b.sequence) for b in batches]
        assert len(set(keys)) == len(keys), "no batch twice in the bag"
        assert [b.sequence for b in batches if b.incarnation != first_incarnation][0] == 0, "rejoined from 0"
        recorded = sum(b.num_steps for b in batches)
        assert bag_info(bag)["incarnations"] == {"a": 2}
        wait_for(lambda: stats_records(out)[-1]["env_steps"] == recorded, 30,
                 f"the learner to have accepted the bag's {recorded} transitions", learner)
        replay = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "replay", str(bag), "--topics",
                                 qualified(TRANSITIONS), "--rate", "20"], env=ros_env, capture_output=True, text=True,
                                timeout=120)
        assert replay.returncode == 0, replay.stdout + replay.stderr
        old = sum(b.incarnation == first_incarnation for b in batches)
        expected = {"stale_incarnation": old, "duplicate_or_stale_sequence": len(batches) - old}
        wait_for(lambda: stats_records(out)[-1].get("rejected") == expected, 30,
                 f"the replayed batches refused as {expected}", learner)
    finally:
        stop(*(p for p in (first, second, recorder, learner) if p is not None))
    summary = read_summary(out)
    assert summary["env_steps"] == recorded and summary["transport"]["rejoined"] == 1, summary["transport"]
    assert summary["transport"]["sequence_gaps"] == 0
    assert summary["transport"]["actors"] == {"a": recorded}, "both starts' steps, under the one id"


def test_killed_learner_pauses_actors_and_resumes(ros_env, tmp_path, listener):
    from rswa_msgs.msg import ActorStatus

    node, executor = listener
    seen = subscribe_all(node)
    out = tmp_path / "run"
    learner = start_node("rswa_learner.learner_node", learner_params(out) + ["checkpoint_every:=100"], ros_env,
                         tmp_path / "learner.log")
    actor = start_node("rswa_actor.actor_node", ["actor_id:=a", "flow_timeout:=2.0"], ros_env, tmp_path / "a.log")
    restarted = None
    try:
        spin_until(executor, lambda: seen["stats"] and seen["stats"][-1].update_step >= 350, 90, "350 updates")
        os.killpg(learner.pid, signal.SIGKILL)
        learner.wait()
        # Under flow control the actor pauses now and then anyway; what counts is the heartbeats sent
        # after its flow_timeout (2 s, plus 0.5 s for the step in hand) ran out since the kill.
        killed_at = time.time()

        def after_timeout():
            return [h for h in seen["heartbeats"] if h.actor_id == "a"
                    and h.header.stamp.sec + h.header.stamp.nanosec * 1e-9 >= killed_at + 2.5]

        spin_until(executor, lambda: len(after_timeout()) >= 4, 30, "4 heartbeats after the flow timeout")
        late = after_timeout()
        assert all(h.state == ActorStatus.STATE_PAUSED for h in late), "no learner: the actor pauses"
        steps_paused, kept_version = late[0].env_steps, late[0].policy_version
        assert [h.env_steps for h in late] == [steps_paused] * len(late), \
            "a paused actor takes no steps, so queues nothing"
        assert seen["status"]["a"].policy_version == kept_version > 1, "it keeps its last policy"
        # SIGKILL left no chance for a checkpoint on the way out: this one is periodic (every 100 env
        # steps). Batches arrive 64 steps at a time, about one per 64 updates, so the newest can be
        # up to ~128 updates older than the kill.
        meta = json.loads((out / CHECKPOINT / STATE_FILE).read_text())["meta"]
        assert meta["update_step"] >= 150 and meta["env_steps"] >= meta["update_step"] + 300

        restarted = start_node("rswa_learner.learner_node", [f"resume:={out}"], ros_env,
                               tmp_path / "learner2.log")
        before = len(seen["stats"])
        # Its state flips between running and paused by flow control; its step count is what tells.
        try:
            spin_until(executor, lambda: len(seen["stats"]) > before + 2
                       and seen["status"]["a"].env_steps > steps_paused + 100, 90,
                       "the actor to feed the resumed learner")
        except AssertionError as e:
            raise AssertionError(f"{e}: stats {len(seen['stats'])} (before {before}), actor steps "
                                 f"{seen['status']['a'].env_steps} (paused at {steps_paused}), "
                                 f"state {seen['status']['a'].state}") from None
        resumed = seen["stats"][before:]
        assert min(s.update_step for s in resumed) >= meta["update_step"], "no counter went back"
        spin_until(executor, lambda: seen["stats"][-1].update_step > meta["update_step"] + 100, 60,
                   "updates to continue after the resume")
    finally:
        stop(*(p for p in (actor, restarted, learner) if p is not None))


def test_actor_refuses_crafted_weights(ros_env, tmp_path, listener):
    from rswa_core.config import load_config
    from rswa_core.agents.factory import make_learner
    from rswa_ros import topics
    from rswa_ros.convert import weights_checksum, weights_to_msg
    from rswa_msgs.msg import PolicyWeights

    node, executor = listener
    seen = subscribe_all(node)
    pub = node.create_publisher(PolicyWeights, topics.POLICY, topics.LATCHED_QOS)
    actor = start_node("rswa_actor.actor_node", ["actor_id:=a"], ros_env, tmp_path / "a.log")
    try:
        spin_until(executor, lambda: "a" in seen["status"], 60, "the actor's heartbeat")
        cfg = load_config("default", {"algo": "td3", "network": {"hidden": [16]}})
        good = make_learner(cfg, 4, 1, [-3.0], [3.0])
        foreign = make_learner(cfg, 9, 2, [-1.0, -1.0], [1.0, 1.0])

        bad_checksum = weights_to_msg(good.policy_state(), 1, 0, "td3", "rswa", good.spec.to_json())
        bad_checksum.checksum = "sha256:" + "0" * 64
        wrong_spec = weights_to_msg(foreign.policy_state(), 2, 0, "td3", "rswa", foreign.spec.to_json())

        class Exploit:
            def __reduce__(self):
                return (os.system, (f"touch {tmp_path / 'pwned'}",))

        payload = pickle.dumps({"net.0.weight": Exploit()})
        pickled = weights_to_msg(good.policy_state(), 3, 0, "td3", "rswa", good.spec.to_json())
        pickled.safetensors = array.array("B", payload)
        pickled.checksum = weights_checksum(payload)  # a valid checksum: only the format check can stop it
        for i, msg in enumerate((bad_checksum, wrong_spec, pickled)):
            pub.publish(msg)
            spin_until(executor, lambda: seen["status"]["a"].weights_rejected >= i + 1, 20, f"rejection {i + 1}")
        status = seen["status"]["a"]
        assert status.weights_rejected == 3 and status.policy_version == 0
        assert "not valid safetensors" in status.last_rejection
        assert not (tmp_path / "pwned").exists(), "the pickle was never loaded"
        log = (tmp_path / "a.log").read_text()
        assert "checksum mismatch" in log and "obs 9 / action 2" in log
    finally:
        stop(actor)


def test_flood_cannot_stop_training(ros_env, tmp_path, listener):
    from rswa_ros import topics
    from rswa_core.data.transitions import Transitions
    from rswa_ros.convert import transitions_to_msg
    from rswa_msgs.msg import TransitionBatch

    node, executor = listener
    seen = subscribe_all(node)
    params = learner_params(tmp_path / "run") + ["overrides:=['replay_size=20000','network.hidden=[64,64]',"
                                                 "'ensemble.k=3','warmup_steps=300','total_env_steps=1000000']"]
    learner = start_node("rswa_learner.learner_node", params, ros_env, tmp_path / "learner.log")
    actor = start_node("rswa_actor.actor_node", ["actor_id:=a"], ros_env, tmp_path / "a.log")
    pub = node.create_publisher(TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS)
    try:
        spin_until(executor, lambda: seen["stats"] and seen["stats"][-1].update_step > 100, 90, "training")
        rss_before = rss_bytes(learner.pid)
        n = 256
        valid = Transitions.random(n, 4, 1, seed=0)
        valid.action[:], valid.reward[:] = 0.0, 0.0
        start_update = seen["stats"][-1].update_step
        end = time.monotonic() + 10
        seq = refused = 0
        while time.monotonic() < end:
            msg = transitions_to_msg(valid, "intruder", seq, 1, "InvertedPendulum-v5")
            if seq % 2:
                msg.reward = array.array("f", [float("nan")] * n)  # malformed half of the flood
            try:
                pub.publish(msg)
            except RCLError:  # the flooder's reliable history is full of unacknowledged batches: back-pressure
                refused += 1
            seq += 1
            executor.spin_once(timeout_sec=0.0)
        assert refused < seq // 2, f"the flooder's writer refused {refused} of {seq}: no flood reached the learner"
        spin_until(executor, lambda: seen["stats"][-1].update_step > start_update + 300, 60,
                   "updates to continue after the flood")
        rss_after = rss_bytes(learner.pid)
        # A flooder outruns the reliable KEEP_LAST history, so DDS drops part of its flood (seen as
        # sequence gaps) or refuses it at the flooder's writer; of what arrives, the malformed half is
        # rejected and counted.
        last = seen["stats"][-1]
        assert last.batches_rejected >= 500 and last.sequence_gaps > 0, last
        assert seen["stats"][-1].replay_size <= 20000, "the replay buffer's capacity bounds the memory"
        assert rss_after - rss_before < 400 * 2**20, (rss_before, rss_after)
        assert learner.poll() is None
    finally:
        stop(actor, learner)


def test_training_through_a_fast_dds_discovery_server(ros_env, tmp_path):
    """Networks without multicast: every node finds the others through the discovery server."""
    import subprocess

    from rswa_runner.placement import DISCOVERY_SERVER_PORT, discovery_server_command, node_command

    port = DISCOVERY_SERVER_PORT + int(ros_env["ROS_DOMAIN_ID"])
    cmd, extra_env = node_command(discovery_server_command("127.0.0.1", port))  # as `rswa train --ray` starts it
    server = subprocess.Popen(cmd, env={**ros_env, **extra_env}, stdout=open(tmp_path / "server.log", "w"),
                              stderr=subprocess.STDOUT, start_new_session=True)
    # Up when it listens on its port (it binds it after it started).
    wait_for(lambda: server.poll() is not None or any(
        c.laddr and c.laddr.port == port for c in psutil.net_connections("udp")), 30, "the discovery server")
    assert server.poll() is None, (tmp_path / "server.log").read_text()
    env = {**ros_env, "ROS_DISCOVERY_SERVER": f"127.0.0.1:{port}"}
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")
    out = tmp_path / "run"
    learner = start_node("rswa_learner.learner_node", learner_params(out), env, tmp_path / "learner.log")
    actor = start_node("rswa_actor.actor_node", ["actor_id:=a"], env, tmp_path / "a.log")
    try:
        wait_for(lambda: any(r["update_step"] > 200 and r["num_actors"] == 1 for r in stats_records(out)), 90,
                 "training through the discovery server", learner)
    finally:
        stop(actor, learner)
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


def test_killed_launcher_takes_its_nodes_with_it(ros_env, tmp_path):
    """SIGKILL of `rswa train` (no chance to clean up) must not leave learner, actor or recorder running."""
    import psutil


    out = tmp_path / "run"
    proc = rswa_train(ros_env, out, steps=100_000, actors=1)
    nodes = []
    try:
        wait_for(lambda: (out / STATS).exists(), 120, "the learner's first stats", proc)
        nodes = psutil.Process(proc.pid).children()
        assert len(nodes) == 3, [n.cmdline() for n in nodes]  # recorder, learner, actor
        proc.kill()
        proc.wait(timeout=10)
        gone, alive = psutil.wait_procs(nodes, timeout=15)
        assert not alive, f"left running: {[n.cmdline()[:4] for n in alive]}"
    finally:
        for n in nodes:
            if n.is_running():
                n.kill()
