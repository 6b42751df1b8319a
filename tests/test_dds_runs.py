"""Learner and actor processes over real DDS (Fast DDS, isolated domain, localhost)."""

from __future__ import annotations

import array
import json
import os
import signal

import pytest
from helpers import finish, learner_params, rswa_train, spin_until, start_node, stats_records, stop, wait_for

from rswa_recorder.bag_io import batch_lengths
from rswa_core.run.run_dir import BAG, CHECKPOINT, CONFIG, EPISODES, STATS, SUMMARY, node_log, read_summary
from rswa_core.run.checkpoint import STATE_FILE, TENSORS_FILE

pytestmark = pytest.mark.process  # real processes over real DDS

def test_learner_and_two_actors_train(ros_env, tmp_path):
    out = tmp_path / "run"
    output = finish(rswa_train(ros_env, out, steps=1800, actors=2))
    summary = read_summary(out)
    # Grants are rounded up, so the actors may overshoot the budget by less than one step each.
    assert summary["finished"] and 1800 <= summary["env_steps"] < 1800 + 2
    actors = summary["transport"]["actors"]
    assert set(actors) == {"actor-0", "actor-1"} and min(actors.values()) > 200
    assert summary["update_step"] == summary["env_steps"] - 300 and summary["transport"]["batches_rejected"] == {}
    for path in [out / name for name in (CONFIG, STATS, EPISODES, SUMMARY)] + [
            node_log(out, node) for node in ("learner", "actor-0", "actor-1")] + [
            out / CHECKPOINT / name for name in (STATE_FILE, TENSORS_FILE)]:
        assert path.is_file(), path
    episodes = [json.loads(line) for line in (out / EPISODES).read_text().splitlines()]
    # The learner sums them from the transitions: InvertedPendulum pays 1 per step, 0 on the terminal one.
    assert episodes and all(e["return"] in (e["length"] - 1, e["length"]) for e in episodes), episodes[:3]
    for actor in ("actor-0", "actor-1"):
        versions = [e["policy_version"] for e in episodes if e["actor_id"] == actor]
        assert max(versions) > min(versions) + 5, f"{actor} never received newer weights: {versions[-5:]}"
    records = stats_records(out)
    assert len(records) >= 3 and records[-1]["update_step"] > records[0]["update_step"]
    assert "finished after" in output
    sizes = batch_lengths(out / BAG)  # grants in whole batches: full batches but for the last steps
    assert sum(sizes) == summary["env_steps"] and sum(n for n in sizes if n == 64) >= 0.9 * sum(sizes), sizes


@pytest.mark.parametrize("actors", [1, 3])
def test_flow_control_keeps_the_update_to_data_ratio(ros_env, tmp_path, actors):
    out = tmp_path / "run"
    finish(rswa_train(ros_env, out, steps=2000, actors=actors), timeout=300)
    # Mid-run samples: after 700 learning steps and before the actors hit the budget.
    mid = [r for r in stats_records(out) if 1000 <= r["env_steps"] < 2000]
    assert mid, "no stats in the middle of the run"
    ratios = [r["update_to_data_ratio"] for r in mid]
    print(f"{actors} actors: update-to-data ratios mid-run {['%.3f' % x for x in ratios]}")
    # Lead allowed: 4 batches of 64 per actor, so the ratio may dip by lead / learning steps.
    lead = 4 * 64 * actors
    for r in mid:
        floor = 1.0 - (lead + 64 * actors) / (r["env_steps"] - 300)
        assert floor - 0.02 <= r["update_to_data_ratio"] <= 1.0 + 1e-9, r


def test_late_actor_gets_current_policy(ros_env, tmp_path, listener):
    from rswa_ros import topics
    from rswa_msgs.msg import ActorStatus, LearnerStats

    node, executor = listener
    statuses, stats = {}, []
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, lambda m: statuses.__setitem__(m.actor_id, m),
                             topics.TELEMETRY_QOS)
    node.create_subscription(LearnerStats, topics.STATS, stats.append, topics.TELEMETRY_QOS)
    learner = start_node("rswa_learner.learner_node", learner_params(tmp_path / "run"), ros_env,
                         tmp_path / "learner.log")
    first = start_node("rswa_actor.actor_node", ["actor_id:=early"], ros_env, tmp_path / "early.log")
    late = None
    try:
        spin_until(executor, lambda: stats and stats[-1].policy_version >= 5, 90, "policy version 5")
        late = start_node("rswa_actor.actor_node", ["actor_id:=late", "seed:=5"], ros_env, tmp_path / "late.log")
        spin_until(executor, lambda: "late" in statuses and statuses["late"].policy_version >= 5, 90,
                   "the late actor to report a current policy")
        assert statuses["late"].policy_version >= stats[-1].policy_version - 3
    finally:
        stop(*(p for p in (first, late, learner) if p is not None))


