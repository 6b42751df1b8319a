"""Deployment: `rswa export` and the policy node (a lifecycle node) against a real process that
plays the robot's observation and command topics."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from helpers import ROOT

from rswa_core.config import load_config
from rswa_core.run.export import PolicyFileError, export_policy, load_policy
from rswa_core.run.local import run_local
from rswa_core.run.trainer import Trainer


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A short TD3 + RSWA run on InvertedPendulum-v5, with its checkpoint."""
    run_dir = tmp_path_factory.mktemp("deploy") / "run"
    cfg = load_config("default", {"algo": "td3", "total_env_steps": 400, "warmup_steps": 200, "eval_episodes": 0,
                                  "stop_at_return": None, "ensemble": {"k": 2}, "network": {"hidden": [32, 32]}})
    trainer = Trainer.start(cfg, run_dir, "local", log=lambda _: None)
    run_local(trainer, log=lambda _: None)
    return run_dir, trainer


def test_export_holds_the_runs_policy_and_no_pickle(trained_run, tmp_path):
    run_dir, trainer = trained_run
    path = tmp_path / "policy.safetensors"
    meta = export_policy(run_dir, path)
    assert meta["format"] == "rswa-policy-1" and meta["env"] == "InvertedPendulum-v5" and meta["update_step"] == "200"
    raw = path.read_bytes()
    header = json.loads(raw[8:8 + struct.unpack("<Q", raw[:8])[0]])  # safetensors: a JSON header, then tensors
    assert json.loads(header["__metadata__"]["spec"])["obs_dim"] == 4 and b"\x80\x04" not in raw[:200]
    policy, _ = load_policy(path, obs_dim=4, action_dim=1)
    obs = np.random.default_rng(0).standard_normal((20, 4)).astype(np.float32)
    with torch.no_grad():
        expected = torch.tanh(trainer.learner.actor.net(torch.from_numpy(obs))).numpy() * 3.0  # the env's [-3, 3]
    got = np.stack([policy.act(o, deterministic=True)[1] for o in obs])
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.process  # the policy node in its own process
def test_a_policy_file_that_does_not_fit_is_refused(trained_run, tmp_path):
    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    with pytest.raises(PolicyFileError, match="a policy for obs 4 / action 1, not obs 17 / action 6"):
        load_policy(path, obs_dim=17, action_dim=6)
    (tmp_path / "junk").write_bytes(b"\x00" * 64)
    with pytest.raises(PolicyFileError, match="not a safetensors file"):
        load_policy(tmp_path / "junk")
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(2)}, str(tmp_path / "other.safetensors"))
    with pytest.raises(PolicyFileError, match="not an rswa policy file"):
        load_policy(tmp_path / "other.safetensors")
    with pytest.raises(PolicyFileError, match="no policy file"):
        load_policy(tmp_path / "missing")
    cli = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "export", str(tmp_path), "-o",
                          str(tmp_path / "x.safetensors")], capture_output=True, text=True)
    assert cli.returncode == 2 and cli.stderr.count("\n") == 1 and "not a run directory" in cli.stderr


