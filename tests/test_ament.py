"""The ament layout: a colcon build of the workspace puts every executable where `ros2 run` looks."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys

import pytest

from helpers import ROOT


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """`colcon build` of the whole workspace (rswa_msgs included), as a native ROS 2 user runs it."""
    base = tmp_path_factory.mktemp("ws")
    colcon = shutil.which("colcon", path=os.path.dirname(sys.executable))
    assert colcon, "colcon is part of the test requirements"
    result = subprocess.run(
        [colcon, "--log-base", str(base / "log"), "build", "--base-paths", str(ROOT / "ros2_ws" / "src"),
         "--build-base", str(base / "build"), "--install-base", str(base / "install")],
        # A hang guard, under pytest's own 900 s: the build takes ~2 min on 2 idle cores, over 5 with both busy.
        cwd=base, capture_output=True, text=True, timeout=840,
        # The pip ROS wheels live in the venv prefix; a native install would have sourced /opt/ros/<distro>.
        env={**os.environ, "CMAKE_PREFIX_PATH": sys.prefix, "AMENT_PREFIX_PATH": sys.prefix,
             "PATH": os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"]})
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return base / "install"


@pytest.mark.process  # a colcon build of the workspace
@pytest.mark.parametrize("package, executable", [("rswa_learner", "learner"), ("rswa_actor", "actor"),
                                                 ("rswa_actor", "policy"), ("rswa_recorder", "recorder"),
                                                 ("rswa_sim", "mujoco_robot")])
def test_ros2_run_finds_executables(colcon_install, package, executable, monkeypatch):
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join(str(p) for p in colcon_install.iterdir()))
    prefix = get_package_prefix(package)  # what `ros2 run` does first
    exe = os.path.join(prefix, "lib", package, executable)
    assert os.path.isfile(exe), f"{exe} missing: ros2 run {package} {executable} would fail"
    assert os.stat(exe).st_mode & stat.S_IXUSR, f"{exe} is not executable"
