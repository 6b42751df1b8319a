"""Fixtures. Every DDS test gets its own ROS_DOMAIN_ID and localhost-only discovery. The helpers the
tests share are in the helpers package beside this file."""

from __future__ import annotations

import os

import pytest
from helpers import XDIST_WORKERS, cpu_hog, ros_environment


@pytest.fixture
def ros_env(tmp_path):
    """Environment for child processes: a fresh domain id, discovery on localhost only."""
    return ros_environment(tmp_path / "ros_log")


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


def pytest_addoption(parser):
    parser.addoption("--cpu-hog", action="store_true",
                     help="run the tests beside a busy loop on every core (make test-stress: the process tests)")


@pytest.fixture(scope="session", autouse=True)
def _beside_a_cpu_hog(request):
    """With --cpu-hog, from the first test to the last every core is busy: a loaded machine, where
    races show. Session-wide, so that runs shared by several tests start beside it too."""
    if request.config.getoption("cpu_hog"):
        with cpu_hog(max((os.cpu_count() or 1) // XDIST_WORKERS, 1)):  # each worker's share of the cores
            yield
    else:
        yield
