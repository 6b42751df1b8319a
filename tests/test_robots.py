"""Training on a robot's ROS 2 topics: the topic env spec (ros:CONFIG.yaml), the MuJoCo robot node that
stands in for hardware, the topic env against it, and the whole loop with a learner and two actors,
each on its own robot."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from conftest import ROOT

from rswa_core.config import ConfigError, TrainConfig
from rswa_core.envs import EnvError, make_env
from rswa_core.topic_spec import SpecError, load_spec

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
    (lambda c: c.update(reward="rswa_sim.tasks:no_such_function"), "has no function 'no_such_function'"),
    (lambda c: c.update(reward="no_such_module:f"), "cannot import 'no_such_module'"),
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
    assert str(e.value).startswith(f"ros:{path}: ") or "function" in str(e.value) or "import" in str(e.value)


def test_a_missing_or_broken_topic_env_config_is_one_line(tmp_path):
    with pytest.raises(SpecError, match="cannot read the topic env config"):
        make_env(f"ros:{tmp_path / 'nothing.yaml'}")
    (tmp_path / "bad.yaml").write_text("observation: [\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        make_env(f"ros:{tmp_path / 'bad.yaml'}")


# --- over DDS: the robot node in its own process, the topic env in this one ---
def robot(ros_env, tmp_path, namespace: str, *params: str):
    """A lockstep MuJoCo robot node under /namespace."""
    import subprocess
    import sys

    args = [a for p in ["rate:=0.0", *params] for a in ("-p", p)]
    return subprocess.Popen([sys.executable, "-m", "rswa_sim.robot_node", "--ros-args", *args, "-r",
                             f"__ns:=/{namespace}"], env=ros_env, stdout=open(tmp_path / f"{namespace}.log", "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def topic_env(listener, spec, namespace: str):
    from rswa_actor.topic_env import TopicEnv

    node, _ = listener
    return TopicEnv(spec, namespace, context=node.context)


@pytest.mark.process
@pytest.mark.parametrize("action_type", ["std_msgs/msg/Float64MultiArray", "trajectory_msgs/msg/JointTrajectory"])
def test_the_topic_env_on_the_robot_node_is_inverted_pendulum(ros_env, tmp_path, listener, action_type):
    """Reset through the service, then every step equals Gymnasium's from the same state: the
    observation (float32 of the JointState), the reward and the termination."""
    import dataclasses

    import gymnasium as gym
    from conftest import stop

    spec = load_spec(str(PENDULUM))
    spec = dataclasses.replace(spec, timeout=30.0, action=dataclasses.replace(
        spec.action, type=action_type, joints=("slider",) if action_type.endswith("JointTrajectory") else ()))
    proc = robot(ros_env, tmp_path, "robot0", f"command_type:={action_type}")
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
def test_bad_robot_input_is_one_line_naming_the_topic_and_field(ros_env, tmp_path, listener):
    """A topic env without a reset service on a JointState topic this test publishes: each bad
    message is a RobotUnavailable that names the topic and the field, and a good one works after it."""
    import dataclasses

    from rswa_actor.topic_env import RobotUnavailable
    from sensor_msgs.msg import JointState

    node, _ = listener
    spec = dataclasses.replace(load_spec(str(PENDULUM)), reset_service="", timeout=1.0)
    env = topic_env(listener, spec, "bad")
    pub = node.create_publisher(JointState, "/bad/joint_states", 10)
    sending = {"msg": None}
    done = threading.Event()

    def publish_loop():  # reset() waits for a message newer than its call
        while not done.wait(0.02):
            if sending["msg"] is not None:
                pub.publish(sending["msg"])

    sender = threading.Thread(target=publish_loop, daemon=True)
    sender.start()
    cases = [
        (None, "no message on /bad/joint_states within 1 s after the reset"),
        (JointState(name=["slider"], position=[0.0], velocity=[0.0]), "/bad/joint_states: JointState has no joint 'hinge'"),
        (JointState(name=["slider", "hinge"], position=[0.0, 0.0], velocity=[0.0]),
         "/bad/joint_states: JointState.velocity has 1 values for 2 names"),
        (JointState(name=["hinge", "slider"], position=[0.0, float("nan")], velocity=[0.0, 0.0]),
         "/bad/joint_states: JointState.position of 'slider' is nan"),
    ]
    try:
        for msg, message in cases:
            sending["msg"] = msg
            with pytest.raises(RobotUnavailable) as e:
                env.reset()
            assert str(e.value) == message or str(e.value).startswith(message), str(e.value)
            assert "\n" not in str(e.value)
        # The joints in another order than the config's: picked by name.
        sending["msg"] = JointState(name=["hinge", "slider"], position=[0.2, 0.1], velocity=[0.4, 0.3])
        obs, _ = env.reset()
        np.testing.assert_allclose(obs, [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    finally:
        done.set()
        sender.join()
        env.close()


@pytest.mark.process
def test_the_robot_node_refuses_a_bad_command_once_and_holds(ros_env, tmp_path, listener):
    from conftest import spin_until, stop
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
