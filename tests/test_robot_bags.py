"""A robot's own bag as training data: `rswa bag transitions` on bags written by rosbags' writer (not
rswa's), checked against hand-computed transitions and bad input; the same robot run seen live by the
topic env and recorded by `rswa record --topics`; and offline_ratio's separate buffer."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from helpers import small_config, stop, wait_for

from rswa_core.run.run_dir import EPISODES
from rswa_tools.cli import main

T0 = 100 * 10**9  # ns: the bag's first message
MS = 10**6
CONFIG = {
    "observation": [{"topic": "joint_states", "type": "sensor_msgs/msg/JointState", "joints": ["b", "a"],
                     "fields": ["position"]},
                    {"topic": "imu", "type": "std_msgs/msg/Float64MultiArray", "size": 1}],
    "action": {"topic": "command", "type": "std_msgs/msg/Float64MultiArray", "low": [-1.0], "high": [1.0]},
    "reward": "rswa_sim.tasks:pendulum_upright",  # 1 while observation 1 (joint a) is within 0.2
    "terminated": "rswa_sim.tasks:pendulum_fell",
    "period": 0.1,
    "timeout": 1.0,
}


def hinge(k: int) -> float:
    return 0.25 if k == 13 else 0.0  # joint a, whose position past 0.2 ends an episode


def write_robot_bag(path, joints=("a", "b", "c"), imu_type="std_msgs/msg/Float64MultiArray", drop="",
                    nan_imu_at=None):
    """With rosbags' writer: /robot0/joint_states at 20 Hz, /robot0/imu and /robot0/command at 10 Hz
    for 2 s, then 1.5 s of silence (longer than the timeout), then 0.5 s more.

    JointState k (at 50k ms) has joint a at hinge(k), b at k (c at -1); imu j (at 100j ms) holds 10j;
    command j (at 100j + 10 ms) holds 0.05j, but 1.5 (out of bounds) for j = 3. After the gap: b at
    100 + k', a at 0, imu 500 + j', command -0.5."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    JointState, Header = store.types["sensor_msgs/msg/JointState"], store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    arrays = {name: store.types[name] for name in ("std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float32MultiArray")}

    def array(msgtype, values):
        dtype = np.float64 if msgtype.endswith("64MultiArray") else np.float32
        return arrays[msgtype](layout=Layout(dim=[], data_offset=0), data=np.asarray(values, dtype))

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        topics = {"joint_states": "sensor_msgs/msg/JointState", "imu": imu_type,
                  "command": "std_msgs/msg/Float64MultiArray"}
        conns = {name: w.add_connection(f"/robot0/{name}", t, typestore=store) for name, t in topics.items()
                 if name != drop}
        messages = []
        for part, (start, states) in enumerate([(T0, 40), (T0 + 3500 * MS, 10)]):
            for k in range(states):
                at = start + 50 * k * MS
                names = list(joints)
                values = {"a": hinge(k) if not part else 0.0, "b": float(k + 100 * part), "c": -1.0}
                msg = JointState(header=Header(stamp=Time(sec=at // 10**9, nanosec=at % 10**9), frame_id=""),
                                 name=names, position=np.asarray([values[n] for n in names]),
                                 velocity=np.zeros(len(names)), effort=np.zeros(0))
                messages.append((at, "joint_states", msg))
            for j in range(states // 2):
                at = start + 100 * j * MS
                imu = (float("nan") if j == nan_imu_at else 10.0 * j) if not part else 500.0 + j
                messages.append((at, "imu", array(imu_type, [imu])))
                command = (1.5 if j == 3 else 0.05 * j) if not part else -0.5
                messages.append((at + 10 * MS, "command", array("std_msgs/msg/Float64MultiArray", [command])))
        for at, name, msg in sorted(messages, key=lambda m: m[0]):
            if name in conns:
                w.write(conns[name], at, store.serialize_cdr(msg, conns[name].msgtype))
    return path


def convert(tmp_path, bag, config=None, name="out"):
    """rswa bag transitions in this process: (exit code, stdout, stderr, out bag)."""
    import contextlib
    import io

    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(config or CONFIG))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["bag", "transitions", str(bag), "--env", f"ros:{cfg}", "--namespace", "robot0",
                     "-o", str(tmp_path / name), "--json"])
    return code, out.getvalue(), err.getvalue(), tmp_path / name


def converted(out_bag):
    """Every transition of an rswa bag, joined in order."""
    from rswa_recorder.bag_io import LoadReport, transitions_from_bag

    parts = [t for _, t in transitions_from_bag(out_bag, None, None, None, LoadReport())]
    return {f: np.concatenate([getattr(t, f) for t in parts]) for f in
            ("obs", "action", "reward", "next_obs", "terminated", "truncated", "episode_id")}


def test_a_rosbags_bag_converts_to_the_hand_computed_transitions(tmp_path):
    code, out, err, out_bag = convert(tmp_path, write_robot_bag(tmp_path / "robot"))
    assert code == 0, err
    summary = json.loads(out)
    t = converted(out_bag)

    # Sample k is taken at 50 + 100k ms: JointState 2k+1 (b = 2k+1, a = hinge(2k+1)), imu k, command k.
    def obs(k):
        return [2 * k + 1, hinge(2 * k + 1), 10 * k]

    for k, action in [(0, 0.0), (1, 0.05), (3, 1.0), (4, 0.2)]:  # command 3 (1.5) is clipped to the bound
        np.testing.assert_allclose(t["obs"][k], obs(k), rtol=1e-6)
        np.testing.assert_allclose(t["next_obs"][k], obs(k + 1), rtol=1e-6)
        np.testing.assert_allclose(t["action"][k], [action], rtol=1e-6)
        assert t["reward"][k] == 1 and not t["terminated"][k] and not t["truncated"][k]
    # Sample 6 holds JointState 13, whose joint a (0.25) is past 0.2: transition 5 ends the episode.
    np.testing.assert_allclose(t["next_obs"][5], [13, 0.25, 60], rtol=1e-6)
    assert t["terminated"][5] and t["reward"][5] == 0 and t["episode_id"][5] == 0
    # No reset in the bag: the next episode starts from that state, and runs to the gap (samples 6-19).
    assert list(t["episode_id"][6:19]) == [1] * 13 and not t["terminated"][6:19].any()
    assert t["truncated"][18] and not t["truncated"][6:18].any()  # the gap cut it: bootstrapped
    # After the gap the clock restarts at the first JointState (3.5 s): 5 samples, 4 transitions.
    np.testing.assert_allclose(t["obs"][19:], [[101 + 2 * m, 0, 500 + m] for m in range(4)], rtol=1e-6)
    np.testing.assert_allclose(t["action"][19:], -0.5)
    assert list(t["truncated"][19:]) == [False, False, False, True]  # the bag ends
    assert summary["transitions"] == len(t["reward"]) == 23
    assert summary["boundaries"] == {"terminated": 1, "gap": 1, "end": 1}
    assert summary["clipped_actions"] == 1
    episodes = [json.loads(line) for line in (out_bag / EPISODES).read_text().splitlines()]
    assert [(e["steps"], e["boundary"]) for e in episodes] == [(6, "terminated"), (13, "gap"), (4, "end")]

    from rswa_recorder.bag_io import bag_info  # the out bag serves rswa's bag tools unchanged

    info = bag_info(out_bag)
    assert info["episodes"] == 3 and sum(info["env_ids"].values()) == 23


def test_trajectory_commands_and_reward_and_termination_topics_convert(tmp_path):
    """JointTrajectory actions (joints by name) and Float64 / Bool reward and termination topics, at
    10 Hz beside a 20 Hz JointState: each step's reward and termination are the topics' newest
    values at its next sample, as the live topic env takes them after its step."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    T = store.types
    time0 = T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    header = T["std_msgs/msg/Header"](stamp=time0, frame_id="")
    duration = T["builtin_interfaces/msg/Duration"](sec=0, nanosec=100_000_000)
    messages = []
    for k in range(20):
        messages.append((T0 + 50 * k * MS, "joint_states", T["sensor_msgs/msg/JointState"](
            header=header, name=["a", "b"], position=np.asarray([0.0, float(k)]), velocity=np.zeros(2),
            effort=np.zeros(0))))
    for j in range(10):
        at = T0 + 100 * j * MS
        point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.asarray([0.1 * j, -0.1 * j]), velocities=np.zeros(0), accelerations=np.zeros(0),
            effort=np.zeros(0), time_from_start=duration)
        messages.append((at + 10 * MS, "command", T["trajectory_msgs/msg/JointTrajectory"](
            header=header, joint_names=["j2", "j1"], points=[point])))
        messages.append((at + 20 * MS, "reward", T["std_msgs/msg/Float64"](data=float(j))))
        messages.append((at + 20 * MS, "done", T["std_msgs/msg/Bool"](data=j == 5)))
    types = {"joint_states": "sensor_msgs/msg/JointState", "command": "trajectory_msgs/msg/JointTrajectory",
             "reward": "std_msgs/msg/Float64", "done": "std_msgs/msg/Bool"}
    with Writer(tmp_path / "robot", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {name: w.add_connection(f"/robot0/{name}", t, typestore=store) for name, t in types.items()}
        for at, name, msg in sorted(messages, key=lambda m: m[0]):
            w.write(conns[name], at, store.serialize_cdr(msg, types[name]))
    config = {"observation": [{"topic": "joint_states", "type": "sensor_msgs/msg/JointState", "joints": ["b"],
                               "fields": ["position"]}],
              "action": {"topic": "command", "type": "trajectory_msgs/msg/JointTrajectory", "joints": ["j1", "j2"],
                         "low": [-1.0, -1.0], "high": [1.0, 1.0]},
              "reward": {"topic": "reward"}, "terminated": {"topic": "done"}, "period": 0.1, "timeout": 1.0}
    code, out, err, out_bag = convert(tmp_path, tmp_path / "robot", config)
    assert code == 0, err
    t = converted(out_bag)
    # Sample k (50 + 100k ms): JointState 2k+1, command k (j1 = -0.1k, j2 = 0.1k), reward k, done k.
    np.testing.assert_allclose(t["obs"][:, 0], [2 * k + 1 for k in range(9)])
    np.testing.assert_allclose(t["action"], [[-0.1 * k, 0.1 * k] for k in range(9)], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(t["reward"], range(1, 10))
    assert list(np.flatnonzero(t["terminated"])) == [4]  # done is true at sample 5, the end of step 4
    assert json.loads(out)["boundaries"] == {"terminated": 1, "end": 1}


@pytest.mark.parametrize("bag_args, message", [
    ({"drop": "imu"}, "has no topic /robot0/imu (ros:"),
    ({"imu_type": "std_msgs/msg/Float32MultiArray"},
     "/robot0/imu is std_msgs/msg/Float32MultiArray, ros:"),
    ({"joints": ("a", "c")}, "/robot0/joint_states at 100.050 s: JointState has no joint 'b'"),
])
def test_a_bag_that_does_not_fit_the_config_is_one_line_and_exit_2(tmp_path, bag_args, message):
    code, out, err, out_bag = convert(tmp_path, write_robot_bag(tmp_path / "robot", **bag_args))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not out_bag.exists()  # nothing half-written is left


def test_a_nan_skips_its_period_and_cuts_the_episode(tmp_path):
    code, out, err, out_bag = convert(tmp_path, write_robot_bag(tmp_path / "robot", nan_imu_at=2))
    assert code == 0, err
    summary = json.loads(out)
    assert summary["skipped_periods"]["nan"] == 1 and summary["boundaries"]["nan"] == 1
    t = converted(out_bag)
    assert np.isfinite(t["obs"]).all() and np.isfinite(t["next_obs"]).all()
    # Transitions 0 and 1 (to sample 2, the NaN) are gone from episode 0's end; it ends at sample 1.
    assert t["truncated"][0] and t["episode_id"][0] == 0
    np.testing.assert_allclose(t["obs"][1], [7, 0, 30], rtol=1e-6)  # the next episode starts at sample 3


def test_a_truncated_bag_is_refused_until_reindexed(tmp_path):
    """A robot bag whose recorder was killed (the benchmark's bag, cut at two thirds)."""
    from rswa_sim import config_path
    from rswa_bench.bag import write_robot_bag as write_long_bag

    bag, pendulum = tmp_path / "robot", yaml.safe_load(config_path("inverted_pendulum").read_text())
    write_long_bag(bag, 20000, pendulum["period"])
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    code, out, err, _ = convert(tmp_path, bag, pendulum)
    assert code == 2 and "truncated" in err and "rswa bag reindex" in err and len(err.strip().splitlines()) == 1
    assert main(["bag", "reindex", str(bag)]) == 0
    code, out, err, out_bag = convert(tmp_path, bag, pendulum, name="after")
    assert code == 0, err
    assert 5000 < json.loads(out)["transitions"] < 20000


def test_the_cdr_decoders_read_what_rclpy_reads():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray, Float64MultiArray, MultiArrayDimension
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from rswa_recorder.cdr import decoder

    state = JointState(name=["x", "longer_name", "z"], position=[1.0, -2.5, 3.25], velocity=[0.5, 0.25, 1e-9],
                       effort=[])
    state.header.frame_id = "base"
    state.header.stamp.sec, state.header.stamp.nanosec = 1_766_000_000, 123_456_789
    got = decoder("sensor_msgs/msg/JointState", JointState)(bytes(serialize_message(state)))
    assert got.name == list(state.name)
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1_766_000_000, 123_456_789)
    for field in ("position", "velocity", "effort"):
        np.testing.assert_array_equal(getattr(got, field), getattr(state, field))
    for cls in (Float64MultiArray, Float32MultiArray):
        msg = cls(data=[1.5, -2.0, 7.0])
        msg.layout.dim = [MultiArrayDimension(label="x", size=3, stride=3)]
        name = f"std_msgs/msg/{cls.__name__}"
        np.testing.assert_array_equal(decoder(name, cls)(bytes(serialize_message(msg))).data, msg.data)
    trajectory = JointTrajectory(joint_names=["j1", "j2"],
                                 points=[JointTrajectoryPoint(positions=[0.1, 0.2]), JointTrajectoryPoint()])
    got = decoder("trajectory_msgs/msg/JointTrajectory", JointTrajectory)(bytes(serialize_message(trajectory)))
    assert got.joint_names == ["j1", "j2"] and len(got.points) == 2
    np.testing.assert_array_equal(got.points[0].positions, [0.1, 0.2])
    with pytest.raises(ValueError, match="not a valid sensor_msgs/msg/JointState"):
        decoder("sensor_msgs/msg/JointState", JointState)(bytes(serialize_message(state))[:20])


def test_an_episode_starts_where_the_robot_answered_its_reset_as_it_did_live(tmp_path):
    """The pendulum robot's topics at 5 Hz, three resets: answered at once, answered 1.6 periods late
    (the robot ran a period on its own: the live env starts from that state), and never answered
    (no episode, as the live env gave up). State k has the slider at k, and the robot's stamp 0.5 ms
    before it is logged. One state comes 0.6 periods after its tick, past its sample: it still makes
    its own step, with the command that answered it. One state the robot stamped before it took a
    reset is logged after the request: it is not the reset's."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from rswa_recorder.bag import BagWriter, qos_yaml
    from rswa_sim import config_path

    config = yaml.safe_load(config_path("inverted_pendulum").read_text())
    config.update(period=0.2, timeout=1.0)
    period = 200 * MS
    writer = BagWriter(tmp_path / "robot")
    for topic, msgtype in {"joint_states": "sensor_msgs/msg/JointState", "command": "std_msgs/msg/Float64MultiArray",
                           "reset/_service_event": "std_srvs/srv/Trigger_Event"}.items():
        writer.add_topic(f"/robot0/{topic}", msgtype, qos_yaml(True, False, 10))
    messages, event = [], Trigger.Event()

    def state(at, k, stamped=None):
        msg = JointState(name=["slider", "hinge"], position=[float(k), 0.0], velocity=[0.0, 0.0])
        stamp = at - MS // 2 if stamped is None else stamped
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 10**9)
        messages.append((at, "joint_states", msg))

    def command(at, value):
        messages.append((at, "command", Float64MultiArray(data=[value])))

    def reset(at, call, answered_after=None):
        for kind, when in ((event.info.REQUEST_RECEIVED, at), (event.info.RESPONSE_SENT, answered_after)):
            if when is not None:
                logged = at + (when if kind == event.info.RESPONSE_SENT else 0)
                event.info.event_type, event.info.sequence_number = kind, call
                event.info.stamp.sec, event.info.stamp.nanosec = divmod(int(logged), 10**9)
                messages.append((logged, "reset/_service_event", serialize_message(event)))

    # Reset 0 at T0, answered at once: states 0-4 one period apart (state 2 0.6 periods late), each
    # command 4 ms after its state; the recorder logs the first command (sent after the response)
    # before the response.
    reset(T0, 0, 6 * MS)
    for k in range(5):
        at = T0 + k * period + (int(0.6 * period) if k == 2 else MS)
        state(at, k)
        command(at + 4 * MS, 0.1 * k)
    # Reset 1, answered 1.6 periods late: state 10 (the reset's) at once, 11 a period later, then the
    # response; the first command (1.1) comes after it, the next ones 5 ms after states 12-14.
    at = T0 + 6 * period
    reset(at, 1, 1.6 * period)
    for k in range(10, 15):
        state(at + (k - 10) * period + MS, k)
        if k >= 12:
            command(at + (k - 10) * period + 5 * MS, 0.1 * k)
    command(at + 1.65 * period, 1.1)
    # Reset 2, never answered within the timeout (1 s): states 20-27 go unused; then reset 3, answered.
    at = T0 + 12 * period
    reset(at, 2)
    for k in range(20, 28):
        state(at + (k - 20) * period + MS, k)
    # Reset 3, answered: state 29, stamped 5 ms before the robot took the request, is logged 1 ms
    # after it, before the response; the reset's state 30 after the response.
    at = T0 + 20 * period
    reset(at, 3, 2 * MS)
    state(at + MS, 29, stamped=at - 5 * MS)
    for k in range(30, 33):
        state(at + (k - 30) * period + 3 * MS, k)
        command(at + (k - 30) * period + 5 * MS, 0.1 * k)
    for at, topic, msg in sorted(messages, key=lambda m: m[0]):
        writer.write(f"/robot0/{topic}", msg if isinstance(msg, bytes) else serialize_message(msg), int(at))
    writer.close()

    code, out, err, out_bag = convert(tmp_path, tmp_path / "robot", config)
    assert code == 0, err
    t, summary = converted(out_bag), json.loads(out)
    assert t["obs"][:, 0].tolist() == [0, 1, 2, 3, 11, 12, 13, 30, 31]
    assert t["next_obs"][:, 0].tolist() == [1, 2, 3, 4, 12, 13, 14, 31, 32]
    np.testing.assert_allclose(t["action"][:, 0], [0.0, 0.1, 0.2, 0.3, 1.1, 1.2, 1.3, 3.0, 3.0], rtol=1e-6)  # clipped
    assert summary["skipped_periods"]["reset without a response"] == 1
    # State 2's sample waited for it, and so did the last of the periods before resets 1 and 2, with
    # nothing new by then: the controller stopped stepping.
    assert summary["late_samples"] == 3, summary
    assert summary["boundaries"] == {"reset": 2, "end": 1}, summary


# --- the same robot run, live and from its bag ---
@pytest.mark.process
def test_the_live_topic_env_and_the_converted_bag_agree(ros_env, tmp_path, listener):
    """The robot node at 5 Hz (its control loop), a topic env stepping it with random actions for
    three episodes, and `rswa record --topics` recording its topics: converting the bag gives the
    transitions the topic env made, field by field."""
    from rswa_actor.topic_env import TopicEnv
    from rswa_core.acting.topic_spec import load_spec
    from rswa_sim import config_path

    config = yaml.safe_load(config_path("inverted_pendulum").read_text())
    config.update(period=0.2, max_episode_steps=8, timeout=5.0)
    cfg = tmp_path / "pendulum.yaml"
    cfg.write_text(yaml.safe_dump(config))
    robot = subprocess.Popen([sys.executable, "-m", "rswa_sim.robot_node", "--ros-args", "-p", "rate:=5.0",
                              "-r", "__ns:=/robot0"], env=ros_env, stdout=open(tmp_path / "robot.log", "w"),
                             stderr=subprocess.STDOUT, start_new_session=True)
    topics = ["/robot0/joint_states", "/robot0/command", "/robot0/reset/_service_event"]
    recorder = subprocess.Popen([sys.executable, "-m", "rswa_tools.cli", "record", str(tmp_path / "robot.bag"),
                                 "--topics", *topics], env=ros_env, stdout=open(tmp_path / "recorder.log", "w"),
                                stderr=subprocess.STDOUT, start_new_session=True)
    node, _ = listener
    env = TopicEnv(load_spec(str(cfg)), "robot0", context=node.context)
    try:
        subscribed = {"/robot0/joint_states": 1, "/robot0/command": 2, "/robot0/reset/_service_event": 1}
        wait_for(lambda: all(node.count_subscribers(t) >= n for t, n in subscribed.items()), 60,
                 "the recorder's and the robot's subscriptions", recorder)
        rng = np.random.default_rng(0)
        live = []
        for _ in range(3):
            obs, _ = env.reset()
            done = False
            while not done:
                action = rng.uniform(-3, 3, 1)
                next_obs, reward, terminated, truncated, _ = env.step(action)
                live.append((obs, action, reward, next_obs, terminated, truncated))
                obs, done = next_obs, terminated or truncated
    finally:
        env.close()
        stop(recorder, robot)
    assert recorder.returncode == 0, (tmp_path / "recorder.log").read_text()
    code, out, err, out_bag = convert(tmp_path, tmp_path / "robot.bag", config)
    assert code == 0, err
    t = converted(out_bag)
    assert len(t["reward"]) == len(live), f"{len(live)} live transitions; the conversion: {out}"
    for name, i in [("obs", 0), ("action", 1), ("reward", 2), ("next_obs", 3), ("terminated", 4), ("truncated", 5)]:
        np.testing.assert_allclose(t[name], np.asarray([step[i] for step in live], np.float32).reshape(t[name].shape),
                                   rtol=0, atol=1e-6, err_msg=name)
    summary = json.loads(out)
    assert summary["episodes"] == 3 and summary["boundaries"].get("reset", 0) == 0  # each ended by its own rule


# --- offline_ratio: RLPD's separate buffer ---
def test_a_mixed_minibatch_holds_the_configured_share_of_each_buffer():
    from rswa_core.data.buffers import OfflineBuffer, ReplayBuffer, mixed_batch

    online, offline = ReplayBuffer(100, 3, 1, bootstrap_k=4), OfflineBuffer(3, 1, bootstrap_k=4)
    for buffer, reward, n in ((online, 0.0, 100), (offline, 1.0, 3000)):  # the offline one grows past 1024
        buffer.add(np.zeros((n, 3)), np.zeros((n, 1)), np.full(n, reward), np.zeros((n, 3)), np.zeros(n))
    assert len(offline) == 3000
    for ratio, batch_size in ((0.5, 256), (0.25, 100), (0.9, 10)):
        batch = mixed_batch(online, offline, batch_size, ratio)
        assert int(batch["reward"].sum()) == round(ratio * batch_size) and len(batch["reward"]) == batch_size
        assert batch["masks"].shape == (4, batch_size)


@pytest.mark.parametrize("algo", ["td3", "sac"])
@pytest.mark.parametrize("weighting", ["none", "averaged", "bootstrapped", "rswu", "rswa"])
def test_offline_ratio_trains_with_every_weighting_and_a_resume_keeps_the_seeded_data(tmp_path, algo, weighting):
    from rswa_core.run.local import run_local
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_core.run.run_dir import CHECKPOINT
    from rswa_core.run.trainer import Trainer
    from rswa_recorder.bag_io import seed_trainer_from_bag

    bag = _seed_bag(tmp_path)
    cfg = small_config(algo, weighting, steps=300, seed_from=str(bag), offline_ratio=0.5, replay_size=150)
    trainer = Trainer.start(cfg, tmp_path / "run", "local", seed_trainer_from_bag, checkpoint_every=200,
                            log=lambda _: None)
    assert trainer.seeded == 500 and not trainer.needs_seed_data()  # the loader ran once, in the start
    run_local(trainer, until=200, log=lambda _: None)
    assert len(trainer.offline) == 500 and len(trainer.buffer) == 150  # online data evicts only online data
    held = trainer.offline.state()["arrays"]["obs"].copy()

    loads = []
    resumed = Trainer.resume(tmp_path / "run", "local", lambda *call: loads.append(call), checkpoint_every=200,
                             log=lambda _: None)
    assert loads == [] and resumed.seeded == 500  # the checkpoint holds the seeded data: not read again
    np.testing.assert_array_equal(resumed.offline.obs[:500], held)
    run_local(resumed, log=lambda _: None)
    assert resumed.finished and resumed.learner.update_step > 0
    assert len(load_checkpoint(tmp_path / "run" / CHECKPOINT)[0]["offline"]["arrays"]["reward"]) == 500


def _seed_bag(tmp_path):
    """An rswa bag of 500 random InvertedPendulum-v5 transitions."""
    import time

    from rclpy.serialization import serialize_message

    from rswa_core.data.transitions import Transitions
    from rswa_recorder.bag import BagWriter, qos_yaml
    from rswa_ros.convert import transitions_to_msg
    from rswa_ros.topics import TRANSITIONS, qualified

    writer = BagWriter(tmp_path / "seed")
    writer.add_topic(qualified(TRANSITIONS), "rswa_msgs/msg/TransitionBatch", qos_yaml(True, False, 64))
    for i in range(5):
        t = Transitions.random(100, 4, 1, seed=i, action_bound=3.0)
        writer.write(qualified(TRANSITIONS), serialize_message(transitions_to_msg(t, "a", i, 0, "InvertedPendulum-v5")),
                     time.time_ns())
    writer.close()
    return tmp_path / "seed"


@pytest.mark.process
def test_a_distributed_run_seeds_its_offline_buffer_and_checkpoints_it(ros_env, tmp_path):
    from helpers import finish, rswa_train

    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_core.run.run_dir import CHECKPOINT, node_log

    bag, out = _seed_bag(tmp_path), tmp_path / "run"
    finish(rswa_train(ros_env, out, 600, 1, extra=[f"seed_from={bag}", "offline_ratio=0.5"], no_record=True))
    assert "seeded the offline buffer" in node_log(out, "learner").read_text()
    state, _ = load_checkpoint(out / CHECKPOINT)
    assert len(state["offline"]["arrays"]["reward"]) == 500 and state["learner"]["update_step"] > 0