def test_bad_batches_are_rejected_and_counted(ros_env, tmp_path, listener):

    from rswa_ros import topics
    from rswa_core.data.transitions import Transitions
    from rswa_ros.convert import transitions_to_msg
    from rswa_msgs.msg import LearnerStats, TransitionBatch

    node, executor = listener
    stats = []
    node.create_subscription(LearnerStats, topics.STATS, stats.append, topics.TELEMETRY_QOS)
    pub = node.create_publisher(TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS)
    learner = start_node("rswa_learner.learner_node", learner_params(tmp_path / "run"), ros_env,
                         tmp_path / "learner.log")
    actor = start_node("rswa_actor.actor_node", ["actor_id:=good"], ros_env, tmp_path / "actor.log")
    try:
        spin_until(executor, lambda: stats and stats[-1].update_step > 50, 90, "training to start")

        def batch(obs_dim=4, reward=0.5, seq=0, n=8):
            t = Transitions.random(n, obs_dim, 1, seed=seq)
            t.action[:], t.reward[:] = 0.0, reward
            return transitions_to_msg(t, "crafted", seq, 1, "InvertedPendulum-v5")

        wrong_dim = batch(obs_dim=5, seq=0)
        nan_reward = batch(reward=float("nan"), seq=1)
        good = batch(seq=2)
        duplicate = batch(seq=2)
        short = batch(seq=3)
        short.reward = array.array("f", [0.0])  # a length that does not match num_steps
        for msg in (wrong_dim, nan_reward, good, duplicate, short):
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
        before = stats[-1].update_step
        spin_until(executor, lambda: stats[-1].batches_rejected >= 4 and stats[-1].update_step > before + 50, 60,
                   "4 rejections and training to go on")
    finally:
        stop(actor, learner)
    reasons = stats_records(tmp_path / "run")[-1]["rejected"]
    assert reasons == {"dim_mismatch": 1, "non_finite": 1, "duplicate_or_stale_sequence": 1, "bad_length": 1}
    summary = read_summary(tmp_path / "run")
    assert summary["transport"]["actors"]["crafted"] == 8, "the one good crafted batch is accepted"


def test_resume_continues_counters_and_policy(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = rswa_train(ros_env, out, steps=2000, actors=1)
    wait_for(lambda: any(r["update_step"] >= 500 for r in stats_records(out)), 120, "500 updates", proc)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the learner checkpoints on its way out
    proc.communicate(timeout=60)
    stopped = read_summary(out)
    assert not stopped["finished"] and stopped["update_step"] >= 500
    records_before = len(stats_records(out))
    state = json.loads((out / CHECKPOINT / STATE_FILE).read_text())
    assert state["meta"]["update_step"] == stopped["update_step"]

    finish(rswa_train(ros_env, out, steps=0, actors=1, resume=True))
    log = node_log(out, "learner").read_text()
    assert f"resumed at env step {stopped['env_steps']} (update {stopped['update_step']}," in log
    resumed = read_summary(out)
    assert resumed["finished"] and 2000 <= resumed["env_steps"] < 2001
    assert resumed["update_step"] == resumed["env_steps"] - 300
    assert resumed["policy_version"] > stopped["policy_version"]
    after_resume = stats_records(out)[records_before:]
    assert after_resume and min(r["update_step"] for r in after_resume) >= stopped["update_step"]
    assert min(r["env_steps"] for r in after_resume) >= stopped["env_steps"]


def test_node_parameters_are_described_over_ros(ros_env, tmp_path, listener):
    """What `ros2 param describe /rswa_actor env` asks: the running node's DescribeParameters service."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters

    from rswa_actor.actor_node import PARAMETERS
    from rswa_ros.params import as_param

    node, executor = listener
    actor = start_node("rswa_actor.actor_node", ["batch_size:=32"], ros_env, tmp_path / "actor.log")
    try:
        client = node.create_client(DescribeParameters, "/rswa_actor/describe_parameters")
        spin_until(executor, lambda: client.service_is_ready(), 60, "the actor's parameter services")
        future = client.call_async(DescribeParameters.Request(names=["env", "batch_size"]))
        spin_until(executor, future.done, 20, "the parameter descriptions")
        described = {d.name: d for d in future.result().descriptors}
        assert {name: d.description for name, d in described.items()} == {
            name: as_param(PARAMETERS[name]).description for name in ("env", "batch_size")}
        batch = described["batch_size"]
        assert batch.read_only and batch.type == ParameterType.PARAMETER_INTEGER
        assert (batch.integer_range[0].from_value, batch.integer_range[0].to_value) == (1, 1_000_000)
    finally:
        stop(actor)