@pytest.mark.process
def test_the_policy_node_acts_clips_and_falls_back_to_the_safe_action(trained_run, tmp_path, ros_env, listener):
    """Observations from this process, actions back: the exported policy's deterministic action,
    clipped to tighter configured bounds; NaN and a silent robot give the safe action (zero), each
    said once; acting resumes with the next good observation."""
    from helpers import spin_until, start_node, stop
    from std_msgs.msg import Float64MultiArray

    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    policy, _ = load_policy(path)
    node, executor = listener
    actions: list[list[float]] = []
    node.create_subscription(Float64MultiArray, "robot/command", lambda m: actions.append(list(m.data)), 100)
    obs_pub = node.create_publisher(Float64MultiArray, "robot/obs", 10)
    log = tmp_path / "policy.log"
    proc = start_node("rswa_actor.policy_node", [f"policy_file:={path}", "obs_topic:=robot/obs",
                                                 "action_topic:=robot/command", "obs_dim:=4", "action_dim:=1",
                                                 "action_low:=[-0.5]", "action_high:=[0.5]", "max_obs_age:=0.2",
                                                 "autostart:=true"], ros_env, log)
    try:
        # Active with no observation yet: the safe action.
        spin_until(executor, lambda: actions, 60, "the node's first (safe) action")
        assert actions[-1] == [0.0]
        rng = np.random.default_rng(1)
        for _ in range(30):
            obs = rng.standard_normal(4).astype(np.float32)
            expected = float(np.clip(policy.act(obs, deterministic=True)[1][0], -0.5, 0.5))
            actions.clear()
            obs_pub.publish(Float64MultiArray(data=obs.astype(float).tolist()))
            spin_until(executor, lambda: any(math.isclose(a[0], expected, abs_tol=1e-5) for a in actions), 10,
                       f"the action {expected} for {obs}")
        assert all(-0.5 <= a[0] <= 0.5 for a in actions)
        obs_pub.publish(Float64MultiArray(data=[float("nan")] * 4))
        spin_until(executor, lambda: "NaN or inf in the observation" in log.read_text(), 10, "the NaN to be told")
        # Silence: observations stop, and after max_obs_age the safe action keeps going out.
        actions.clear()
        start = time.monotonic()
        spin_until(executor, lambda: len(actions) >= 20 and time.monotonic() - start > 0.5, 10, "safe actions")
        assert actions[-10:] == [[0.0]] * 10
        obs_pub.publish(Float64MultiArray(data=[0.1, 0.0, 0.0, 0.0]))
        spin_until(executor, lambda: "acting again" in log.read_text(), 10, "acting to resume")
    finally:
        stop(proc)
    text = log.read_text()
    # Each reason once per spell of safe actions (a slow VM may add a stale spell between observations).
    assert text.count("NaN or inf in the observation") == 1, text
    assert 1 <= text.count("observation is") <= text.count("acting again") + 1, text


