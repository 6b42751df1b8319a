"""Runs recorded to rosbag2 MCAP bags, read back with the independent rosbags library,
replayed, repaired after a SIGKILL, and bad bags refused with one clear line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers import finish, result_line, ros_environment, rswa_train, start_node, stop, wait_for
from rswa_core.run.run_dir import BAG, CHECKPOINT, read_summary

pytestmark = pytest.mark.process  # real processes over real DDS

TRANSITIONS = "/rswa/transitions"


def rows_by_key(obs, reward, next_obs, terminated, action):
    """Transitions keyed by their exact bytes (obs, reward, next_obs, terminated), each with its action:
    two actors' batches may interleave differently at the learner and at the recorder, but every
    transition must be there, bit for bit. Actions stay out of the key: the learner stores them
    normalised, so they come back only to within rounding."""
    table = np.concatenate([obs, reward[:, None], next_obs, terminated[:, None]], 1).astype(np.float32)
    keys = [row.tobytes() for row in table]
    order = sorted(range(len(keys)), key=keys.__getitem__)
    return [keys[i] for i in order], np.asarray(action)[order]


def rosbags_transitions(bag: Path):
    """Read with rosbags: its rosbag2 reader, its CDR deserialiser, types from the bag's own schemas."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    with Reader(bag) as reader:
        types = {}
        for conn in reader.connections:
            types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        store.register(types)
        conns = [c for c in reader.connections if c.topic == TRANSITIONS]
        assert conns, [c.topic for c in reader.connections]
        parts = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
        count = 0
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            n, od, ad = msg.num_steps, msg.obs_dim, msg.action_dim
            parts["obs"].append(np.asarray(msg.obs).reshape(n, od))
            parts["action"].append(np.asarray(msg.action).reshape(n, ad))
            parts["reward"].append(np.asarray(msg.reward))
            parts["next_obs"].append(np.asarray(msg.next_obs).reshape(n, od))
            parts["terminated"].append(np.asarray(msg.terminated, np.float32))
            count += 1
        return count, {k: np.concatenate(v) for k, v in parts.items()}


WARMUP_RUN_STEPS = 1500


@pytest.fixture(scope="module")
def warmup_run(tmp_path_factory):
    """A recorded run that is all warm-up (nothing in its replay overwritten), read by two tests."""
    out = tmp_path_factory.mktemp("warmup") / "run"
    finish(rswa_train(ros_environment(out.parent / "ros_log"), out, steps=WARMUP_RUN_STEPS, actors=2,
                      extra=[f"warmup_steps={WARMUP_RUN_STEPS}"], save_replay=True))
    return out


def test_recorded_run_matches_what_the_learner_received(warmup_run):
    out = warmup_run
    bag = out / BAG
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] >= 5 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag_0.mcap"] and meta["files"][0]["path"] == "bag_0.mcap"
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    for t in topics.values():
        assert t["topic_metadata"]["serialization_format"] == "cdr"
        assert t["topic_metadata"]["type"].startswith("rswa_msgs/msg/")
        assert yaml.safe_load(t["topic_metadata"]["offered_qos_profiles"])[0]["reliability"] == "reliable"
    assert meta["message_count"] == sum(t["message_count"] for t in topics.values())

    batches, bag_data = rosbags_transitions(bag)
    assert batches == topics[TRANSITIONS]["message_count"]
    summary = read_summary(out)
    assert batches == summary["transport"]["batches_accepted"]
    assert len(bag_data["reward"]) == summary["env_steps"] == WARMUP_RUN_STEPS

    # What the learner received is what its replay buffer holds (all warm-up: nothing overwritten).
    from rswa_core.acting.envs import make_env
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_core.agents.networks import ActionScale

    state, _ = load_checkpoint(out / CHECKPOINT)
    replay = state["replay"]["arrays"]
    space = make_env("InvertedPendulum-v5").action_space
    # The learner stores actions normalised; map back to the env units the bag holds.
    action_env = ActionScale(space.low, space.high).to_env(replay["action"])
    learner_keys, learner_actions = rows_by_key(replay["obs"], replay["reward"], replay["next_obs"],
                                                replay["terminated"], action_env)
    bag_keys, bag_actions = rows_by_key(bag_data["obs"], bag_data["reward"], bag_data["next_obs"],
                                        bag_data["terminated"], bag_data["action"])
    assert learner_keys == bag_keys
    np.testing.assert_allclose(learner_actions, bag_actions, rtol=0, atol=1e-6)


