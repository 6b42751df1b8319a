"""Shared fixtures. Every DDS test gets its own ROS_DOMAIN_ID and localhost-only discovery."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HELPERS = Path(__file__).resolve().parent / "helpers"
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


def run_python(script: Path, *args: str, env: dict, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def spawn_python(script_or_module: str, *args: str, env: dict, module: bool = False) -> subprocess.Popen:
    cmd = [sys.executable, "-m", script_or_module] if module else [sys.executable, script_or_module]
    return subprocess.Popen([*cmd, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
