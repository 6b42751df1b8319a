"""ROS parameters of the rswa nodes, declared one way: each with its description, its type, its
range or choices, and whether it may change while the node runs. So `ros2 param describe` explains
them, and `ros2 param set` does what it says: a read-only one is refused with its reason, a value
out of range or of the wrong kind is refused, and a dynamic one takes effect at once.

A PARAMETERS entry is (default, description) for a read-only parameter, or a Param.
"""

from __future__ import annotations

import array
from dataclasses import dataclass
from typing import Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.node import Node


@dataclass(frozen=True)
class Param:
    default: object
    description: str
    range: tuple[float, float] | None = None  # inclusive bounds of a number
    choices: tuple[str, ...] | None = None  # the values a string may take
    dynamic: bool = False  # may change while the node runs (else read-only)


_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {bool: ParameterType.PARAMETER_BOOL_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY, str: ParameterType.PARAMETER_STRING_ARRAY}


def as_param(entry: Param | tuple[object, str]) -> Param:
    return entry if isinstance(entry, Param) else Param(*entry)


def descriptor(name: str, param: Param) -> ParameterDescriptor:
    """The descriptor `ros2 param describe` shows. The type is the default's; dynamic_typing stays
    on so that a float parameter takes an integer (`-p max_obs_age:=1`), and the kind is checked
    here instead (typed)."""
    default = param.default
    kind = _ARRAY_TYPES[type(default[0])] if isinstance(default, list) else _TYPES[type(default)]
    text = param.description + (f" (one of {', '.join(param.choices)})" if param.choices else "")
    d = ParameterDescriptor(name=name, type=kind, description=text, read_only=not param.dynamic,
                            dynamic_typing=True)
    if param.range is not None:
        lo, hi = param.range
        if isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi))]
        else:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi))]
    return d


def declare_parameters(node: Node, spec: dict[str, Param | tuple[object, str]],
                       on_change: Callable[[dict], None] | None = None) -> dict:
    """Declares spec's parameters on node. Returns their values, after --ros-args and params files,
    each of its default's type and checked: a bad one is refused with one line (ValueError).
    on_change(values): after `ros2 param set` changed dynamic ones, with all the node's values; the
    returned dict is the one it updates in place."""
    params = {name: as_param(entry) for name, entry in spec.items()}
    values = {}
    for name, param in params.items():
        node.declare_parameter(name, param.default, descriptor(name, param))
        values[name] = checked(name, node.get_parameter(name).value, param)

    def validate(changes) -> SetParametersResult:
        for change in changes:
            param = params.get(change.name)
            if param is None:
                continue
            try:
                checked(change.name, change.value, param)
            except ValueError as e:
                return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def apply(changes) -> None:
        ours = [c for c in changes if c.name in params]
        for change in ours:
            values[change.name] = checked(change.name, change.value, params[change.name])
        if ours and on_change is not None:
            on_change(values)

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)
    return values


def checked(name: str, value, param: Param):
    """value as the parameter's type, inside its range and choices; ValueError in one line if not."""
    value = typed(name, value, param.default)
    if param.range is not None and not param.range[0] <= value <= param.range[1]:
        raise ValueError(f"parameter {name} must be in [{param.range[0]:g}, {param.range[1]:g}], not {value!r}")
    if param.choices is not None and value not in param.choices:
        raise ValueError(f"parameter {name} must be one of {', '.join(param.choices)}, not {value!r}")
    return value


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