def test_learner_seeded_from_bag_holds_the_recorded_transitions(warmup_run, ros_env, tmp_path):
    out = warmup_run
    _, bag_data = rosbags_transitions(out / BAG)

    seeded = tmp_path / "seeded"
    learner = start_node("rswa_learner.learner_node",
                         [f"out:={seeded}", "save_replay:=true",
                          f"overrides:=['seed_from={out / BAG}','total_env_steps=10','warmup_steps=10',"
                          "'network.hidden=[16]','ensemble.k=2']"],
                         ros_env, tmp_path / "learner.log")
    wait_for(lambda: "seeded the replay buffer" in (tmp_path / "learner.log").read_text(), 60, "seeding", learner)
    stop(learner)
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_core.agents.networks import ActionScale
    from rswa_core.acting.envs import make_env

    state, _ = load_checkpoint(seeded / CHECKPOINT)
    replay = state["replay"]["arrays"]
    space = make_env("InvertedPendulum-v5").action_space
    action_env = ActionScale(space.low, space.high).to_env(replay["action"])
    assert len(replay["reward"]) == len(bag_data["reward"]) == WARMUP_RUN_STEPS
    np.testing.assert_array_equal(replay["obs"], bag_data["obs"])
    np.testing.assert_array_equal(replay["next_obs"], bag_data["next_obs"])
    np.testing.assert_array_equal(replay["reward"], bag_data["reward"])
    np.testing.assert_array_equal(replay["terminated"], bag_data["terminated"])
    np.testing.assert_allclose(action_env, bag_data["action"], rtol=0, atol=1e-6)
    assert f"{WARMUP_RUN_STEPS} transitions" in (tmp_path / "learner.log").read_text()


def test_sigkill_recorder_then_reindex(ros_env, tmp_path):
    from rswa_recorder.bag import ReadReport, read_messages

    bag = tmp_path / "bag"
    learner = start_node("rswa_learner.learner_node",
                         [f"out:={tmp_path / 'run'}", "overrides:=['warmup_steps=100000','total_env_steps=100000']"],
                         ros_env, tmp_path / "learner.log")
    recorder = start_node("rswa_recorder.recorder_node", [f"bag:={bag}"], ros_env, tmp_path / "recorder.log")
    actor = start_node("rswa_actor.actor_node", ["min_subscribers:=2", "batch_size:=32"], ros_env,
                       tmp_path / "actor.log")
    try:
        wait_for(lambda: (bag / "bag_0.mcap").exists() and (bag / "bag_0.mcap").stat().st_size > 600_000, 120,
                 "600 kB in the bag", recorder)
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait()
    finally:
        stop(actor, learner)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 0, "a killed writer leaves the metadata of its start"
    report = ReadReport()
    recovered = list(read_messages(bag, report=report))
    assert report.truncated and len(recovered) > 50
    sequences = [m for m in recovered if m.topic == TRANSITIONS]
    assert sequences, "complete chunks hold transitions"

    result = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bag", "reindex", str(bag)], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "repaired" in result.stdout, result.stdout + result.stderr
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(recovered)
    batches, data = rosbags_transitions(bag)  # the independent reader accepts the repaired bag
    assert batches == len(sequences)


