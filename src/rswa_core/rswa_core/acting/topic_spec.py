"""The spec of a ROS 2 topic env, `ros:CONFIG.yaml`: which topics make the observation, where the
action goes, where reward, termination and reset come from. Plain YAML and Gymnasium spaces, no ROS:
the learner needs only the spaces; the actor's topic env (rswa_actor.topic_env) does the talking.

    observation:                       # flattened in this order
      - topic: joint_states
        type: sensor_msgs/msg/JointState
        joints: [slider, hinge]
        fields: [position, velocity]   # field-major: every joint's position, then every velocity
      - topic: imu
        type: std_msgs/msg/Float64MultiArray
        size: 3
    action:
      topic: command
      type: std_msgs/msg/Float64MultiArray   # or trajectory_msgs/msg/JointTrajectory with joints
      low: [-3.0]
      high: [3.0]
    reward: my_robot.tasks:reward            # f(obs, action, next_obs) -> float, or {topic: reward}
    terminated: my_robot.tasks:fell          # f(obs, action, next_obs) -> bool, or {topic: done}; default never
    reset: {service: reset, type: std_srvs/srv/Trigger}   # or std_srvs/srv/Empty; omit: no resets
    max_episode_steps: 1000                  # a truncation
    period: 0.04                             # s: the deadline for the observation after an action
    timeout: 2.0                             # s without an observation: the robot is missing

What turns messages into a step lives here too, so that a robot seen live (the actor's topic env)
and the same robot read from a bag (`rswa bag transitions`) give the same transitions: a message's
part of the observation (observation_vector, duck-typed on the message's fields) and the reward,
termination and time limit of a step (TopicTask).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from rswa_core.errors import EnvError, SpecError

OBSERVATION_TYPES = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float32MultiArray", "std_msgs/msg/Float64MultiArray")
JOINT_FIELDS = ("position", "velocity", "effort")
ACTION_TYPES = ("std_msgs/msg/Float64MultiArray", "trajectory_msgs/msg/JointTrajectory")
RESET_TYPES = ("std_srvs/srv/Trigger", "std_srvs/srv/Empty")
REWARD_TYPE, TERMINATED_TYPE = "std_msgs/msg/Float64", "std_msgs/msg/Bool"


@dataclass(frozen=True)
class ObservationSource:
    topic: str
    type: str
    joints: tuple[str, ...] = ()
    fields: tuple[str, ...] = ()
    size: int = 0

    @property
    def dim(self) -> int:
        return len(self.joints) * len(self.fields) if self.joints else self.size


@dataclass(frozen=True)
class ActionSink:
    topic: str
    type: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class Signal:
    """Reward or termination: a function of (obs, action, next_obs), or the newest value on a topic."""
    function: str = ""
    topic: str = ""


@dataclass(frozen=True)
class TopicEnvSpec:
    path: str
    observation: tuple[ObservationSource, ...]
    action: ActionSink
    reward: Signal
    terminated: Signal | None
    reset_service: str
    reset_type: str
    max_episode_steps: int
    period: float
    timeout: float

    @property
    def obs_dim(self) -> int:
        return sum(s.dim for s in self.observation)

    def spaces(self):
        import gymnasium as gym

        obs = gym.spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        act = gym.spaces.Box(np.asarray(self.action.low, np.float32), np.asarray(self.action.high, np.float32))
        return obs, act


def load_spec(path: str) -> TopicEnvSpec:
    """Read and check a topic env config; SpecError names the file and the key for anything wrong."""
    file = Path(path)
    try:
        raw = yaml.safe_load(file.read_text())
    except OSError as e:
        raise SpecError(f"ros:{path}: cannot read the topic env config: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise SpecError(f"ros:{path}: not valid YAML: {str(e).splitlines()[0]}") from None
    where = f"ros:{path}"

    def need(ok: bool, key: str, why: str) -> None:
        if not ok:
            raise SpecError(f"{where}: {key}: {why}")

    need(isinstance(raw, dict), "(top level)", "must be a mapping with observation, action and reward")
    unknown = set(raw) - {"observation", "action", "reward", "terminated", "reset", "max_episode_steps", "period",
                          "timeout"}
    need(not unknown, ", ".join(sorted(unknown)), "unknown key")

    sources = raw.get("observation")
    need(isinstance(sources, list) and sources, "observation", "must be a list of topics")
    observation = []
    for i, s in enumerate(sources):
        key = f"observation[{i}]"
        need(isinstance(s, dict) and isinstance(s.get("topic"), str) and s["topic"], key, "needs a topic")
        need(s.get("type") in OBSERVATION_TYPES, f"{key}.type", f"must be one of {', '.join(OBSERVATION_TYPES)}")
        if s["type"].endswith("JointState"):
            joints, fields = s.get("joints"), s.get("fields", ["position", "velocity"])
            need(isinstance(joints, list) and joints and all(isinstance(j, str) for j in joints), f"{key}.joints",
                 "a JointState source names its joints")
            need(isinstance(fields, list) and fields and all(f in JOINT_FIELDS for f in fields), f"{key}.fields",
                 f"a list of {', '.join(JOINT_FIELDS)}")
            observation.append(ObservationSource(s["topic"], s["type"], tuple(joints), tuple(fields)))
        else:
            need(isinstance(s.get("size"), int) and s["size"] > 0, f"{key}.size", "an array source gives its length")
            observation.append(ObservationSource(s["topic"], s["type"], size=s["size"]))

    a = raw.get("action")
    need(isinstance(a, dict) and isinstance(a.get("topic"), str) and a["topic"], "action", "needs a topic")
    need(a.get("type") in ACTION_TYPES, "action.type", f"must be one of {', '.join(ACTION_TYPES)}")
    low, high = a.get("low"), a.get("high")
    need(_finite_list(low) and _finite_list(high) and len(low) == len(high), "action.low/high",
         "finite lists of one length (the bounds rswa scales actions to)")
    need(all(lo < hi for lo, hi in zip(low, high)), "action.low/high", "every low must be below its high")
    joints = a.get("joints", [])
    if a["type"].endswith("JointTrajectory"):
        need(isinstance(joints, list) and len(joints) == len(low), "action.joints",
             f"a JointTrajectory action names one joint per bound ({len(low)})")
    action = ActionSink(a["topic"], a["type"], tuple(map(float, low)), tuple(map(float, high)), tuple(joints))

    reward = _signal(raw.get("reward"), "reward", need)
    need(reward is not None, "reward", "needs module:function or {topic: NAME} (std_msgs/msg/Float64)")
    terminated = _signal(raw.get("terminated"), "terminated", need)

    reset = raw.get("reset") or {}
    need(isinstance(reset, dict), "reset", "must be {service: NAME, type: std_srvs/srv/Trigger}")
    reset_type = reset.get("type", RESET_TYPES[0])
    need(not reset or isinstance(reset.get("service"), str), "reset.service", "names the reset service")
    need(reset_type in RESET_TYPES, "reset.type", f"must be one of {', '.join(RESET_TYPES)}")
    steps, period, timeout = raw.get("max_episode_steps", 1000), raw.get("period", 0.05), raw.get("timeout", 2.0)
    need(isinstance(steps, int) and steps > 0, "max_episode_steps", "must be a positive int")
    need(isinstance(period, (int, float)) and period > 0, "period", "must be > 0 seconds")
    need(isinstance(timeout, (int, float)) and timeout >= period, "timeout", "must be >= period seconds")
    return TopicEnvSpec(str(path), tuple(observation), action, reward, terminated, reset.get("service", ""),
                        reset_type, steps, float(period), float(timeout))


def _finite_list(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)


def _signal(value, key: str, need) -> Signal | None:
    if value is None:
        return None
    if isinstance(value, dict):
        need(isinstance(value.get("topic"), str) and value["topic"] and set(value) == {"topic"}, key,
             "a topic signal is {topic: NAME}")
        return Signal(topic=value["topic"])
    module, _, function = value.partition(":") if isinstance(value, str) else ("", "", "")
    need(all(part.isidentifier() for part in module.split(".")) and function.isidentifier(), key,
         "module:function or {topic: NAME}")
    return Signal(function=value)  # imported where it runs: the actor's topic env (resolve_function)


def robot_topic(name: str, namespace: str) -> str:
    """A config's topic or service name under a robot's namespace; absolute names stay as they are."""
    ns = namespace.strip("/")
    return name if name.startswith("/") or not ns else f"/{ns}/{name}"


def resolve_function(name: str) -> Callable:
    module, _, attr = name.partition(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except ImportError as e:
        raise SpecError(f"cannot import {module!r} for {name}: {e}") from None
    except AttributeError:
        raise SpecError(f"{module} has no function {attr!r} ({name})") from None
    if not callable(fn):
        raise SpecError(f"{name} is not a function")
    return fn


def observation_vector(msg, source: ObservationSource) -> np.ndarray:
    """One source's part of the observation; ValueError names the field for anything unusable."""
    if source.joints:
        names = list(msg.name)
        for field in source.fields:
            if len(getattr(msg, field)) != len(names):
                raise ValueError(f"JointState.{field} has {len(getattr(msg, field))} values for {len(names)} names")
        missing = [j for j in source.joints if j not in names]
        if missing:
            raise ValueError(f"JointState has no joint {missing[0]!r} (it has {names})")
        index = [names.index(j) for j in source.joints]
        values = np.concatenate([np.asarray(getattr(msg, field), np.float64)[index] for field in source.fields])
    else:
        values = np.asarray(msg.data, np.float64)
        if values.size != source.size:
            raise ValueError(f"{source.type.rsplit('/', 1)[1]}.data has {values.size} values, the config says "
                             f"{source.size}")
    if not np.isfinite(values).all():
        i = int(np.flatnonzero(~np.isfinite(values))[0])
        if source.joints:
            where = f"JointState.{source.fields[i // len(source.joints)]} of {source.joints[i % len(source.joints)]!r}"
        else:
            where = f"{source.type.rsplit('/', 1)[1]}.data[{i}]"
        raise NonFinite(f"{where} is {values[i]}")
    return values


