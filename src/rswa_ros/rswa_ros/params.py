"""ROS parameters of the rswa nodes, declared one way: each with its description, so that
`ros2 param describe` and `ros2 param list` on a native install explain them."""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node


def declare_parameters(node: Node, spec: dict[str, tuple[object, str]]) -> dict:
    """spec: name -> (default, description). Returns the values, after --ros-args and params files."""
    for name, (default, description) in spec.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=description))
    return {name: node.get_parameter(name).value for name in spec}