def test_replay_republishes_at_rate(ros_env, tmp_path):
    from rswa_recorder.bag import BagWriter, qos_yaml
    from rswa_core.data.transitions import Transitions
    from rswa_ros.convert import transitions_to_msg
    from rclpy.serialization import serialize_message

    bag = tmp_path / "bag"
    w = BagWriter(bag)
    w.add_topic(TRANSITIONS, "rswa_msgs/msg/TransitionBatch", qos_yaml(True, False, 64))
    t0 = time.time_ns()
    for i in range(21):  # 20 intervals of 0.1 s: 2 s recorded
        n = 2
        t = Transitions(obs=np.full((n, 4), i, np.float32), action=np.zeros((n, 1), np.float32),
                        reward=np.zeros(n, np.float32), next_obs=np.zeros((n, 4), np.float32),
                        terminated=np.zeros(n, bool), truncated=np.zeros(n, bool),
                        log_prob=np.zeros(0, np.float32), episode_id=np.zeros(n, np.uint64))
        w.write(TRANSITIONS, serialize_message(transitions_to_msg(t, "a", i, 1, "InvertedPendulum-v5")),
                t0 + i * 100_000_000)
    w.close()
    listener = subprocess.Popen([sys.executable, str(Path(__file__).parent / "helpers" / "count_topic.py"),
                                 "21", "30"], env=ros_env, stdout=subprocess.PIPE, text=True)
    # Its start (rclpy's re-exec, imports) took over 2 s in a cold fresh clone: wait for it, not a fixed time.
    assert listener.stdout.readline().strip() == "ready"
    # No pause here: replay itself waits for the subscriber and for its first acknowledgement.
    player = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "replay", str(bag), "--rate", "2"],
                            env=ros_env, capture_output=True, text=True, timeout=120)
    assert player.returncode == 0, player.stderr
    assert f"replayed 21 messages from {bag}\n" in player.stdout, player.stdout  # all acknowledged, none waited out
    result = json.loads(result_line(listener, 40))
    assert result["count"] == 21 and result["first_obs"] == list(range(21))
    # 2 s of bag at rate 2: 19 intervals of 0.05 s from the second message to the last.
    assert result["span_s"] == pytest.approx(0.95, abs=0.25)


@pytest.mark.parametrize("make, message", [
    (lambda d: (d / "x.mcap").write_bytes(b"not an mcap file at all"), "not an MCAP file"),
    (lambda d: None, "no metadata.yaml and no .mcap files"),
])
def test_bad_bags_give_one_line(tmp_path, make, message, ros_env):
    bag = tmp_path / "bag"
    bag.mkdir()
    make(bag)
    result = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bag", "info", str(bag)], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and message in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_foreign_schema_and_other_env_are_refused(tmp_path, ros_env):
    from rswa_recorder.bag import BagWriter, qos_yaml
    from rswa_core.data.transitions import Transitions
    from rswa_ros.convert import transitions_to_msg
    from rclpy.serialization import serialize_message

    bag = tmp_path / "bag"
    w = BagWriter(bag)
    w.add_topic(TRANSITIONS, "rswa_msgs/msg/TransitionBatch", qos_yaml(True, False, 64))
    t = Transitions(obs=np.zeros((3, 17), np.float32), action=np.zeros((3, 6), np.float32),
                    reward=np.zeros(3, np.float32), next_obs=np.zeros((3, 17), np.float32),
                    terminated=np.zeros(3, bool), truncated=np.zeros(3, bool), log_prob=np.zeros(0, np.float32),
                    episode_id=np.zeros(3, np.uint64))
    w.write(TRANSITIONS, serialize_message(transitions_to_msg(t, "a", 0, 1, "HalfCheetah-v5")), time.time_ns())
    w.close()
    learner = subprocess.run([sys.executable, "-m", "rswa_learner.learner_node", "--ros-args",
                              "-p", f"out:={tmp_path / 'run'}", "-p", f"overrides:=['seed_from={bag}']"],
                             env=ros_env, capture_output=True, text=True, timeout=60)
    assert learner.returncode == 2
    assert "no transitions for InvertedPendulum-v5" in learner.stderr and "env_mismatch" in learner.stderr

    from rswa_recorder.bag import BagError
    from rswa_recorder.bag_io import message_class

    with pytest.raises(BagError, match="not an rswa type"):
        message_class("sensor_msgs/msg/Image")


