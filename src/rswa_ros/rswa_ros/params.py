"""ROS parameters of the rswa nodes, declared one way: each with its description, so that
`ros2 param describe` and `ros2 param list` on a native install explain them."""

from __future__ import annotations

import array

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node


def declare_parameters(node: Node, spec: dict[str, tuple[object, str]]) -> dict:
    """spec: name -> (default, description). Returns the values, after --ros-args and params files,
    each of its default's type: `-p max_obs_age:=1` is 1.0 where rclpy alone would raise, and a
    value of another kind is refused with one line (ValueError)."""
    values = {}
    for name, (default, description) in spec.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=description, dynamic_typing=True))
        values[name] = typed(name, node.get_parameter(name).value, default)
    return values


def typed(name: str, value, default):
    def number(v) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if isinstance(default, list):
        value = list(value) if isinstance(value, (list, tuple, array.array)) else value
        if isinstance(value, list) and default and isinstance(default[0], float) and all(map(number, value)):
            return [float(v) for v in value]
        if isinstance(value, list) and all(isinstance(v, type(default[0])) for v in value):
            return value
        kind = f"a list of {type(default[0]).__name__}"
    elif isinstance(default, float) and number(value):
        return float(value)
    elif type(value) is type(default):
        return value
    else:
        kind = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[type(default)]
    raise ValueError(f"parameter {name} must be {kind}, not {value!r}")
