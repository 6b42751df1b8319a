"""Training on a robot's ROS 2 topics: the topic env spec (ros:CONFIG.yaml), the MuJoCo robot node that
stands in for hardware, the topic env against it, and the whole loop with a learner and two actors,
each on its own robot."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import rclpy.duration
from helpers import ROOT

from rswa_core.config import ConfigError, TrainConfig
from rswa_core.acting.envs import make_env
from rswa_core.errors import EnvError, SpecError
from rswa_core.acting.topic_spec import load_spec
from rswa_core.run.run_dir import CHECKPOINT, node_log, read_summary

PENDULUM = ROOT / "src" / "rswa_sim" / "config" / "inverted_pendulum.yaml"
PENDULUM_ID = f"ros:{PENDULUM}"


@pytest.mark.parametrize("model, gym_id", [("InvertedPendulum", "InvertedPendulum-v5"), ("Hopper", "Hopper-v5"),
                                           ("HalfCheetah", "HalfCheetah-v5")])
def test_the_sim_robot_moves_as_gymnasium_does(model, gym_id):
    import gymnasium as gym
    from rswa_sim.robot import SimRobot

    robot, env = SimRobot(model, seed=3), gym.make(gym_id)
    robot.reset()
    env.reset(seed=0)
    env.unwrapped.set_state(robot.data.qpos.copy(), robot.data.qvel.copy())
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(env.action_space.low, env.action_space.high)
        env.step(action)
        robot.step(action)
        np.testing.assert_array_equal(robot.data.qpos, env.unwrapped.data.qpos)
        np.testing.assert_array_equal(robot.data.qvel, env.unwrapped.data.qvel)
    assert robot.dt == pytest.approx(env.unwrapped.dt)


def test_the_shipped_pendulum_config_has_inverted_pendulums_spaces():
    spec = load_spec(str(PENDULUM))
    env, gym_env = make_env(PENDULUM_ID), make_env("InvertedPendulum-v5")
    assert spec.obs_dim == 4 and env.observation_space.shape == gym_env.observation_space.shape
    np.testing.assert_array_equal(env.action_space.low, gym_env.action_space.low)
    np.testing.assert_array_equal(env.action_space.high, gym_env.action_space.high)
    with pytest.raises(EnvError, match="stepped by an actor node"):
        env.reset()  # the learner's side: spaces only
    with pytest.raises(ConfigError, match="eval_episodes=0"):
        TrainConfig(env=PENDULUM_ID).validate()
    TrainConfig(env=PENDULUM_ID, eval_episodes=0).validate()


@pytest.mark.parametrize("change, message", [
    (lambda c: c.pop("observation"), "observation: must be a list of topics"),
    (lambda c: c["observation"][0].pop("joints"), r"observation\[0\].joints: a JointState source names its joints"),
    (lambda c: c["observation"][0].update(fields=["torque"]), r"observation\[0\].fields"),
    (lambda c: c["observation"].append({"topic": "imu", "type": "std_msgs/msg/Float64MultiArray"}),
     r"observation\[1\].size"),
    (lambda c: c["observation"][0].update(type="sensor_msgs/msg/Imu"), r"observation\[0\].type: must be one of"),
    (lambda c: c["action"].update(high=[-4.0]), "every low must be below its high"),
    (lambda c: c["action"].update(low=[-3.0, -1.0]), "action.low/high: finite lists of one length"),
    (lambda c: c["action"].update(type="trajectory_msgs/msg/JointTrajectory"), "action.joints"),
    (lambda c: c.update(reward="rswa_sim.tasks"), "reward: module:function or"),
    (lambda c: c.update(reward="no such:f()"), "reward: module:function or"),
    (lambda c: c.pop("reward"), "reward: needs module:function"),
    (lambda c: c.update(reset={"service": "reset", "type": "std_srvs/srv/SetBool"}), "reset.type"),
    (lambda c: c.update(timeout=0.01), "timeout: must be >= period"),
    (lambda c: c.update(rate=10), "rate: unknown key"),
])
def test_a_bad_topic_env_config_names_the_key(tmp_path, change, message):
    import yaml

    config = yaml.safe_load(PENDULUM.read_text())
    change(config)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(config))
    with pytest.raises(SpecError, match=message) as e:
        make_env(f"ros:{path}")
    assert str(e.value).startswith(f"ros:{path}: ")


@pytest.mark.process  # a fresh interpreter, to see what it imports
def test_task_functions_are_imported_only_where_they_run():
    """The learner and `rswa train` read the config without importing its task module (rswa_sim is
    no dependency of theirs); the actor's topic env resolves the functions, with one line for a bad one."""
    import subprocess
    import sys

    from rswa_core.acting.topic_spec import resolve_function

    check = (f"import sys; from rswa_core.acting.envs import make_env; make_env('{PENDULUM_ID}'); "
             "print(sorted(m for m in sys.modules if m.startswith('rswa_sim')))")
    loaded = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, timeout=60).stdout
    assert loaded.strip() == "[]"
    assert callable(resolve_function("rswa_sim.tasks:pendulum_upright"))
    with pytest.raises(SpecError, match="has no function 'no_such_function'"):
        resolve_function("rswa_sim.tasks:no_such_function")
    with pytest.raises(SpecError, match="cannot import 'no_such_module'"):
        resolve_function("no_such_module:f")


