"""The bring-up: rswa_bringup.nodes says what a run and a deployment start, and both `rswa train`
and the launch files use it. No wheel of `launch` or `launch_ros` exists for this Python, so the
launch files are held to being thin adapters of that one function; the function, the parameter
files and `--params-file` are tested here with real nodes."""

from __future__ import annotations

import ast
import math
import subprocess
import sys

import pytest
import yaml
from helpers import ROOT

from rswa_bringup.nodes import (DEPLOY_ARGUMENTS, KINDS, PARAMS_DIR, TRAIN_ARGUMENTS, deploy_from_arguments,
                                parameter_text, train_from_arguments)
from rswa_core.config import load_config
from rswa_core.run.run_dir import CHECKPOINT
from rswa_ros.params import as_param, checked

LAUNCH_DIR = ROOT / "src" / "rswa_bringup" / "launch"


def declared(kind: str) -> dict:
    """The PARAMETERS a kind of node declares."""
    from rswa_actor.actor_node import PARAMETERS as actor
    from rswa_actor.policy_node import PARAMETERS as policy
    from rswa_learner.learner_node import PARAMETERS as learner
    from rswa_recorder.recorder_node import PARAMETERS as recorder
    from rswa_sim.robot_node import PARAMETERS as robot

    return {"learner": learner, "actor": actor, "recorder": recorder, "policy": policy, "robot": robot}[kind]


KIND_OF = {"rswa_learner.learner_node": "learner", "rswa_actor.actor_node": "actor",
           "rswa_recorder.recorder_node": "recorder", "rswa_actor.policy_node": "policy",
           "rswa_sim.robot_node": "robot"}


def assert_declared(node) -> None:
    """Every parameter a node spec sets is one its node declares, with a value it takes."""
    params = declared(KIND_OF[node.module])
    for name, value in node.parameters.items():
        if name == "use_sim_time":  # every rclpy node's own
            assert value is True
            continue
        assert name in params, f"{node.name} has no parameter {name}"
        checked(name, yaml.safe_load(parameter_text(value)), as_param(params[name]))


def test_train_launch_starts_the_recorder_the_learner_and_n_actors_each_named_apart(tmp_path):
    nodes = train_from_arguments({"config": "default", "actors": "3", "out": str(tmp_path / "run"),
                                  "overrides": "seed=7,ensemble.k=3", "use_sim_time": "true"})
    assert [n.role for n in nodes] == ["recorder", "learner", "actor-0", "actor-1", "actor-2"]
    assert [n.name for n in nodes] == ["rswa_recorder", "rswa_learner", "rswa_actor_0", "rswa_actor_1", "rswa_actor_2"]
    assert len({n.name for n in nodes}) == len(nodes), "ros2 param list /NODE names one node"
    learner = nodes[1].parameters
    assert learner["config"] == "default" and learner["out"] == str((tmp_path / "run").resolve())
    assert [n.ends_run for n in nodes] == [False, True, False, False, False], "the learner's exit ends the run"
    assert learner["overrides"] == ["seed=7", "ensemble.k=3"]
    cfg = load_config("default", {"seed": 7, "ensemble": {"k": 3}})
    assert [n.parameters["seed"] for n in nodes[2:]] == [cfg.seed + 1_000_000 + 1000 * i for i in range(3)]
    assert {n.parameters["env"] for n in nodes[2:]} == {cfg.env}
    assert all(n.parameters["use_sim_time"] is True for n in nodes)
    assert nodes[0].parameters["bag"] == str((tmp_path / "run" / "bag").resolve())
    for node in nodes:
        assert_declared(node)
        assert node.params_files == (PARAMS_DIR / f"{KIND_OF[node.module]}.yaml",)


def test_a_run_directory_with_a_checkpoint_is_continued_and_robots_get_an_actor_each(tmp_path):
    run = tmp_path / "run"
    (run / CHECKPOINT).parent.mkdir(parents=True)
    (run / CHECKPOINT).write_bytes(b"")
    nodes = train_from_arguments({"out": str(run), "robots": "robot0, robot1", "record": "false"})
    assert [n.role for n in nodes] == ["learner", "actor-0", "actor-1"]
    assert nodes[0].parameters["resume"] == str(run.resolve()) and "config" not in nodes[0].parameters
    assert [n.parameters["robot_namespace"] for n in nodes[1:]] == ["robot0", "robot1"]
    assert {n.parameters["min_subscribers"] for n in nodes[1:]} == {1}, "no recorder to wait for"


@pytest.mark.parametrize("arguments, message", [
    ({"record": "yes"}, "launch argument record must be true or false, not 'yes'"),
    ({"actors": "0"}, "launch argument actors must be >= 1"),
    ({"overrides": "ensemble.k=0"}, "ensemble.k must be >= 1"),
])
def test_a_bad_launch_argument_is_one_line(arguments, message):
    with pytest.raises(ValueError, match=message):
        train_from_arguments(arguments)


def test_deploy_launch_starts_the_policy_node_and_a_mujoco_robot_on_its_topics():
    nodes = deploy_from_arguments({"policy_file": "p.safetensors", "env_config": "e.yaml", "robot_namespace": "r0",
                                   "robot_model": "InvertedPendulum", "use_sim_time": "true"})
    robot, policy = nodes
    assert (robot.name, robot.namespace, policy.name) == ("rswa_mujoco_robot", "r0", "rswa_policy")
    assert robot.parameters == {"model": "InvertedPendulum", "publish_clock": True}, "on sim time, its /clock"
    assert policy.parameters == {"policy_file": "p.safetensors", "autostart": True, "use_sim_time": True,
                                 "env_config": "e.yaml", "robot_namespace": "r0"}
    for node in nodes:
        assert_declared(node)
    assert [n.role for n in deploy_from_arguments({"policy_file": "p.safetensors"})] == ["policy"]
    with pytest.raises(ValueError, match="policy_file is required"):
        deploy_from_arguments({})


