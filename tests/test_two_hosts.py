"""Learner and actor on two 'hosts' (network namespaces joined by a veth pair), with the
link cut for a few seconds and restored. Traffic stays inside the namespaces this test makes."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from helpers import learner_params, stats_records, wait_for

pytestmark = pytest.mark.process  # real processes over real DDS

NS = f"rswa{os.getpid() % 10000}"
H1, H2 = f"{NS}a", f"{NS}b"


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


def can_make_namespaces() -> str | None:
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if not shutil.which("ip"):
        return "iproute2 (ip) is not installed"
    probe = sh("ip", "netns", "add", f"{NS}probe")
    if probe.returncode:
        return f"cannot create a network namespace here: {probe.stderr.strip()}"
    sh("ip", "netns", "del", f"{NS}probe")
    return None


@pytest.fixture
def two_hosts():
    reason = can_make_namespaces()
    if reason:
        pytest.skip(reason)
    steps = [("ip", "netns", "add", H1), ("ip", "netns", "add", H2),
             ("ip", "link", "add", f"{NS}v1", "type", "veth", "peer", "name", f"{NS}v2"),
             ("ip", "link", "set", f"{NS}v1", "netns", H1), ("ip", "link", "set", f"{NS}v2", "netns", H2)]
    for host, dev, addr in ((H1, f"{NS}v1", "10.231.7.1/24"), (H2, f"{NS}v2", "10.231.7.2/24")):
        steps += [("ip", "-n", host, "link", "set", "lo", "up"), ("ip", "-n", host, "addr", "add", addr, "dev", dev),
                  ("ip", "-n", host, "link", "set", dev, "up", "multicast", "on"),
                  ("ip", "-n", host, "route", "add", "224.0.0.0/4", "dev", dev)]
    try:
        for cmd in steps:
            r = sh(*cmd)
            assert r.returncode == 0, f"{' '.join(cmd)}: {r.stderr}"
        yield
    finally:
        sh("ip", "netns", "del", H1)
        sh("ip", "netns", "del", H2)


def in_ns(host: str, module: str, params: list[str], env: dict, log) -> subprocess.Popen:
    args = [a for p in params for a in ("-p", p)]
    return subprocess.Popen(["ip", "netns", "exec", host, sys.executable, "-m", module, "--ros-args", *args],
                            env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def test_two_hosts_survive_a_cut_link(two_hosts, ros_env, tmp_path):
    env = dict(ros_env)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")  # SUBNET: find the other host over the veth
    out = tmp_path / "run"
    learner = in_ns(H1, "rswa_learner.learner_node", learner_params(out) + ["heartbeat_timeout:=2.0"], env,
                    tmp_path / "learner.log")
    actor = in_ns(H2, "rswa_actor.actor_node", ["actor_id:=remote"], env, tmp_path / "actor.log")
    try:
        wait_for(lambda: any(r["update_step"] > 200 for r in stats_records(out)), 120,
                 "training across the veth", learner)
        sh("ip", "-n", H2, "link", "set", f"{NS}v2", "down")
        cut_at = time.time()
        # The cut lasts until the learner has noticed it (heartbeat_timeout 2 s), in 3 stats records.
        wait_for(lambda: len([r for r in stats_records(out) if r["time"] >= cut_at + 3]) >= 3
                 and any(r["num_actors"] == 0 for r in stats_records(out) if r["time"] >= cut_at + 3), 60,
                 "the learner to see the actor gone", learner)
        sh("ip", "-n", H2, "link", "set", f"{NS}v2", "up")
        sh("ip", "-n", H2, "route", "add", "224.0.0.0/4", "dev", f"{NS}v2")
        restored_at = time.time()
        before = max(r["update_step"] for r in stats_records(out))
        wait_for(lambda: max(r["update_step"] for r in stats_records(out)) > before + 200
                 and stats_records(out)[-1]["num_actors"] == 1, 120, "training to continue after the cut", learner)
        assert actor.poll() is None and learner.poll() is None, "nothing crashed"
        during = [r for r in stats_records(out) if cut_at + 3 <= r["time"] <= restored_at]
        # The first record's period may hold batches received before the cut but taken in late (a busy
        # learner's executor); after it, the counter is flat and the rate is 0.
        assert len(during) >= 2, during
        assert len({r["env_steps"] for r in during}) == 1, "no data is accepted while the link is down"
        assert all(r["env_steps_per_s"] == 0 for r in during[1:]), "the cut shows as no data in the stats"
        assert any(r["num_actors"] == 0 for r in during), "the actor counts as gone while the link is down"
    finally:
        for p in (actor, learner):
            p.send_signal(signal.SIGINT)
        for p in (actor, learner):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
