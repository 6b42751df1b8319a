"""Messages over real DDS between processes, the ament layout, the README's commands."""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys

import numpy as np
import pytest

from conftest import HELPERS, ROOT, run_python, spawn_python


def test_messages_import_with_rclpy():
    import rclpy  # noqa: F401
    from rswa_msgs.msg import ActorStatus, EpisodeReturn, FlowControl, LearnerStats, PolicyWeights, TransitionBatch

    assert ActorStatus.STATE_PAUSED == 2
    for cls in (ActorStatus, EpisodeReturn, FlowControl, LearnerStats, PolicyWeights, TransitionBatch):
        assert "header" in cls.get_fields_and_field_types()


@pytest.mark.process  # two processes over DDS
def test_transition_batch_crosses_processes_bit_exact(ros_env, tmp_path):
    sent, received = tmp_path / "sent.npz", tmp_path / "received.npz"
    pub = spawn_python(str(HELPERS / "dds_peer.py"), "pub", str(sent), env=ros_env)
    try:
        sub = run_python(HELPERS / "dds_peer.py", "sub", str(received), env=ros_env, timeout=60)
        assert sub.returncode == 0, sub.stdout + sub.stderr
    finally:
        pub.kill()
        pub.wait()
    a, b = np.load(sent), np.load(received)
    assert sorted(a.files) == sorted(b.files)
    for name in a.files:
        assert a[name].dtype == b[name].dtype, name
        assert a[name].tobytes() == b[name].tobytes(), f"{name} differs after the DDS hop"
    assert int(b["sequence"]) == 42 and str(b["env_id"]) == "HalfCheetah-v5"
    assert b["obs"].shape == (300, 17) and b["terminated"].any() and not b["terminated"].all()


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """`colcon build` of the whole workspace (rswa_msgs included), as a native ROS 2 user runs it."""
    base = tmp_path_factory.mktemp("ws")
    colcon = shutil.which("colcon", path=os.path.dirname(sys.executable))
    assert colcon, "colcon is part of the test requirements"
    result = subprocess.run(
        [colcon, "--log-base", str(base / "log"), "build", "--base-paths", str(ROOT / "ros2_ws" / "src"),
         "--build-base", str(base / "build"), "--install-base", str(base / "install")],
        cwd=base, capture_output=True, text=True, timeout=300,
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


def test_readme_names_exactly_the_ci_commands():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    ci_commands = [ln.strip() for ln in ci.splitlines() if ln.strip() and not ln.strip().startswith(("#", "set ", "cd "))]
    assert ci_commands == ["make test"], ci_commands
    quick_start = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"^\s*(make \w+)\s*$", quick_start, re.M)
    assert commands == ["make run", "make test"], commands
