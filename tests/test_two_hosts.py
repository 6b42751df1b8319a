"""Learner and actor on two 'hosts' (network namespaces joined by a veth pair), with the
link cut for a few seconds and restored. Traffic stays inside the namespaces this test makes."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from helpers import learner_params, stats_records, stop, wait_for

from rswa_bench.link import cannot_make_hosts, in_host, make_lossy
from rswa_bench.link import two_hosts as hosts_joined_by_a_veth

pytestmark = pytest.mark.process  # real processes over real DDS

NS = f"rswa{os.getpid() % 10000}"
H1, H2 = f"{NS}a", f"{NS}b"


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


def can_make_namespaces() -> str | None:
    reason = cannot_make_hosts()
    if reason:
        return reason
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
    with hosts_joined_by_a_veth(NS) as hosts:
        yield hosts


def in_ns(host: str, module: str, params: list[str], env: dict, log) -> subprocess.Popen:
    args = [a for p in params for a in ("-p", p)]
    return in_host(host, [sys.executable, "-m", module, "--ros-args", *args], log, env)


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
        stop(actor, learner)


LOSS, CAP = 0.10, "4mbit"  # a robot on poor Wi-Fi: packets lost at random, and a cap that queues


def test_a_lossy_link_delivers_every_transition_once_and_the_policies(two_hosts, ros_env, tmp_path):
    """10% loss each way and a 4 Mbit/s cap between the hosts: the run trains, the actor's batches
    carry policies the learner published lately (so they reached it), and after the actor's stop
    the learner holds every transition it sent, once."""
    import re

    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_core.run.run_dir import CHECKPOINT, read_summary

    h1, v1, h2, v2 = two_hosts
    make_lossy(h1, v1, LOSS, CAP)
    make_lossy(h2, v2, LOSS, CAP)
    env = dict(ros_env)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")
    out = tmp_path / "run"
    learner = in_ns(H1, "rswa_learner.learner_node", learner_params(out) + ["save_replay:=true"], env,
                    tmp_path / "learner.log")
    actor = in_ns(H2, "rswa_actor.actor_node", ["actor_id:=remote"], env, tmp_path / "actor.log")
    try:
        wait_for(lambda: any(r["update_step"] > 1500 for r in stats_records(out)), 240,
                 "training across the lossy link", learner)
        late = [r for r in stats_records(out) if r["update_step"] > 500 and math.isfinite(r["version_lag_mean"])]
        assert late and all(r["policy_version"] - r["version_lag_mean"] >= 0.5 * r["policy_version"] for r in late), \
            [(r["policy_version"], r["version_lag_mean"]) for r in late]
        assert any(math.isfinite(r["policy_latency_s"]) for r in late), "the actor reports its policies' age"
        actor.send_signal(signal.SIGINT)
        actor.wait(timeout=60)
        sent = int(re.search(r"remote: (\d+) env steps", (tmp_path / "actor.log").read_text()).group(1))
        wait_for(lambda: stats_records(out)[-1]["env_steps"] == sent, 60, f"the learner to hold all {sent} steps",
                 learner)
    finally:
        stop(actor, learner, timeout=60)
    summary = read_summary(out)
    replay = load_checkpoint(out / CHECKPOINT)[0]["replay"]["arrays"]
    rows = {replay["obs"][i].tobytes() + replay["next_obs"][i].tobytes() for i in range(len(replay["reward"]))}
    assert summary["env_steps"] == sent == len(replay["reward"]) == len(rows), (summary["env_steps"], sent, len(rows))
    last = stats_records(out)[-1]
    assert last["sequence_gaps"] == 0 and last["batches_rejected"] == 0, last
