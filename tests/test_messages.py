"""The rswa messages: they import with rclpy, and a TransitionBatch crosses two processes over DDS bit for bit."""

from __future__ import annotations


import numpy as np
import pytest

from helpers import HELPERS, run_python, spawn_python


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