def test_rswa_train_starts_the_nodes_train_launch_starts(tmp_path):
    """The supervisor's processes are train_nodes' commands, the learner continuing the run directory
    that `rswa train` made; foxglove goes between the learner and the actors."""
    from rswa_bringup.nodes import train_nodes
    from rswa_runner.distributed import node_commands

    cfg = load_config("default")
    commands = node_commands(tmp_path, 2, cfg, True, tmp_path / "bag", False, ["fox"], 500)
    learner = {"resume": str(tmp_path), "checkpoint_every": 500, "save_replay": False}
    nodes = train_nodes(cfg, 2, learner, True, tmp_path / "bag")
    assert commands == [("recorder", nodes[0].command()), ("learner", nodes[1].command()), ("foxglove", ["fox"]),
                        ("actor-0", nodes[2].command()), ("actor-1", nodes[3].command())]
    actor = commands[3][1]
    assert actor[:3] == [sys.executable, "-m", "rswa_actor.actor_node"]
    assert actor[3:7] == ["--ros-args", "-r", "__node:=rswa_actor_0", "--params-file"]


@pytest.mark.parametrize("kind", KINDS)
def test_each_parameter_file_holds_declared_parameters_at_their_defaults(kind):
    """config/<kind>.yaml: a template of the knobs, every one declared by its node and at its
    declared default, so the file cannot drift from the declarations."""
    data = yaml.safe_load((PARAMS_DIR / f"{kind}.yaml").read_text())
    assert list(data) == ["/**"], "one section, for whichever node gets the file"
    values = data["/**"]["ros__parameters"]
    params = declared(kind)
    assert values
    for name, value in values.items():
        assert name in params, f"{kind}.yaml: {name} is no parameter of the {kind} node"
        param = as_param(params[name])
        got = checked(name, value, param)
        want = param.default
        same = [math.isnan(a) for a in got] == [math.isnan(b) for b in want] if name == "stop_action" else got == want
        assert same, f"{kind}.yaml: {name} is {value!r}, its default is {want!r}"


def test_the_launch_files_are_thin_adapters_of_the_one_description():
    """Each imports launch, launch_ros and rswa_bringup.nodes only, declares the arguments the
    description names, and makes its nodes from it alone."""
    for path, arguments, make in ((LAUNCH_DIR / "train.launch.py", "TRAIN_ARGUMENTS", "train_from_arguments"),
                                  (LAUNCH_DIR / "deploy.launch.py", "DEPLOY_ARGUMENTS", "deploy_from_arguments")):
        tree = ast.parse(path.read_text())
        modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        modules |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert {m.split(".")[0] for m in modules} == {"launch", "launch_ros", "rswa_bringup"}, (path, modules)
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        assert {arguments, make, "generate_launch_description"} <= names | {
            f.name for f in ast.walk(tree) if isinstance(f, ast.FunctionDef)}, path
    assert set(TRAIN_ARGUMENTS) >= {"config", "actors", "out", "use_sim_time"}
    assert set(DEPLOY_ARGUMENTS) >= {"policy_file", "autostart", "robot_model"}


@pytest.mark.process
def test_a_parameter_file_reaches_a_node_renamed_as_the_launch_names_it(ros_env, tmp_path, listener):
    """`--params-file` (rcl's, as launch_ros passes it) with the shipped actor.yaml edited: the
    actor, under its own name, takes the edited value, and the shipped policy.yaml (NaN included)
    starts the policy node."""
    from helpers import spin_until, stop
    from rcl_interfaces.srv import GetParameters

    data = yaml.safe_load((PARAMS_DIR / "actor.yaml").read_text())
    data["/**"]["ros__parameters"]["batch_size"] = 32
    (tmp_path / "actor.yaml").write_text(yaml.safe_dump(data))
    node, executor = listener
    actor = subprocess.Popen([sys.executable, "-m", "rswa_actor.actor_node", "--ros-args", "-r",
                              "__node:=rswa_actor_3", "--params-file", str(tmp_path / "actor.yaml")], env=ros_env,
                             stdout=open(tmp_path / "actor.log", "w"), stderr=subprocess.STDOUT, start_new_session=True)
    policy_file = ROOT / "tests" / "fixtures" / "pendulum_policy.safetensors"
    policy = subprocess.Popen([sys.executable, "-m", "rswa_actor.policy_node", "--ros-args", "--params-file",
                               str(PARAMS_DIR / "policy.yaml"), "-p", f"policy_file:={policy_file}", "-p",
                               "autostart:=true"], env=ros_env, stdout=open(tmp_path / "policy.log", "w"),
                              stderr=subprocess.STDOUT, start_new_session=True)
    try:
        client = node.create_client(GetParameters, "/rswa_actor_3/get_parameters")
        spin_until(executor, client.service_is_ready, 60, "the actor, renamed")
        future = client.call_async(GetParameters.Request(names=["batch_size", "flow_timeout"]))
        spin_until(executor, future.done, 20, "its parameters")
        batch, flow = future.result().values
        assert (batch.integer_value, flow.double_value) == (32, 3.0)
        spin_until(executor, lambda: "active:" in (tmp_path / "policy.log").read_text(), 60, "the policy node")
    finally:
        stop(actor, policy)
    assert "Traceback" not in (tmp_path / "policy.log").read_text()