def time_ns(t) -> int | None:
    """A builtin_interfaces Time (sec, nanosec) in ns; None for 0 (not stamped)."""
    return t.sec * 10**9 + t.nanosec or None


def set_time_ns(t, ns: int) -> None:
    """Set a builtin_interfaces Time (sec, nanosec) to ns: time_ns's other direction."""
    t.sec, t.nanosec = divmod(int(ns), 10**9)


def stamp_ns(msg) -> int | None:
    """The robot's own time of a message, its header stamp, in ns; None for a type without a header
    or a zero stamp (a robot that does not stamp its messages)."""
    header = getattr(msg, "header", None)
    return None if header is None else time_ns(header.stamp)


def after_reset(stamp: int | None, request_stamp: int | None) -> bool:
    """Whether the robot published a state after it took the reset's request, by the robot's own
    clock (the state's stamp, the request event's); true where either is unknown. A state it
    published before, still in flight when the reset was called, is not the reset's."""
    return stamp is None or request_stamp is None or stamp >= request_stamp


class NonFinite(ValueError):
    """A NaN or inf in a message: the step is unusable, the message's layout is not wrong."""


def action_vector(msg, sink: ActionSink) -> np.ndarray:
    """The action a recorded command message carries, in the config's units (the inverse of the
    actor's action message); ValueError for one of the wrong length or without a point."""
    if sink.type.endswith("JointTrajectory"):
        if not msg.points:
            raise ValueError("JointTrajectory has no points")
        names = list(msg.joint_names)
        missing = [j for j in sink.joints if j not in names]
        if missing:
            raise ValueError(f"JointTrajectory has no joint {missing[0]!r} (it has {names})")
        positions = msg.points[0].positions
        values = np.asarray([positions[names.index(j)] for j in sink.joints], np.float64)
    else:
        values = np.asarray(msg.data, np.float64)
    if values.size != len(sink.low):
        raise ValueError(f"the command has {values.size} values, the config's bounds {len(sink.low)}")
    if not np.all(np.isfinite(values)):
        raise NonFinite(f"the command holds {values[~np.isfinite(values)][0]}")
    return values