@pytest.mark.process
@pytest.mark.parametrize("params, message", [
    (["obs_dim:=17", "autostart:=true"], "a policy for obs 4 / action 1, not obs 17 / action 1"),
    (["obs_dim:=four"], "parameter obs_dim must be an integer, not 'four'"),
    (["safe_action:=brake"], "parameter safe_action must be one of zero, hold, not 'brake'"),
    (["max_obs_age:=-1"], "parameter max_obs_age must be in [0.0001, 3600], not -1.0"),
    (["env_config:=WIDER", "autostart:=true"], "a policy for obs 4 / action 1, not obs 7 / action 1"),
    (["env_config:=PENDULUM", "obs_topic:=x", "autostart:=true"], "obs_topic/action_topic and env_config exclude"),
    (["robot_namespace:=robot0", "autostart:=true"], "robot_namespace applies with env_config only"),
    (["stop_action:=[5.0]", "autostart:=true"], "stop_action [5.0] must have 1 values within the action bounds"),
])
def test_the_policy_node_refuses_bad_setups_with_one_line(trained_run, tmp_path, ros_env, params, message):
    import yaml

    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    pendulum = ROOT / "src" / "rswa_sim" / "config" / "inverted_pendulum.yaml"
    wider = yaml.safe_load(pendulum.read_text())  # the pendulum's config and 3 values more
    wider["observation"].append({"topic": "imu", "type": "std_msgs/msg/Float64MultiArray", "size": 3})
    (tmp_path / "wider.yaml").write_text(yaml.safe_dump(wider))
    configs = {"env_config:=PENDULUM": f"env_config:={pendulum}",
               "env_config:=WIDER": f"env_config:={tmp_path / 'wider.yaml'}"}
    args = [a for p in [f"policy_file:={path}", *params] for a in ("-p", configs.get(p, p))]
    result = subprocess.run([sys.executable, "-m", "rswa_actor.policy_node", "--ros-args", *args],
                            env=ros_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_node_parameters_take_integers_for_numbers_and_refuse_other_kinds():
    from rswa_ros.params import typed

    assert typed("max_obs_age", 1, 0.1) == 1.0 and isinstance(typed("max_obs_age", 1, 0.1), float)
    assert typed("action_low", [-1, 2], [math.nan]) == [-1.0, 2.0]
    assert typed("overrides", ["a=1"], [""]) == ["a=1"]
    for name, value, default, message in (("seed", True, 0, "an integer"), ("seed", 1.5, 0, "an integer"),
                                          ("out", 3, "", "a string"), ("save_replay", 1, False, "true or false"),
                                          ("overrides", "a=1", [""], "a list of str")):
        with pytest.raises(ValueError, match=f"parameter {name} must be {message}"):
            typed(name, value, default)


@pytest.mark.process
def test_the_policy_node_is_brought_up_through_its_lifecycle(trained_run, tmp_path, ros_env, listener):
    """Without autostart it waits unconfigured; configure and activate over its change_state
    service make it act, deactivate stops it, and a configure that fails leaves it unconfigured."""
    from helpers import spin_until, start_node, stop
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from std_msgs.msg import Float64MultiArray

    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    node, executor = listener
    actions = []
    node.create_subscription(Float64MultiArray, "rswa/robot/action", lambda m: actions.append(list(m.data)), 100)
    obs_pub = node.create_publisher(Float64MultiArray, "rswa/robot/observation", 10)
    change = node.create_client(ChangeState, "rswa_policy/change_state")
    get = node.create_client(GetState, "rswa_policy/get_state")

    def call(client, request, seconds=10.0):
        """The reply, or None: a reply can be lost while discovery still matches the client's reply
        reader (rmw_fastrtps: "failed to send response (timeout)")."""
        future = client.call_async(request)
        deadline = time.monotonic() + seconds
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        return None

    def state():
        for _ in range(3):  # asking again is harmless
            reply = call(get, GetState.Request())
            if reply is not None:
                return reply.current_state.label
        raise AssertionError("no reply from get_state in 3 tries")

    def transition(tid, to: str) -> bool:
        """Whether the node made the transition: its reply, or where a reply was lost, its state."""
        reply = call(change, ChangeState.Request(transition=Transition(id=tid)), 20.0)
        return reply.success if reply is not None else state() == to

    good = start_node("rswa_actor.policy_node", [f"policy_file:={path}"], ros_env, tmp_path / "good.log")
    bad = subprocess.Popen([sys.executable, "-m", "rswa_actor.policy_node", "--ros-args", "-p", f"policy_file:={path}",
                            "-p", "obs_dim:=9", "-r", "__node:=rswa_policy_bad"], env=ros_env,
                           stdout=open(tmp_path / "bad.log", "w"), stderr=subprocess.STDOUT, start_new_session=True)
    try:
        spin_until(executor, lambda: change.service_is_ready() and get.service_is_ready(), 60, "its services")
        assert state() == "unconfigured"
        obs_pub.publish(Float64MultiArray(data=[0.0] * 4))
        assert transition(Transition.TRANSITION_CONFIGURE, "inactive") and state() == "inactive"
        assert transition(Transition.TRANSITION_ACTIVATE, "active") and state() == "active"
        spin_until(executor, lambda: actions, 20, "actions once active")
        assert transition(Transition.TRANSITION_DEACTIVATE, "inactive") and state() == "inactive"
        drain = time.monotonic() + 0.5  # what was sent while active may still be on its way
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.05)
        actions.clear()
        obs_pub.publish(Float64MultiArray(data=[0.0] * 4))
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert actions == [], "an inactive node publishes nothing"
        bad_change = node.create_client(ChangeState, "rswa_policy_bad/change_state")
        spin_until(executor, bad_change.service_is_ready, 60, "the other node's service")
        configure = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE))
        reply = call(bad_change, configure, 20.0) or call(bad_change, configure, 20.0)  # refused: no state changes
        assert reply is not None and not reply.success
    finally:
        stop(good, bad)
    assert "configure refused" in (tmp_path / "bad.log").read_text()


