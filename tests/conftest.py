"""Fixtures. Every DDS test gets its own ROS_DOMAIN_ID and localhost-only discovery. The helpers the
tests share are in the helpers package beside this file."""

from __future__ import annotations

import itertools
import os

import pytest

# Linux leaves domain ids 0..101 usable; start from the pid so parallel runs rarely collide.
_domains = itertools.count(os.getpid() % 50 + 1)


@pytest.fixture
def ros_env(tmp_path):
    """Environment for child processes: a fresh domain id, discovery on localhost only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next(_domains) % 100 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["MUJOCO_GL"] = "egl"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def listener(ros_env, monkeypatch):
    """An rclpy node in the test process, on the test's domain."""
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(k, ros_env[k])
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("rswa_test_listener", context=context)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    node.destroy_node()
    rclpy.shutdown(context=context)
