"""What a run and a deployment start, written once: each node's package, executable, ROS name and
parameters. `rswa train` starts them as processes (rswa_runner.distributed), and the launch files
(launch/*.launch.py) turn them into launch_ros Nodes. No ROS import here, so both can use it.

The parameter files (config/<kind>.yaml, one per kind of node, installed to
share/rswa_bringup/config) hold the knobs a team tunes, at their declared defaults; what a node
needs for this run (its run directory, env, seed, id) is set here, after them.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from rswa_core.config import TrainConfig, load_config, overrides_from_items
from rswa_core.options import RUN_OPTIONS
from rswa_core.run.run_dir import BAG, CHECKPOINT, default_run_dir, resumed_bag
from rswa_core.seeds import actor_seed

PARAMS_DIR = Path(__file__).resolve().parent / "config"
KINDS = ("learner", "actor", "recorder", "policy", "robot")  # a parameter file each: config/<kind>.yaml


@dataclass(frozen=True)
class NodeSpec:
    role: str  # its process's name in a run's logs: recorder, learner, actor-0, robot, policy
    package: str
    executable: str  # `ros2 run PACKAGE EXECUTABLE`
    module: str  # the module whose main() it runs: `python -m MODULE`
    name: str  # its ROS node name: each actor has its own
    parameters: dict = field(default_factory=dict)  # set after the parameter files
    namespace: str = ""
    params_files: tuple[Path, ...] = ()
    ends_run: bool = False  # its exit ends the run: the others stop then (the learner's, at its budget)

    def ros_args(self) -> list[str]:
        args = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            args += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        for path in self.params_files:
            args += ["--params-file", str(path)]
        for key, value in self.parameters.items():
            args += ["-p", f"{key}:={parameter_text(value)}"]
        return args

    def command(self, python: str = sys.executable) -> list[str]:
        return [python, "-m", self.module, *self.ros_args()]


def parameter_text(value) -> str:
    """A value as `-p name:=VALUE` takes it (YAML): a string that YAML would read as another type is
    quoted."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    if isinstance(value, str) and not isinstance(yaml.safe_load(value or "''"), str):
        return json.dumps(value)
    return str(value)


def params_file(kind: str, params_dir: Path = PARAMS_DIR) -> tuple[Path, ...]:
    return (Path(params_dir) / f"{kind}.yaml",)


def train_nodes(cfg: TrainConfig, actors: int, learner: dict, record: bool = True, bag: Path | None = None,
                key_file: str | None = None, run_id: str = "", robots: list[str] = (),
                use_sim_time: bool = False, params_dir: Path = PARAMS_DIR) -> list[NodeSpec]:
    """A distributed run's nodes, in start order: the recorder (so that it is subscribed before any
    transition is sent), the learner, the actors. learner: how it finds its run, {"resume": RUN_DIR}
    or {"config": NAME, "out": RUN_DIR, "overrides": [KEY=VALUE]}, and its options (checkpoint_every,
    save_replay). key_file: learner and actors sign and check what they send, for run_id. robots:
    actor i steps the robot under robots[i]."""
    common = {"use_sim_time": True} if use_sim_time else {}
    signing = {"key_file": str(Path(key_file).resolve()), "run_id": run_id} if key_file else {}
    nodes = []
    if record:
        nodes.append(NodeSpec("recorder", "rswa_recorder", "recorder", "rswa_recorder.recorder_node", "rswa_recorder",
                              {"bag": str(bag), **common}, params_files=params_file("recorder", params_dir)))
    nodes.append(NodeSpec("learner", "rswa_learner", "learner", "rswa_learner.learner_node", "rswa_learner",
                          {**learner, **signing, **common}, params_files=params_file("learner", params_dir),
                          ends_run=True))
    for i in range(actors):
        actor = {"env": cfg.env, "seed": actor_seed(cfg.seed, i), "actor_id": f"actor-{i}",
                 "min_subscribers": 2 if record else 1, **signing, **common}
        if robots:
            actor["robot_namespace"] = robots[i]
        nodes.append(NodeSpec(f"actor-{i}", "rswa_actor", "actor", "rswa_actor.actor_node", f"rswa_actor_{i}",
                              actor, params_files=params_file("actor", params_dir)))
    return nodes