@pytest.mark.process
@pytest.mark.parametrize("how", ["deactivate", "shutdown", "SIGINT", "SIGTERM"])
def test_the_policy_node_stops_the_robot_when_it_stops_acting(trained_run, tmp_path, ros_env, listener, how):
    """While it drives the robot, each way of stopping the node sends the configured stop command
    (not the last action, not silence), which the robot acknowledges, and nothing after it."""
    import signal

    from helpers import spin_until, start_node, stop
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from std_msgs.msg import Float64MultiArray

    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    node, executor = listener
    received: list[list[float]] = []
    node.create_subscription(Float64MultiArray, "robot/command", lambda m: received.append(list(m.data)), 1000)
    obs_pub = node.create_publisher(Float64MultiArray, "robot/obs", 10)
    change = node.create_client(ChangeState, "rswa_policy/change_state")
    log = tmp_path / "policy.log"
    proc = start_node("rswa_actor.policy_node", [f"policy_file:={path}", "obs_topic:=robot/obs",
                                                 "action_topic:=robot/command", "action_low:=[-0.5]",
                                                 "action_high:=[0.5]", "stop_action:=[0.25]", "max_obs_age:=5.0",
                                                 "autostart:=true"], ros_env, log)
    observation = Float64MultiArray(data=[0.3, -0.1, 0.05, 0.2])
    try:
        spin_until(executor, lambda: change.service_is_ready() and obs_pub.get_subscription_count(), 60,
                   "the policy node")

        def acting() -> bool:
            obs_pub.publish(observation)
            return len(received) >= 5
        spin_until(executor, acting, 30, "actions for observations")
        assert [0.25] not in received, "the stop command is not an action of this policy"
        if how in ("deactivate", "shutdown"):
            tid = Transition.TRANSITION_DEACTIVATE if how == "deactivate" else Transition.TRANSITION_ACTIVE_SHUTDOWN
            future = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
            # The reply may be lost while discovery matches the client's reply reader: the robot's
            # stop command is what this waits for.
            spin_until(executor, lambda: (obs_pub.publish(observation), future.done() or [0.25] in received)[1],
                       30, how)
            assert not future.done() or future.result().success
        else:
            proc.send_signal(getattr(signal, how))
            spin_until(executor, lambda: (obs_pub.publish(observation), proc.poll() is not None)[1], 30,
                       "the node to exit")
            assert proc.returncode == 0, log.read_text()
        spin_until(executor, lambda: [0.25] in received, 10, "the stop command")
        drain = time.monotonic() + 0.5  # observations keep coming: nothing may answer them now
        while time.monotonic() < drain:
            obs_pub.publish(observation)
            executor.spin_once(timeout_sec=0.05)
    finally:
        stop(proc)
    assert received[-1] == [0.25] and received.count([0.25]) == 1, received[-5:]
    text = log.read_text()
    assert "stop command [0.25] sent" in text and "not acknowledged" not in text, text