class TopicTask:
    """A step's reward, termination and time limit from the config: its functions of
    (obs, action, next_obs), or the values its reward/termination topics carried."""

    def __init__(self, spec: TopicEnvSpec):
        term = spec.terminated
        self.max_episode_steps = spec.max_episode_steps
        self.reward_fn = resolve_function(spec.reward.function) if spec.reward.function else None
        self.terminated_fn = resolve_function(term.function) if term is not None and term.function else None

    def outcome(self, obs, action, next_obs, episode_steps: int, reward_value=None,
                terminated_value=None) -> tuple[float, bool, bool]:
        """(reward, terminated, truncated) of a step that ends the episode's episode_steps-th."""
        reward = self.reward_fn(obs, action, next_obs) if self.reward_fn is not None else reward_value
        if self.terminated_fn is not None:
            terminated = bool(self.terminated_fn(obs, action, next_obs))
        else:
            terminated = bool(terminated_value)
        truncated = not terminated and episode_steps >= self.max_episode_steps
        return float(reward), terminated, truncated


class SpacesOnly:
    """What the learner makes of a topic env: the spaces from the spec. Stepping is the actor's: the
    robot's topics are on its computer."""

    def __init__(self, spec: TopicEnvSpec):
        self.spec = spec
        self.observation_space, self.action_space = spec.spaces()

    def reset(self, seed=None):
        raise EnvError(f"ros:{self.spec.path} is stepped by an actor node on the robot, not here "
                       "(set eval_episodes=0; evaluate on the robot with the policy node, docs/robots.md)")

    step = reset

    def close(self):
        pass