def deploy_nodes(policy_file: str, env_config: str = "", robot_namespace: str = "", autostart: bool = True,
                 robot_model: str = "", use_sim_time: bool = False, params_dir: Path = PARAMS_DIR) -> list[NodeSpec]:
    """A deployment: a MuJoCo robot under robot_namespace where robot_model names one (else the
    robot is the team's own), and the policy node on its topics (env_config: the ros: config the
    policy trained on)."""
    common = {"use_sim_time": True} if use_sim_time else {}
    nodes = []
    if robot_model:
        nodes.append(NodeSpec("robot", "rswa_sim", "mujoco_robot", "rswa_sim.robot_node", "rswa_mujoco_robot",
                              {"model": robot_model, **({"publish_clock": True} if use_sim_time else {})},
                              namespace=robot_namespace, params_files=params_file("robot", params_dir)))
    policy = {"policy_file": policy_file, "autostart": autostart, **common}
    if env_config:
        policy |= {"env_config": env_config, "robot_namespace": robot_namespace}
    nodes.append(NodeSpec("policy", "rswa_actor", "policy", "rswa_actor.policy_node", "rswa_policy", policy,
                          params_files=params_file("policy", params_dir)))
    return nodes


# What the launch files take, each with its default and meaning (ros2 launch ... --show-args).
TRAIN_ARGUMENTS = {
    "config": ("default", "YAML file or shipped config name"),
    "overrides": ("", "config overrides as KEY=VALUE, comma-separated, e.g. ensemble.k=10,seed=3"),
    "out": ("", "run directory (default runs/<algo>-<weighting>-<env>-<time>); one holding a checkpoint continues"),
    "actors": ("2", "actor processes"),
    "robots": ("", "ros: envs: the robots' namespaces, comma-separated: one actor per robot"),
    "record": ("true", "record the run to <out>/bag"),
    "checkpoint_every": RUN_OPTIONS["checkpoint_every"].launch_argument(),
    "use_sim_time": ("false", "every node on /clock, a simulator's time"),
    "params_dir": (str(PARAMS_DIR), "a directory of parameter files, <kind>.yaml for learner, actor and recorder"),
}
DEPLOY_ARGUMENTS = {
    "policy_file": ("", "exported policy (rswa export RUN -o FILE)"),
    "env_config": ("", "the ros: config the policy trained on: the robot's topics"),
    "robot_namespace": ("", "the robot's namespace"),
    "autostart": ("true", "configure and activate the policy node at start-up"),
    "robot_model": ("", "start a MuJoCo robot node of this model (e.g. InvertedPendulum); empty: your own robot"),
    "use_sim_time": ("false", "the nodes on /clock (with robot_model: the MuJoCo robot publishes it)"),
    "params_dir": (str(PARAMS_DIR), "a directory of parameter files, <kind>.yaml for policy and robot"),
}


def _flag(arguments: dict, name: str) -> bool:
    value = arguments[name].strip().lower()
    if value not in ("true", "false"):
        raise ValueError(f"launch argument {name} must be true or false, not {arguments[name]!r}")
    return value == "true"


def _listed(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def train_from_arguments(arguments: dict[str, str]) -> list[NodeSpec]:
    """train.launch.py's nodes from its arguments (strings, as launch gives them)."""
    arguments = {**{k: v for k, (v, _) in TRAIN_ARGUMENTS.items()}, **arguments}
    overrides = _listed(arguments["overrides"])
    cfg = load_config(arguments["config"], overrides_from_items(overrides))
    out = Path(arguments["out"] or default_run_dir(cfg)).resolve()
    resume = (out / CHECKPOINT).exists()
    learner = ({"resume": str(out)} if resume else
               {"config": arguments["config"], "out": str(out), "overrides": overrides or [""]})
    learner["checkpoint_every"] = int(arguments["checkpoint_every"])
    robots = _listed(arguments["robots"])
    actors = len(robots) or int(arguments["actors"])
    if actors < 1:
        raise ValueError(f"launch argument actors must be >= 1, not {arguments['actors']!r}")
    return train_nodes(cfg, actors, learner, record=_flag(arguments, "record"),
                       bag=resumed_bag(out) if resume else out / BAG, robots=robots,
                       use_sim_time=_flag(arguments, "use_sim_time"), params_dir=Path(arguments["params_dir"]))


def deploy_from_arguments(arguments: dict[str, str]) -> list[NodeSpec]:
    """deploy.launch.py's nodes from its arguments."""
    arguments = {**{k: v for k, (v, _) in DEPLOY_ARGUMENTS.items()}, **arguments}
    if not arguments["policy_file"]:
        raise ValueError("launch argument policy_file is required (rswa export RUN -o FILE)")
    return deploy_nodes(arguments["policy_file"], arguments["env_config"], arguments["robot_namespace"],
                        _flag(arguments, "autostart"), arguments["robot_model"], _flag(arguments, "use_sim_time"),
                        Path(arguments["params_dir"]))