def test_an_error_in_a_transition_still_stops_the_robot(trained_run, tmp_path, ros_env, monkeypatch):
    """The node's own process, its robot beside it: the stop command's first publish fails while it
    deactivates, the transition raises, and the lifecycle's error handling (on_error) sends it again
    before the node goes back to unconfigured."""
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from rswa_actor.policy_node import PolicyNode

    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(k, ros_env[k])
    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    params = {"policy_file": str(path), "obs_topic": "robot/obs", "action_topic": "robot/command",
              "stop_action": "[0.25]", "max_obs_age": "5.0", "autostart": "true"}
    rclpy.init(args=["--ros-args", *[a for k, v in params.items() for a in ("-p", f"{k}:={v}")]])
    try:
        policy = PolicyNode(threading.Event())
        robot = rclpy.create_node("robot")
        received = []
        robot.create_subscription(Float64MultiArray, "robot/command", lambda m: received.append(list(m.data)), 100)
        obs_pub = robot.create_publisher(Float64MultiArray, "robot/obs", 10)
        executor = SingleThreadedExecutor()
        for n in (policy, robot):
            executor.add_node(n)
        deadline = time.monotonic() + 30
        while len(received) < 3 and time.monotonic() < deadline:
            obs_pub.publish(Float64MultiArray(data=[0.3, -0.1, 0.05, 0.2]))
            executor.spin_once(timeout_sec=0.05)
        assert len(received) >= 3, "the node acts"
        publish = policy.action_pub.publish
        failures = []

        def fails_once(msg):
            if not failures:
                failures.append(msg)
                raise RuntimeError("the middleware refused the message")
            publish(msg)
        monkeypatch.setattr(policy.action_pub, "publish", fails_once)
        policy.trigger_deactivate()
        deadline = time.monotonic() + 10
        while [0.25] not in received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert failures and received[-1] == [0.25]
        assert policy._state_machine.current_state[1] == "unconfigured"
        executor.shutdown()
        policy.destroy_node()
        robot.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.process
def test_ros2_param_set_does_what_the_declaration_says(trained_run, tmp_path, ros_env, listener):
    """Through the policy node's set_parameters service, as `ros2 param set` calls it: a read-only
    parameter is refused with its reason, a value out of range or of the wrong kind is refused, an
    integer is taken for a float, and a dynamic one takes effect at once (max_obs_age: the safe
    action goes out only while the newest observation is older than it)."""
    from helpers import spin_until, start_node, stop
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    run_dir, _ = trained_run
    path = tmp_path / "policy.safetensors"
    export_policy(run_dir, path)
    node, executor = listener
    received: list[float] = []
    node.create_subscription(Float64MultiArray, "robot/command", lambda m: received.append(time.monotonic()), 1000)
    obs_pub = node.create_publisher(Float64MultiArray, "robot/obs", 10)
    client = node.create_client(SetParameters, "rswa_policy/set_parameters")
    log = tmp_path / "policy.log"
    proc = start_node("rswa_actor.policy_node", [f"policy_file:={path}", "obs_topic:=robot/obs",
                                                 "action_topic:=robot/command", "max_obs_age:=0.2",
                                                 "autostart:=true"], ros_env, log)

    def set_parameter(name, value):
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        spin_until(executor, future.done, 20, f"set {name}")
        return future.result().results[0]

    def messages_within(seconds: float) -> int:
        before, end = len(received), time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        return len(received) - before

    try:
        spin_until(executor, lambda: client.service_is_ready() and len(received) > 10, 60,
                   "the node's safe actions (no observation yet)")
        refused = set_parameter("policy_file", "other.safetensors")
        assert not refused.successful and "read-only" in refused.reason
        for name, value, reason in (("max_obs_age", -1.0, "max_obs_age"), ("max_obs_age", 5000, "[0.0001, 3600]"),
                                    ("safe_action", 3, "must be a string"), ("safe_action", "brake", "zero, hold")):
            result = set_parameter(name, value)
            assert not result.successful and reason in result.reason, (name, value, result.reason)
        assert set_parameter("max_obs_age", 100).successful  # an integer for a float
        obs_pub.publish(Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0]))
        spin_until(executor, lambda: "parameters now: max_obs_age 100 s" in log.read_text(), 10, "the change logged")
        messages_within(0.3)  # the observation's action and what was on its way
        assert messages_within(1.0) == 0, "fresh for 100 s: no safe action"
        assert set_parameter("max_obs_age", 0.2).successful
        assert messages_within(1.0) > 20, "older than 0.2 s: the safe action goes out again"
    finally:
        stop(proc)