def test_bags_from_before_the_signing_fields_still_read(tmp_path):
    """Bags written before fields were appended to TransitionBatch and LearnerStats (the signing
    fields; LearnerStats' best evaluation and target): the messages, made here by rosbags from the
    old definitions, decode with the new fields at their defaults, for `rswa bag info`,
    `--seed-from`, `rswa plot` and `bag verify`."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from rswa_recorder.bag import BagWriter, qos_yaml
    from rswa_recorder.bag_io import LoadReport, bag_info, transitions_from_bag, verify_bag
    from rswa_ros.signing import read_key, write_key
    from rswa_tools.curves import load_bag

    msg_dir = Path(__file__).resolve().parent.parent / "src" / "rswa_msgs" / "msg"
    old = {"TransitionBatch": (msg_dir / "TransitionBatch.msg").read_text().split("\n# Signing")[0],
           "LearnerStats": (msg_dir / "LearnerStats.msg").read_text().split("\nstring[] refused_reasons")[0]}
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register({k: v for name, text in old.items() for k, v in
                    get_types_from_msg(text, f"rswa_msgs/msg/{name}").items()})
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    header = Header(stamp=Time(sec=1, nanosec=0), frame_id="")
    n = 5
    batch = store.types["rswa_msgs/msg/TransitionBatch"](
        header=header, actor_id="actor-0", sequence=0, policy_version=1, env_id="InvertedPendulum-v5", obs_dim=4,
        action_dim=1, num_steps=n, obs=np.arange(4 * n, dtype=np.float32), action=np.zeros(n, np.float32),
        reward=np.ones(n, np.float32), next_obs=np.zeros(4 * n, np.float32), terminated=np.zeros(n, np.uint8),
        truncated=np.zeros(n, np.uint8), log_prob=np.zeros(0, np.float32), episode_id=np.zeros(n, np.uint64))
    stats_type = store.types["rswa_msgs/msg/LearnerStats"]
    values = {}
    for name, kind in [line.split()[:2][::-1] for line in old["LearnerStats"].splitlines()
                       if line.strip() and not line.startswith("#")]:
        values[name] = (header if kind == "std_msgs/Header" else "" if kind == "string"
                        else np.zeros(0, np.float32) if kind.endswith("[]") else 0)
    values.update(algorithm="td3", weighting="rswa", eval_env_steps=1000, eval_return=42.0)
    stats = stats_type(**values)
    bag = tmp_path / "old"
    writer = BagWriter(bag)
    writer.add_topic(TRANSITIONS, "rswa_msgs/msg/TransitionBatch", qos_yaml(True, False, 64))
    writer.add_topic("/rswa/stats", "rswa_msgs/msg/LearnerStats", qos_yaml(True, False, 10))
    writer.write(TRANSITIONS, bytes(store.serialize_cdr(batch, "rswa_msgs/msg/TransitionBatch")), 1_000)
    writer.write("/rswa/stats", bytes(store.serialize_cdr(stats, "rswa_msgs/msg/LearnerStats")), 2_000)
    writer.close()

    assert bag_info(bag)["actors"] == {"actor-0": n}
    report = LoadReport()
    [(msg, t)] = list(transitions_from_bag(bag, "InvertedPendulum-v5", 4, 1, report))
    assert t.obs.ravel().tolist() == list(range(4 * n)) and (msg.run_id, msg.nonce, len(msg.signature)) == ("", 0, 0)
    curve = load_bag(bag)
    assert curve.label == "TD3+RSWA" and curve.returns.tolist() == [42.0]
    # An unsigned bag does not verify, and says why.
    assert verify_bag(bag, read_key(write_key(tmp_path / "k")))["failed"] == {"unsigned": 1}


@pytest.mark.parametrize("reliability, durability, depth",
                         [("RELIABLE", "TRANSIENT_LOCAL", 1), ("BEST_EFFORT", "VOLATILE", 64)])
def test_a_topics_qos_goes_to_a_bags_yaml_and_back(reliability, durability, depth):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from rswa_recorder.bag_io import qos_from_yaml, qos_to_yaml
    qos = QoSProfile(depth=depth, reliability=getattr(ReliabilityPolicy, reliability),
                     durability=getattr(DurabilityPolicy, durability))
    back = qos_from_yaml(qos_to_yaml(qos), "/robot0/joint_states")
    assert (back.reliability, back.durability, back.depth) == (qos.reliability, qos.durability, depth)
    assert qos_from_yaml("not: [a profile", "/rswa/stats").reliability == ReliabilityPolicy.RELIABLE  # rswa's own


def test_a_stamp_set_from_ns_reads_back_the_same_ns():
    from builtin_interfaces.msg import Time

    from rswa_core.acting.topic_spec import set_time_ns, time_ns
    t = Time()
    set_time_ns(t, 1_700_000_000_123_456_789)
    assert (t.sec, t.nanosec) == (1_700_000_000, 123_456_789) and time_ns(t) == 1_700_000_000_123_456_789


def test_a_ros_type_name_and_its_class_go_both_ways():
    from sensor_msgs.msg import JointState

    from rswa_ros.topics import type_class, type_name
    assert type_class("sensor_msgs/msg/JointState") is JointState
    assert type_name(JointState) == "sensor_msgs/msg/JointState"
    assert type_class("std_srvs/srv/Trigger_Event").__name__ == "Trigger_Event"
    assert type_class("no_such_pkg/msg/Nothing") is None and type_class("sensor_msgs/msg/NoSuch") is None