def test_a_missing_or_broken_topic_env_config_is_one_line(tmp_path):
    with pytest.raises(SpecError, match="cannot read the topic env config"):
        make_env(f"ros:{tmp_path / 'nothing.yaml'}")
    (tmp_path / "bad.yaml").write_text("observation: [\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        make_env(f"ros:{tmp_path / 'bad.yaml'}")


def test_a_reader_takes_the_qos_its_publishers_offer_or_the_one_it_is_told():
    """reader_qos: best effort where any publisher offers only that (a sensor driver), reliable
    else; transient local where every publisher is latched; an override wins, and a publisher that
    then cannot match is named with both profiles."""
    from types import SimpleNamespace

    from rclpy.qos import DurabilityPolicy as D
    from rclpy.qos import QoSProfile
    from rclpy.qos import ReliabilityPolicy as R
    from rswa_ros.topics import mismatch_text, reader_qos, unmatched_publisher

    def publisher(reliability, durability, node="driver"):
        return SimpleNamespace(node_name=node, qos_profile=QoSProfile(depth=5, reliability=reliability,
                                                                      durability=durability))
    sensor, latched, plain = publisher(R.BEST_EFFORT, D.VOLATILE), publisher(R.RELIABLE, D.TRANSIENT_LOCAL), \
        publisher(R.RELIABLE, D.VOLATILE)
    cases = [([], "auto", R.RELIABLE, D.VOLATILE), ([sensor], "auto", R.BEST_EFFORT, D.VOLATILE),
             ([latched], "auto", R.RELIABLE, D.TRANSIENT_LOCAL), ([latched, plain], "auto", R.RELIABLE, D.VOLATILE),
             ([latched, sensor], "auto", R.BEST_EFFORT, D.VOLATILE), ([sensor], "reliable", R.RELIABLE, D.VOLATILE),
             ([plain], "best_effort", R.BEST_EFFORT, D.VOLATILE)]
    for publishers, reliability, want_reliability, want_durability in cases:
        qos = reader_qos(publishers, 10, reliability)
        assert (qos.reliability, qos.durability, qos.depth) == (want_reliability, want_durability, 10)
        assert (unmatched_publisher(publishers, qos) is None) == (reliability != "reliable" or sensor not in publishers)
    strict = reader_qos([sensor], 10, "reliable")
    assert mismatch_text("/p/joint_states", unmatched_publisher([sensor], strict), strict) == (
        "/p/joint_states: its publisher driver offers best_effort, volatile, and this reader asks reliable, "
        "volatile: they cannot match")
    controller = reader_qos([latched], 10, history=False)  # a policy acts on new states only
    assert (controller.reliability, controller.durability) == (R.RELIABLE, D.VOLATILE)
    with pytest.raises(ValueError, match="reliability must be one of auto, reliable, best_effort"):
        reader_qos([], 10, "sometimes")


# --- over DDS: the robot node in its own process, the topic env in this one ---
def robot(ros_env, tmp_path, namespace: str, *params: str, log: str = ""):
    """A lockstep MuJoCo robot node under /namespace."""
    import subprocess
    import sys

    args = [a for p in ["rate:=0.0", *params] for a in ("-p", p)]
    return subprocess.Popen([sys.executable, "-m", "rswa_sim.robot_node", "--ros-args", *args, "-r",
                             f"__ns:=/{namespace}"], env=ros_env,
                            stdout=open(tmp_path / f"{log or namespace}.log", "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def topic_env(listener, spec, namespace: str):
    from rswa_actor.topic_env import TopicEnv

    node, _ = listener
    return TopicEnv(spec, namespace, context=node.context)


@pytest.mark.process
@pytest.mark.parametrize("action_type, state_reliability", [("std_msgs/msg/Float64MultiArray", "reliable"),
                                                            ("trajectory_msgs/msg/JointTrajectory", "reliable"),
                                                            ("std_msgs/msg/Float64MultiArray", "best_effort")])
def test_the_topic_env_on_the_robot_node_is_inverted_pendulum(ros_env, tmp_path, listener, action_type,
                                                             state_reliability):
    """Reset through the service, then every step equals Gymnasium's from the same state: the
    observation (float32 of the JointState), the reward and the termination. A robot whose driver
    publishes its states best effort (SensorDataQoS) is read best effort."""
    import dataclasses

    import gymnasium as gym
    from helpers import stop

    spec = load_spec(str(PENDULUM))
    spec = dataclasses.replace(spec, timeout=30.0, action=dataclasses.replace(
        spec.action, type=action_type, joints=("slider",) if action_type.endswith("JointTrajectory") else ()))
    proc = robot(ros_env, tmp_path, "robot0", f"command_type:={action_type}", f"state_reliability:={state_reliability}")
    env = topic_env(listener, spec, "robot0")
    try:
        obs, _ = env.reset()
        gym_env = gym.make("InvertedPendulum-v5")
        gym_env.reset(seed=0)
        gym_env.unwrapped.set_state(np.asarray(obs[:2], np.float64), np.asarray(obs[2:], np.float64))
        rng = np.random.default_rng(0)
        steps, ended = 0, False
        while not ended:
            action = rng.uniform(-3.0, 3.0, 1)
            expected, want_reward, want_term, _, _ = gym_env.step(action)
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
            # The state: set from float32, so the physics agree to about float32's rounding.
            np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-5)
            assert (reward, terminated, truncated) == (want_reward, want_term, False)
            assert info["latency_s"] > 0 and info["late_s"] >= 0
            # Follow the robot exactly from here: Gymnasium continues from the state the robot published.
            gym_env.unwrapped.set_state(np.asarray(obs[:2], np.float64), np.asarray(obs[2:], np.float64))
            ended = terminated or steps == 200
        assert terminated and steps < 200, "random actions drop the pole"
        obs, _ = env.reset()
        assert np.all(np.abs(obs) <= 0.01 + 1e-7), "the reset service put the pole back up"
    finally:
        env.close()
        stop(proc)


@pytest.mark.process
def test_a_latched_state_topic_is_read_latched_and_its_history_is_not_the_reset_state(ros_env, listener):
    """A lockstep robot sends a state only at a reset or a command. The env reads a latched topic
    latched, so a state sent before the robot's writer matched still arrives; the history it then
    gets first (the state before the reset) is not taken for the reset's state."""
    import dataclasses

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    node, executor = listener
    state = lambda x: JointState(name=["slider", "hinge"], position=[x, 0.0], velocity=[0.0, 0.0])  # noqa: E731
    pub = node.create_publisher(JointState, "/latched/joint_states",
                                QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub.publish(state(0.5))  # before the env exists: only a latched reader gets it

    def on_reset(request, response):
        pub.publish(state(0.25))
        response.success = True
        return response

    node.create_service(Trigger, "/latched/reset", on_reset)
    node.create_subscription(Float64MultiArray, "/latched/command", lambda msg: None, 10)
    spec = dataclasses.replace(load_spec(str(PENDULUM)), timeout=30.0)
    env = topic_env(listener, spec, "latched")
    spinning = threading.Event()

    def spin():  # serves the reset while the env waits in this thread
        while not spinning.is_set():
            executor.spin_once(timeout_sec=0.02)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        env.connect()
        reader = env.subscriptions["/latched/joint_states"]
        assert reader.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert env.latest["/latched/joint_states"].count == 1, "the history arrived before the reset"
        obs, _ = env.reset()
        assert obs[0] == pytest.approx(0.25), obs
    finally:
        spinning.set()
        spinner.join()
        env.close()


@pytest.mark.process
def test_a_state_the_robot_stamped_before_its_reset_is_not_the_resets(ros_env, listener):
    """A robot's tick published just before it took the reset can reach the env after the request,
    even after the response. Where the robot publishes its reset service's events and stamps its
    states, the env waits for the first state stamped after the robot took the request."""
    import dataclasses

    from rclpy.qos import QoSProfile
    from rclpy.service_introspection import ServiceIntrospectionState
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    node, executor = listener
    pub = node.create_publisher(JointState, "/stamped/joint_states", 10)

    def state(x, stamp):
        msg = JointState(name=["slider", "hinge"], position=[x, 0.0], velocity=[0.0, 0.0])
        msg.header.stamp = stamp.to_msg()
        pub.publish(msg)

    answered = threading.Event()

    def on_reset(request, response):  # the old tick goes out first, the reset's state after the response
        state(0.5, node.get_clock().now() - rclpy.duration.Duration(seconds=1.0))
        answered.set()
        response.success = True
        return response

    service = node.create_service(Trigger, "/stamped/reset", on_reset)
    service.configure_introspection(node.get_clock(), QoSProfile(depth=10), ServiceIntrospectionState.METADATA)
    node.create_subscription(Float64MultiArray, "/stamped/command", lambda msg: None, 10)
    spec = dataclasses.replace(load_spec(str(PENDULUM)), timeout=30.0)
    env = topic_env(listener, spec, "stamped")
    spinning = threading.Event()

    def spin():
        while not spinning.is_set():
            executor.spin_once(timeout_sec=0.02)
            if answered.is_set():  # a robot slow to send the reset's state: it comes well after the response
                answered.clear()
                stamp = node.get_clock().now()
                spinning.wait(0.3)
                state(0.25, stamp)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        state(0.75, node.get_clock().now())  # the robot's state before the env reads
        obs, _ = env.reset()
        assert obs[0] == pytest.approx(0.25), obs
        assert env.latest["/stamped/joint_states"].count >= 2, "the old tick came too"
    finally:
        spinning.set()
        spinner.join()
        env.close()


@pytest.mark.process
def test_the_resets_state_is_the_one_at_its_response_when_the_requests_event_comes_late(ros_env, listener):
    """The request's event and the response come on two writers. Where the event comes a period late,
    after the robot's next tick, the reset's state is still the one it had at the response (as `rswa
    bag transitions` takes it from a bag), not the newest when the event came."""
    import dataclasses

    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    node, executor = listener
    pub = node.create_publisher(JointState, "/late/joint_states", 10)
    events = node.create_publisher(Trigger.Event, "/late/reset/_service_event", QoSProfile(depth=10))

    def state(x, stamp):
        msg = JointState(name=["slider", "hinge"], position=[x, 0.0], velocity=[0.0, 0.0])
        msg.header.stamp = stamp.to_msg()
        pub.publish(msg)

    taken = []

    def on_reset(request, response):
        taken.append(node.get_clock().now())
        state(0.25, node.get_clock().now())  # the reset's state, before the response
        response.success = True
        return response

    node.create_service(Trigger, "/late/reset", on_reset)
    node.create_subscription(Float64MultiArray, "/late/command", lambda msg: None, 10)
    env = topic_env(listener, dataclasses.replace(load_spec(str(PENDULUM)), timeout=30.0), "late")
    spinning = threading.Event()

    def spin():
        while not spinning.is_set():
            executor.spin_once(timeout_sec=0.02)
            if taken:
                request_ns = taken.pop().nanoseconds
                spinning.wait(0.3)
                state(0.5, node.get_clock().now())  # the next tick
                spinning.wait(0.2)
                event = Trigger.Event()
                event.info.event_type = event.info.REQUEST_RECEIVED
                event.info.stamp.sec, event.info.stamp.nanosec = divmod(request_ns, 10**9)
                events.publish(event)

    spinner = threading.Thread(target=spin)
    spinner.start()
    try:
        state(0.75, node.get_clock().now())  # the robot's state before the env reads
        obs, _ = env.reset()
        assert env.requests.count == 1, "the reset waited for the request's event"
        assert obs[0] == pytest.approx(0.25), obs
        assert env.latest["/late/joint_states"].value[0] == pytest.approx(0.5), "the tick came before the event"
    finally:
        spinning.set()
        spinner.join()
        env.close()


def life_log_states(path) -> dict[bytes, list[tuple[int, int, str]]]:
    """The robot's log of its lives: each state (as the float32 observation) -> (life, n, cause)."""
    import json

    states: dict[bytes, list[tuple[int, int, str]]] = {}
    for line in path.read_text().splitlines():
        s = json.loads(line)
        key = np.asarray([*s["position"], *s["velocity"]], np.float32).tobytes()
        states.setdefault(key, []).append((s["life"], s["n"], s["cause"]))
    return states


@pytest.mark.process
def test_no_transition_spans_two_lives_of_a_robot_restarted_mid_episode(ros_env, tmp_path, listener):
    """`rswa train --robots robot0` while the robot node is SIGKILLed and started again mid-episode,
    six times, beside a busy loop on every core. The robot logs every state of each life; every
    transition in the learner's replay is two consecutive states of one life, the second one a step's
    (not a reset's, not the next life's first)."""
    import os
    import signal

    from helpers import cpu_hog, rswa_train, spin_until, stop
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_msgs.msg import ActorStatus
    from rswa_ros import topics

    node, executor = listener
    config = tmp_path / "pendulum.yaml"  # a wait long enough for the restart: it lands inside a step's wait
    config.write_text(PENDULUM.read_text().replace("timeout: 2.0", "timeout: 20.0"))
    lives = tmp_path / "lives.jsonl"
    start = lambda i: robot(ros_env, tmp_path, "robot0", f"seed:={i}", f"life_log:={lives}",  # noqa: E731
                            log=f"robot0-{i}")
    statuses: list = []
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, statuses.append, topics.TELEMETRY_QOS)
    steps = lambda: statuses[-1].env_steps if statuses else 0  # noqa: E731
    out, train, output, restarts = tmp_path / "run", None, "", 6
    proc = start(0)
    try:
        train = rswa_train(ros_env, out, steps=10**6, actors=1, robots="robot0", save_replay=True, no_record=True,
                           extra=[f"env=ros:{config}", "eval_episodes=0"])
        spin_until(executor, lambda: steps() >= 200, 240, "the actor's first 200 steps")
        with cpu_hog():
            for i in range(1, restarts + 1):
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait()
                proc = start(i)  # its seed: each life's states are its own
                at = steps()
                spin_until(executor, lambda at=at: steps() >= at + 100, 240, f"100 steps in the robot's life {i}")
    finally:
        if train is not None:
            os.killpg(train.pid, signal.SIGINT)
            output = train.communicate(timeout=120)[0]
        stop(proc)
    assert train.returncode == 130, output[-3000:]
    replay = load_checkpoint(out / CHECKPOINT)[0]["replay"]["arrays"]
    logged = life_log_states(lives)
    assert len({life for states in logged.values() for life, _, _ in states}) == restarts + 1
    spanning = []
    for obs, next_obs in zip(replay["obs"].astype(np.float32), replay["next_obs"].astype(np.float32)):
        before, after = logged.get(obs.tobytes(), []), logged.get(next_obs.tobytes(), [])
        if not any(life == life2 and n2 == n + 1 and cause == "step"
                   for life, n, _ in before for life2, n2, cause in after):
            spanning.append((before, after))
    assert len(replay["obs"]) >= 200 + restarts * 100
    assert not spanning, f"{len(spanning)} of {len(replay['obs'])} transitions are not one step of one life: " \
                         f"{spanning[:3]}"
    actor_log = node_log(out, "actor-0").read_text()
    assert "Traceback" not in actor_log and "the robot restarted" in actor_log, actor_log[-3000:]


@pytest.mark.process
def test_bad_robot_input_is_one_line_naming_the_topic_and_field(ros_env, tmp_path, listener):
    """A topic env without a reset service on a JointState topic this test publishes: each bad
    message is a RobotUnavailable that names the topic and the field, and a good one works after it."""
    import dataclasses

    from helpers import spin_until, wait_for
    from rswa_actor.topic_env import RobotUnavailable
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    node, executor = listener
    spec = dataclasses.replace(load_spec(str(PENDULUM)), reset_service="", timeout=1.0)
    env = topic_env(listener, spec, "bad")
    pub = node.create_publisher(JointState, "/bad/joint_states", 10)
    node.create_subscription(Float64MultiArray, "/bad/command", lambda msg: None, 10)  # a reset waits for it too
    sending = {"msg": None}
    done = threading.Event()

    def publish_loop():  # reset() waits for a message newer than its call
        while not done.wait(0.02):
            if sending["msg"] is not None:
                pub.publish(sending["msg"])

    env.connect()
    spin_until(executor, lambda: env.subscriptions["/bad/joint_states"].get_publisher_count()
               and env.action_pub.get_subscription_count(), 30, "the matches")
    sender = threading.Thread(target=publish_loop, daemon=True)
    sender.start()
    cases = [
        (None, "no message on /bad/joint_states within 1 s after the reset"),
        (JointState(name=["slider"], position=[0.0], velocity=[0.0]),
         "/bad/joint_states: JointState has no joint 'hinge'"),
        (JointState(name=["slider", "hinge"], position=[0.0, 0.0], velocity=[0.0]),
         "/bad/joint_states: JointState.velocity has 1 values for 2 names"),
        (JointState(name=["hinge", "slider"], position=[0.0, float("nan")], velocity=[0.0, 0.0]),
         "/bad/joint_states: JointState.position of 'slider' is nan"),
        (JointState(name=["hinge", "slider"], position=[0.0, 0.0], velocity=[float("inf"), 0.0]),
         "/bad/joint_states: JointState.velocity of 'hinge' is inf"),
    ]
    latest = env.latest["/bad/joint_states"]

    def switch_to(msg, error: str) -> None:
        """Send msg from now on, and wait until the env has taken one: the last case's messages still
        in flight (seen on a loaded machine) come before it, from the one writer, in order."""
        sending["msg"] = msg
        wait_for(lambda: latest.error.startswith(error) and (error or latest.value is not None), 30,
                 f"the env to take {error or 'the good message'!r}")

    try:
        for msg, message in cases:
            if msg is not None:
                switch_to(msg, message)
            with pytest.raises(RobotUnavailable) as e:
                env.reset()
            assert str(e.value) == message or str(e.value).startswith(message), str(e.value)
            assert "\n" not in str(e.value)
        # The joints in another order than the config's: picked by name.
        switch_to(JointState(name=["hinge", "slider"], position=[0.2, 0.1], velocity=[0.4, 0.3]), "")
        obs, _ = env.reset()
        np.testing.assert_allclose(obs, [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    finally:
        done.set()
        sender.join()
        env.close()


@pytest.mark.process
def test_the_robot_node_refuses_a_bad_command_once_and_holds(ros_env, tmp_path, listener):
    from helpers import spin_until, stop
    from rswa_sim.robot import SimRobot
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    node, executor = listener
    states = []
    sub = node.create_subscription(JointState, "/r/joint_states", states.append, 10)
    pub = node.create_publisher(Float64MultiArray, "/r/command", 10)
    proc = robot(ros_env, tmp_path, "r")
    expected = SimRobot("InvertedPendulum", seed=0)  # the node's seed: the same reset state
    expected.reset()
    expected.step([0.5])
    try:
        spin_until(executor, lambda: pub.get_subscription_count() and sub.get_publisher_count(), 60, "the robot node")
        for data in ([1.0, 2.0], [float("nan")], [1.0, 2.0], [0.5]):
            pub.publish(Float64MultiArray(data=data))
        # One step, of the one good command, from the reset state.
        spin_until(executor, lambda: states and list(states[-1].velocity) == expected.joint_velocities().tolist(),
                   30, "the state after the good command")
        assert list(states[-1].position) == expected.joint_positions().tolist()
    finally:
        stop(proc)
    log = (tmp_path / "r.log").read_text()
    assert log.count("refused a command on /r/command: a command has 2 values, the robot has 1 actuators") == 2
    assert log.count("refused a command on /r/command: a command is not finite") == 1
    assert "Traceback" not in log


@pytest.mark.process
def test_the_robots_rate_changes_at_once_through_its_parameter_and_its_model_cannot(ros_env, tmp_path, listener):
    """`ros2 param set /r/rswa_mujoco_robot rate 200`: the control loop runs at the new rate at
    once; the model, read-only, is refused with the reason."""
    import time

    from helpers import spin_until, stop
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    node, executor = listener
    stamps: list[float] = []
    sub = node.create_subscription(JointState, "/r/joint_states", lambda m: stamps.append(time.monotonic()), 1000)
    client = node.create_client(SetParameters, "/r/rswa_mujoco_robot/set_parameters")
    proc = robot(ros_env, tmp_path, "r", "rate:=20.0")

    def set_parameter(name, value):
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        spin_until(executor, future.done, 20, f"set {name}")
        return future.result().results[0]

    def rate_over(seconds: float) -> float:
        executor.spin_once(timeout_sec=0.2)  # what the old rate had on its way
        before, end = len(stamps), time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        return (len(stamps) - before) / seconds

    try:
        spin_until(executor, lambda: client.service_is_ready() and sub.get_publisher_count() and len(stamps) > 3, 60,
                   "the robot node")
        slow = rate_over(1.0)
        assert set_parameter("rate", 200).successful  # an integer for the float parameter
        fast = rate_over(1.0)
        refused = set_parameter("model", "Hopper")
    finally:
        stop(proc)
    assert 10 < slow < 30 and fast > 5 * slow, (slow, fast)
    assert not refused.successful and "read-only" in refused.reason
    assert "control loop now 200 Hz" in (tmp_path / "r.log").read_text()


@pytest.mark.process
def test_two_actors_train_on_two_robot_nodes_and_one_survives_its_robots_restart(ros_env, tmp_path, listener):
    """The whole loop over DDS: `rswa train --robots robot0,robot1`, a learner and two actors with
    ros: envs, each on its own lockstep robot node. The learner's replay holds exactly what the robots
    published; killing one robot pauses its actor, which makes up no step, and it acts again once a new
    robot node is up."""
    import os
    import signal

    from helpers import rswa_train, spin_until, stats_records, stop
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_msgs.msg import ActorStatus
    from rswa_ros import topics
    from rswa_sim.tasks import pendulum_fell, pendulum_upright
    from sensor_msgs.msg import JointState

    node, executor = listener
    published: set[bytes] = set()  # every state either robot published, as the float32 observation

    def on_state(msg):
        published.add(np.asarray([*msg.position, *msg.velocity], np.float32).tobytes())

    robots = {name: robot(ros_env, tmp_path, name) for name in ("robot0", "robot1")}
    from rswa_sim.robot_node import STATE_QOS  # latched: a restarted robot's first states reach this reader too

    subs = [node.create_subscription(JointState, f"/{name}/joint_states", on_state, STATE_QOS) for name in robots]
    statuses: dict[str, list] = {}
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, lambda m: statuses.setdefault(m.actor_id, []).append(m),
                             topics.TELEMETRY_QOS)
    out = tmp_path / "run"
    train, output = None, ""
    try:
        spin_until(executor, lambda: all(s.get_publisher_count() for s in subs), 60, "the robot nodes")
        train = rswa_train(ros_env, out, steps=10**6, actors=2, robots="robot0,robot1", save_replay=True,
                           no_record=True, extra=[f"env={PENDULUM_ID}", "eval_episodes=0"])
        steps = lambda actor: statuses[actor][-1].env_steps if actor in statuses else 0  # noqa: E731
        spin_until(executor, lambda: steps("actor-1") >= 400, 240, "actor-1's first 400 steps")

        actor1_log = node_log(out, "actor-1")
        before_kill = len(actor1_log.read_text())  # a slow discovery at start-up may have paused it already
        os.kill(robots["robot1"].pid, signal.SIGKILL)
        robots["robot1"].wait()
        spin_until(executor, lambda: "no usable robot" in actor1_log.read_text()[before_kill:], 60,
                   "actor-1 to miss its robot")
        seen = len(statuses["actor-1"])
        spin_until(executor, lambda: len(statuses["actor-1"]) >= seen + 2, 30, "two more heartbeats of actor-1")
        paused_at, actor0_at, during = steps("actor-1"), steps("actor-0"), len(statuses["actor-1"])
        # Six heartbeats: longer than two failed resets (the config's timeout is 2 s).
        spin_until(executor, lambda: steps("actor-0") >= actor0_at + 200 and len(statuses["actor-1"]) >= during + 6,
                   240, "actor-0 to go on alone for 200 steps and six heartbeats of actor-1")
        outage = statuses["actor-1"][during:]
        assert outage and {s.env_steps for s in outage} == {paused_at}, "no step without a robot"
        assert {s.state for s in outage} == {ActorStatus.STATE_PAUSED}
        assert len({s.episodes for s in outage}) == 1, "a reset that fails ends no episode"

        robots["robot1"] = robot(ros_env, tmp_path, "robot1", log="robot1-again")
        spin_until(executor, lambda: steps("actor-1") >= paused_at + 200, 240, "actor-1 to act again")
        assert "the robot is back; acting again" in actor1_log.read_text()[before_kill:]
        spin_until(executor, lambda: any(r["update_step"] >= 2500 for r in stats_records(out)), 240, "2500 updates")
    finally:
        if train is not None:  # Ctrl-C: the learner checkpoints its replay on the way out
            os.killpg(train.pid, signal.SIGINT)
            output = train.communicate(timeout=120)[0]
        stop(*robots.values())
    assert "2 actors" in output and train.returncode == 130, output[-3000:]
    log1 = actor1_log.read_text()
    assert "Traceback" not in log1 and log1[before_kill:].count("no usable robot") == 1, log1[-3000:]  # once

    state, _ = load_checkpoint(out / CHECKPOINT)
    replay = state["replay"]["arrays"]
    assert len(replay["reward"]) >= paused_at + 400
    rows = {row.tobytes() for column in ("obs", "next_obs") for row in replay[column].astype(np.float32)}
    try:  # the states of the run's last steps may still wait in this reader's queue: take them
        spin_until(executor, lambda: rows <= published, 30, "the robots' states to reach the test")
    except AssertionError:
        raise AssertionError(f"{len(rows - published)} of {len(rows)} replay observations no robot published") from None
    for obs, next_obs, reward, terminated in zip(replay["obs"], replay["next_obs"], replay["reward"],
                                                 replay["terminated"]):
        assert reward == pendulum_upright(obs, None, next_obs)
        assert bool(terminated) == pendulum_fell(obs, None, next_obs)
    summary = read_summary(out)
    assert set(summary["transport"]["actors"]) == {"actor-0", "actor-1"}
    assert summary["transport"]["batches_rejected"] == {}

    # It learned: the exported policy's deterministic return on a fresh robot beats random actions'.
    from rswa_core.run.export import export_policy, load_policy

    export_policy(out, tmp_path / "policy.safetensors")
    policy, _ = load_policy(str(tmp_path / "policy.safetensors"))
    learned = returns_on_a_robot(ros_env, listener, tmp_path, "eval",
                                 lambda obs: policy.act(obs, deterministic=True)[1], 3)
    rng = np.random.default_rng(0)
    random = returns_on_a_robot(ros_env, listener, tmp_path, "eval", lambda obs: rng.uniform(-3.0, 3.0, 1), 5)
    assert np.mean(learned) > max(random), (learned, random)


def returns_on_a_robot(ros_env, listener, tmp_path, name: str, act, episodes: int) -> list[float]:
    """Episode returns with act(obs) -> action through the topic env, on a fresh lockstep robot."""
    import dataclasses

    from helpers import stop
    from rswa_actor.topic_env import TopicEnv

    node, _ = listener
    proc = robot(ros_env, tmp_path, name)
    env = TopicEnv(dataclasses.replace(load_spec(str(PENDULUM)), timeout=60.0), name, context=node.context)  # start-up
    returns = []
    try:
        for _ in range(episodes):
            obs, _ = env.reset()
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(act(obs))
                total, done = total + reward, terminated or truncated
            returns.append(total)
    finally:
        env.close()
        stop(proc)
    return returns


@pytest.mark.process
def test_rswa_trains_on_a_robot_whose_driver_publishes_best_effort(ros_env, tmp_path, listener):
    """`rswa train --robots robot0` on a robot publishing joint_states best effort, as sensor drivers
    do: the actor's topic env reads it as offered, and the learner makes its updates."""
    import os
    import signal

    from helpers import rswa_train, spin_until, stats_records, stop

    node, executor = listener
    proc = robot(ros_env, tmp_path, "robot0", "state_reliability:=best_effort")
    out, train, output = tmp_path / "run", None, ""
    try:
        train = rswa_train(ros_env, out, steps=10**6, actors=1, robots="robot0", no_record=True,
                           extra=[f"env={PENDULUM_ID}", "eval_episodes=0"])
        spin_until(executor, lambda: any(r["update_step"] >= 500 for r in stats_records(out)), 240, "500 updates")
    finally:
        if train is not None:
            os.killpg(train.pid, signal.SIGINT)
            output = train.communicate(timeout=120)[0]
        stop(proc)
    assert train.returncode == 130, output[-3000:]
    assert "Traceback" not in node_log(out, "actor-0").read_text()


# --- deployment: the policy node on the robot's own topics ---
FIXTURE_POLICY = ROOT / "tests" / "fixtures" / "pendulum_policy.safetensors"  # how it was made: fixtures/README.md


def steps_until_the_pole_falls(states) -> int | None:
    return next((k for k, s in enumerate(states) if abs(s[1]) > 0.2), None)


class RobotWatch:
    """This process watching the robot under /namespace: every state it publishes and every command
    it gets, and its reset service."""

    def __init__(self, node, namespace: str, reliability):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger

        self.states, self.commands = [], []
        self.state_sub = node.create_subscription(
            JointState, f"/{namespace}/joint_states",
            lambda m: self.states.append(np.asarray([*m.position, *m.velocity], np.float32)),
            QoSProfile(depth=1000, reliability=reliability))
        node.create_subscription(Float64MultiArray, f"/{namespace}/command",
                                 lambda m: self.commands.append(list(m.data)),
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.reset = node.create_client(Trigger, f"/{namespace}/reset")

    def robot_up(self) -> bool:
        return bool(self.state_sub.get_publisher_count()) and self.reset.service_is_ready()

    def states_after_a_reset(self, executor, n: int = 400) -> int:
        """Once the policy node acts (a command other than the safe zero), resets the robot and
        watches n states or a fall; returns the index of the first state after the reset."""
        from helpers import spin_until
        from std_srvs.srv import Trigger

        spin_until(executor, lambda: any(c != [0.0] for c in self.commands), 60, "the policy node's first action")
        future = self.reset.call_async(Trigger.Request())
        spin_until(executor, future.done, 30, "the reset")
        start = len(self.states)
        spin_until(executor, lambda: len(self.states) >= start + n or steps_until_the_pole_falls(self.states[start:]),
                   60, f"{n} states after the reset, or a fall")
        return start


@pytest.mark.process
def test_the_policy_node_on_the_robot_node_acts_as_exported_and_outlasts_random(ros_env, tmp_path, listener):
    """The policy node reads the robot's JointState through the env config the policy trained on, and
    answers each state with the exported policy's deterministic action; the robot's control loop runs
    at 100 Hz (4x real time), holding the newest command. A learned policy keeps the pole up for 400
    steps after a reset; random actions on a lockstep robot drop it within a few dozen."""
    from helpers import spin_until, start_node, stop
    from rclpy.qos import ReliabilityPolicy
    from rswa_core.run.export import load_policy

    node, executor = listener
    watch = RobotWatch(node, "p", ReliabilityPolicy.RELIABLE)
    states, commands = watch.states, watch.commands
    procs = [robot(ros_env, tmp_path, "p", "rate:=100.0")]
    try:
        spin_until(executor, watch.robot_up, 60, "the robot")
        procs.append(start_node("rswa_actor.policy_node", [
            f"policy_file:={FIXTURE_POLICY}", f"env_config:={PENDULUM}", "robot_namespace:=p", "max_obs_age:=0.5",
            "autostart:=true"], ros_env, tmp_path / "policy.log"))
        # Until its first observation it sends the safe action (zero); then the policy's.
        start = watch.states_after_a_reset(executor)
        kept_up = steps_until_the_pole_falls(states[start:]) or len(states) - start
    finally:
        stop(*procs)
    log = (tmp_path / "policy.log").read_text()
    assert "Traceback" not in log and "active: /p/joint_states -> /p/command" in log, log

    # Every action is the exported policy's for a state the robot published, in the robot's order;
    # only the safe action (zero) before the first state is not.
    policy, _ = load_policy(str(FIXTURE_POLICY))
    expected = np.stack([np.clip(policy.act(s, deterministic=True)[1], -3.0, 3.0) for s in states])[:, 0]
    acted = commands[next(i for i, c in enumerate(commands) if c != [0.0]):]
    at = 0
    for c in acted:
        matches = np.flatnonzero(np.abs(expected[at:] - c[0]) <= 1e-6)
        assert matches.size, f"action {c} answers no state the robot published (after state {at})"
        at += int(matches[0])
    assert len(acted) >= 300

    # The random policy, through the topic env on a lockstep robot: its return is its length.
    rng = np.random.default_rng(0)
    random_lengths = returns_on_a_robot(ros_env, listener, tmp_path, "q", lambda obs: rng.uniform(-3.0, 3.0, 1), 10)
    assert kept_up >= 400 > max(random_lengths), (kept_up, random_lengths)


@pytest.mark.process
def test_the_policy_node_drives_a_best_effort_robot_that_comes_up_after_it(ros_env, tmp_path, listener):
    """The policy node starts first, with no publisher of joint_states to read the QoS of. When the
    robot comes up publishing best effort, it reads it again as offered, and keeps the pole up. With
    reliability:=reliable against that robot, it says once why they cannot match."""
    import subprocess
    import sys

    from helpers import spin_until, start_node, stop
    from rclpy.qos import ReliabilityPolicy

    node, executor = listener
    watch = RobotWatch(node, "p", ReliabilityPolicy.BEST_EFFORT)
    states = watch.states
    common = [f"policy_file:={FIXTURE_POLICY}", f"env_config:={PENDULUM}", "robot_namespace:=p", "max_obs_age:=0.5",
              "autostart:=true"]
    strict_args = [a for p in [*common, "reliability:=reliable"] for a in ("-p", p)]
    procs = [start_node("rswa_actor.policy_node", common, ros_env, tmp_path / "policy.log"),
             subprocess.Popen([sys.executable, "-m", "rswa_actor.policy_node", "--ros-args", *strict_args,
                               "-r", "__node:=strict", "-r", "/p/command:=/p/strict_command"],  # it drives nothing
                              env=ros_env, stdout=open(tmp_path / "strict.log", "w"), stderr=subprocess.STDOUT,
                              start_new_session=True)]
    try:
        spin_until(executor, lambda: "reading /p/joint_states reliable" in (tmp_path / "policy.log").read_text(), 60,
                   "the policy node up, before the robot")
        procs.append(robot(ros_env, tmp_path, "p", "rate:=100.0", "state_reliability:=best_effort"))
        spin_until(executor, watch.robot_up, 60, "the robot")
        start = watch.states_after_a_reset(executor)
        spin_until(executor, lambda: "cannot match" in (tmp_path / "strict.log").read_text(), 30, "the warning")
    finally:
        stop(*procs)
    assert steps_until_the_pole_falls(states[start:]) is None
    log = (tmp_path / "policy.log").read_text()
    assert "reading /p/joint_states best_effort, volatile, as its 1 publisher offer" in log, log
    strict = (tmp_path / "strict.log").read_text()
    assert strict.count("cannot match") == 1, strict
    assert ("/p/joint_states: its publisher rswa_mujoco_robot offers best_effort, volatile, and this reader asks "
            "reliable, volatile: they cannot match") in strict, strict


@pytest.mark.process
def test_reward_and_termination_from_topics_and_a_missed_deadline(ros_env, tmp_path, listener):
    """This process plays the robot: it answers each action with a JointState, a reward (Float64) and
    a done flag (Bool), and answers the third action 0.15 s late. The env returns the published
    reward and flag, counts the one missed deadline and says so."""
    import dataclasses
    import time

    from rswa_core.acting.topic_spec import Signal
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64, Float64MultiArray

    node, executor = listener
    spec = dataclasses.replace(load_spec(str(PENDULUM)), reward=Signal(topic="reward"), terminated=Signal(topic="done"),
                               reset_service="", timeout=30.0)
    state_pub = node.create_publisher(JointState, "/t/joint_states", 10)
    reward_pub, done_pub = node.create_publisher(Float64, "/t/reward", 10), node.create_publisher(Bool, "/t/done", 10)
    answered = []

    def answer(msg):
        k = len(answered)
        if k == 3:
            time.sleep(0.15)  # the robot is late once
        state_pub.publish(JointState(name=["slider", "hinge"], position=[0.01 * k, 0.0], velocity=[0.0, msg.data[0]]))
        reward_pub.publish(Float64(data=10.0 + k))
        done_pub.publish(Bool(data=k == 5))
        answered.append(msg.data[0])

    node.create_subscription(Float64MultiArray, "/t/command", answer, 10)
    spinning = threading.Event()
    spinning.set()

    def spin():  # the robot's side answers while env.step() waits on this thread
        while spinning.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    env = topic_env(listener, spec, "t")
    try:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1) as pool:  # no reset service: reset() waits for a state after its call
            reset = pool.submit(env.reset)
            while not reset.done():
                state_pub.publish(JointState(name=["slider", "hinge"], position=[0.0, 0.0], velocity=[0.0, 0.0]))
                time.sleep(0.02)
            reset.result()
        results = [env.step([0.5]) for _ in range(6)]
    finally:
        spinning.clear()
        spinner.join()
        env.close()
    assert [r[1] for r in results] == [10.0, 11.0, 12.0, 13.0, 14.0, 15.0]
    assert [r[2] for r in results] == [False] * 5 + [True] and not any(r[3] for r in results)
    np.testing.assert_allclose(results[2][0], [0.02, 0.0, 0.0, 0.5])
    assert results[3][4]["late_s"] >= 0.1 and env.missed_deadlines >= 1
    assert env.deadline_report().startswith(f"{env.missed_deadlines} of 6 steps missed the 40 ms deadline")
    assert env.deadline_report() is None  # said once until more are missed
