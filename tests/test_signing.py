"""Signing (rswa_ros.signing): keys, what a signature binds, replay protection, bag verification,
and a signed run with real processes under attack by another process on its domain."""

from __future__ import annotations

import array
import copy
import os
import stat
import subprocess
import sys

import pytest
from rclpy.serialization import serialize_message

from rswa_core.data.transitions import Transitions
from rswa_msgs.msg import ActorStatus, FlowControl, PolicyWeights, TransitionBatch
from rswa_recorder.bag import BagWriter, read_messages
from rswa_recorder.bag_io import verify_bag
from rswa_ros import topics
from rswa_ros.convert import transitions_to_msg, weights_to_msg
from rswa_ros.signing import EXPLAIN, KeyFileError, Signer, Verifier, read_key, write_key
from rswa_core.run.run_dir import BAG, node_log, read_summary


@pytest.fixture
def key(tmp_path):
    return read_key(write_key(tmp_path / "run.key"))


def batch(actor="actor-0", sequence=0) -> TransitionBatch:
    t = Transitions.random(8, 4, 1, seed=sequence)
    t.reward[:] = 1.0
    return transitions_to_msg(t, actor, sequence, 3, "InvertedPendulum-v5")


def weights(version=1) -> PolicyWeights:
    import torch

    return weights_to_msg({"w": torch.ones(4, 4)}, version, 10, "td3", "rswa", '{"kind": "deterministic"}')


def flow() -> FlowControl:
    msg = FlowControl(update_step=5, env_steps=100, env_steps_allowed=200, actor_ids=["actor-0"])
    msg.actor_last_sequence, msg.actor_steps_granted = array.array("q", [3]), array.array("Q", [64])
    return msg


def status() -> ActorStatus:
    return ActorStatus(actor_id="actor-0", env_id="InvertedPendulum-v5", env_steps=64, batch_size=64)


MESSAGES = [(batch, topics.TRANSITIONS), (weights, topics.POLICY), (flow, topics.FLOW), (status, topics.ACTOR_STATUS)]


def mutated(msg, name: str):
    """A copy of msg with one field changed, whatever its type."""
    other = copy.deepcopy(msg)
    value = getattr(other, name)
    if name == "header":
        other.header.stamp.sec += 1
    elif isinstance(value, str):
        setattr(other, name, value + "x")
    elif isinstance(value, bool):
        setattr(other, name, not value)
    elif isinstance(value, int):
        setattr(other, name, value + 1)
    elif isinstance(value, float):
        setattr(other, name, value + 1.0 if value == value else 0.0)
    elif isinstance(value, array.array):
        setattr(other, name, array.array(value.typecode, [*value, 1]))
    elif isinstance(value, list):
        setattr(other, name, [*value, "x"])
    else:
        raise AssertionError(f"no mutation for {name}: {type(value).__name__}")
    return other


@pytest.mark.parametrize("make, topic", MESSAGES, ids=[t for _, t in MESSAGES])
def test_a_signature_binds_every_field_and_the_topic(key, make, topic):
    msg = Signer(key, "run-a").sign(make(), topic)
    assert len(msg.signature) == 32 and msg.run_id == "run-a" and msg.nonce > 0
    assert Verifier(key, "run-a").check(copy.deepcopy(msg), topic) is None
    for name in msg.get_fields_and_field_types():
        if name != "signature":
            assert Verifier(key, "run-a").check(mutated(msg, name), topic) == "bad_signature", name
    assert Verifier(key, "run-a").check(msg, "rswa/elsewhere") == "bad_signature"


APPENDED = [(make, topic) for make, topic in MESSAGES if make is not weights]  # schema 3 appended to these


@pytest.mark.parametrize("make, topic", APPENDED, ids=[t for _, t in APPENDED])
def test_a_message_signed_before_fields_were_appended_still_verifies(key, make, topic, monkeypatch):
    """What a node of the older schema signed (its MAC over the fields before the signature) verifies
    where the newer fields are at their defaults; set, they are bound (the test above)."""
    from rswa_ros import signing

    msg = make()
    full = signing._plan(type(msg))
    assert any(appended for *_, appended in full), "the message has fields appended after its signature"
    with monkeypatch.context() as m:
        m.setitem(signing._plans, type(msg), [entry for entry in full if not entry[2]])  # the older schema
        old = Signer(key, "run-a").sign(msg, topic)
    assert Verifier(key, "run-a").check(old, topic) is None


def test_refusals_are_counted_by_reason(key, tmp_path):
    other_key = read_key(write_key(tmp_path / "other.key"))
    verifier = Verifier(key, "run-a")
    first = Signer(key, "run-a").sign(batch(sequence=0), topics.TRANSITIONS)
    assert verifier.check(first, topics.TRANSITIONS) is None
    assert verifier.check(first, topics.TRANSITIONS) == "replayed"  # a captured message re-sent
    assert verifier.check(batch(sequence=1), topics.TRANSITIONS) == "unsigned"
    assert verifier.check(Signer(other_key, "run-a").sign(batch(sequence=2), topics.TRANSITIONS),
                          topics.TRANSITIONS) == "bad_signature"
    assert verifier.check(Signer(key, "run-b").sign(batch(sequence=3), topics.TRANSITIONS),
                          topics.TRANSITIONS) == "wrong_run"
    # A restarted sender (a new signer, nonces from the wall clock) is newer than anything before.
    assert verifier.check(Signer(key, "run-a").sign(batch(sequence=4), topics.TRANSITIONS), topics.TRANSITIONS) is None
    # Nonces are per sender: another actor's first message is not a replay.
    assert verifier.check(Signer(key, "run-a").sign(batch("actor-1"), topics.TRANSITIONS), topics.TRANSITIONS) is None
    assert dict(verifier.refused) == {"replayed": 1, "unsigned": 1, "bad_signature": 1, "wrong_run": 1}
    # A node's callback: every refusal counted, one log line per sender and reason.
    lines = []
    for sequence in (5, 6):
        assert not verifier.accept(batch(sequence=sequence), topics.TRANSITIONS, lines.append, "LearnerStats")
    assert not verifier.accept(batch("actor-1", sequence=7), topics.TRANSITIONS, lines.append, "LearnerStats")
    assert verifier.refused["unsigned"] == 4 and len(lines) == 2
    assert lines[0] == (f"refused {topics.TRANSITIONS} from 'actor-0': {EXPLAIN['unsigned']} (counted in "
                        "LearnerStats; logged once per sender and reason)")
    assert verifier.accept(Signer(key, "run-a").sign(batch("actor-1", sequence=8), topics.TRANSITIONS),
                           topics.TRANSITIONS, lines.append, "LearnerStats")


def test_a_node_without_a_key_refuses_signed_messages(key):
    keyless = Verifier()
    assert keyless.check(weights(), topics.POLICY) is None  # signing off: unsigned passes
    assert keyless.check(Signer(key, "run-a").sign(weights(2), topics.POLICY), topics.POLICY) == "no_key"
    with pytest.raises(KeyFileError, match="run id"):
        Verifier(key, "")


@pytest.mark.process  # the CLI in its own process
def test_keygen_writes_a_private_key_once(tmp_path):
    path = tmp_path / "k"
    cli = [sys.executable, "-m", "rswa_tools.cli", "keygen", str(path)]
    done = subprocess.run(cli, capture_output=True, text=True)
    assert done.returncode == 0 and "mode 0600" in done.stdout
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and len(read_key(path)) == 32
    again = subprocess.run(cli, capture_output=True, text=True)
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "never overwritten" in again.stderr
    os.chmod(path, 0o644)
    with pytest.raises(KeyFileError, match="chmod 600"):
        read_key(path)
    bad = tmp_path / "bad"
    bad.write_text("not hex\n")
    bad.chmod(0o600)
    with pytest.raises(KeyFileError, match="not an rswa key"):
        read_key(bad)
    with pytest.raises(KeyFileError, match="cannot read key file"):
        read_key(tmp_path / "missing")


def write_bag(directory, messages) -> None:
    writer = BagWriter(directory, compression="none")
    for i, (topic, msg) in enumerate(messages):
        writer.add_topic("/" + topic, f"rswa_msgs/msg/{type(msg).__name__}", "")
        writer.write("/" + topic, serialize_message(msg), 1_000_000_000 + i)
    writer.close()


@pytest.mark.process  # the CLI in its own process
def test_bag_verify_finds_one_flipped_byte(key, tmp_path):
    learner, actor = Signer(key, "run-a"), Signer(key, "run-a")
    messages = [(topics.POLICY, learner.sign(weights(1), topics.POLICY)),
                (topics.FLOW, learner.sign(flow(), topics.FLOW))]
    messages += [(topics.TRANSITIONS, actor.sign(batch(sequence=i), topics.TRANSITIONS)) for i in range(5)]
    write_bag(tmp_path / "good", messages)
    report = verify_bag(tmp_path / "good", key)
    assert report["verified"] == 7 and report["failed"] == {} and report["run_ids"] == {"run-a": 7}
    # The same bag, one byte of one batch's observations flipped.
    flipped = tmp_path / "flipped"
    writer = BagWriter(flipped, compression="none")
    for i, m in enumerate(read_messages(tmp_path / "good")):
        data = bytearray(m.data)
        if i == 4:
            data[len(data) // 3] ^= 0x01
        writer.add_topic(m.topic, m.msgtype, m.qos)
        writer.write(m.topic, bytes(data), m.log_time_ns)
    writer.close()
    report = verify_bag(flipped, key)
    assert report["verified"] == 6 and report["failed"] == {"bad_signature": 1}, report
    cli = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bag", "verify", str(flipped), "--key",
                          str(tmp_path / "run.key")], capture_output=True, text=True)
    assert cli.returncode == 1 and "bad_signature" in cli.stdout, cli.stdout + cli.stderr
    cli = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "bag", "verify", str(tmp_path / "good")],
                         capture_output=True, text=True)
    assert cli.returncode == 2 and "--key FILE is needed" in cli.stderr


@pytest.mark.process
def test_a_signed_run_trains_and_refuses_an_attacker(ros_env, tmp_path, listener):
    """`rswa train --key` with two actors and the recorder; beside them an actor without the key and
    an attacker process (tests/helpers/attacker.py) that replays, forges and signs with the wrong
    key or run."""
    import json
    import signal

    from helpers import HELPERS, rswa_train, spawn_python, spin_until, start_node, stats_records, stop
    from rclpy.serialization import deserialize_message

    key_file, other_key = write_key(tmp_path / "run.key"), write_key(tmp_path / "other.key")
    node, executor = listener
    statuses: dict[str, list] = {}
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, lambda m: statuses.setdefault(m.actor_id, []).append(m),
                             topics.TELEMETRY_QOS)
    out = tmp_path / "run"
    # The keyless actor and the attacker start first, so that their start-up (imports) is over
    # before the run's; the attacker strikes as soon as the learner has published a second policy.
    # Its subscribers: of rswa/policy the two actors, the keyless one and the recorder; of
    # rswa/transitions the learner and the recorder; of rswa/actor_status those and this test.
    # The run is longer than any attack: the test stops it once it has trained on after the attack.
    keyless = start_node("rswa_actor.actor_node", ["actor_id:=keyless"], ros_env, tmp_path / "keyless.log")
    actors = ("actor-0", "actor-1")
    attacker = spawn_python(str(HELPERS / "attacker.py"), str(key_file), str(other_key), "4,2,3", ",".join(actors),
                            env=ros_env)
    train, after_attack = None, 0

    def counted(actor: str) -> dict[str, int]:  # the refusals of the actor's newest heartbeat
        last = statuses.get(actor, [ActorStatus()])[-1]
        return dict(zip(last.refused_reasons, last.refused_counts))

    try:
        spin_until(executor, lambda: "keyless" in statuses, 120, "the keyless actor's heartbeat")
        train = rswa_train(ros_env, out, steps=10**6, actors=2, key=key_file)
        spin_until(executor, lambda: attacker.poll() is not None or train.poll() is not None, 300, "the attacker")
        if train.poll() is None and attacker.returncode == 0:
            after_attack = max([0] + [r["update_step"] for r in stats_records(out)])
            # The attacker saw the refusals in heartbeats; this test's own copies may come a second later.
            spin_until(executor, lambda: train.poll() is not None
                       or (any(r["update_step"] >= after_attack + 300 for r in stats_records(out))
                           and all(counted(a).keys() >= {"replayed", "unsigned"} for a in actors)), 300,
                       f"300 updates after the attack, and heartbeats counting the refusals: "
                       f"{ {a: counted(a) for a in actors} }")
    finally:
        stop(keyless, attacker)
        if train is not None:
            ended_early = train.poll() is not None
            if not ended_early:  # Ctrl-C: the learner checkpoints and writes its summary
                os.killpg(train.pid, signal.SIGINT)
            output = train.communicate(timeout=90)[0]
    assert not ended_early and train.returncode == 130 and "signed, run id" in output, output[-4000:]
    attack_log = attacker.stdout.read()
    assert attacker.returncode == 0, attack_log
    sent = json.loads(attack_log.splitlines()[-1])["sent"]

    # It trains as the unsigned run does (test_learner_and_two_actors_train).
    summary = read_summary(out)
    transport = summary["transport"]
    assert not summary["finished"] and summary["update_step"] >= after_attack + 300
    assert summary["env_steps"] >= summary["update_step"] + 300
    assert set(transport["actors"]) == {"actor-0", "actor-1"} and transport["batches_rejected"] == {}
    # Each actor took the learner's newer policies, as its heartbeats say.
    for actor in actors:
        versions = [s.policy_version for s in statuses[actor]]
        assert max(versions) > min(versions) + 5, f"{actor} never received newer weights: {versions[-5:]}"

    # The learner refused the attacker's batches and heartbeat, and the keyless actor's heartbeats.
    refused = transport["refused"]
    assert refused["bad_signature"] == 1 and refused["wrong_run"] == 1 and refused["unsigned"] >= 2, refused
    learner_log = node_log(out, "learner").read_text()
    assert learner_log.count("'attacker-other-key'") == 1 and learner_log.count("'keyless'") == 1  # logged once
    # The actors refused the replay and the forgery, and never acted on either. Each counted each
    # attack at least once, and no more often than it was sent (a resend may reach one that counted it).
    for actor in actors:
        counts = counted(actor)
        assert counts.keys() == {"replayed", "unsigned"} and all(1 <= counts[r] <= sent[r] for r in counts), \
            (actor, counts, sent)
        versions = [s.policy_version for s in statuses[actor]]
        assert versions == sorted(versions) and max(versions) < 10**6, versions
    # The keyless actor refused everything as signed without a key, and took no step.
    keyless_status = statuses["keyless"][-1]
    assert keyless_status.env_steps == 0 and dict(zip(keyless_status.refused_reasons,
                                                      keyless_status.refused_counts))["no_key"] >= 2
    assert "no key" in (tmp_path / "keyless.log").read_text()

    # The bag: every message of the run's own nodes verifies; what fails is exactly the rest.
    report = verify_bag(out / BAG, read_key(key_file))
    keyless_beats = sum(deserialize_message(m.data, ActorStatus).actor_id == "keyless"
                        for m in read_messages(out / BAG, {"/rswa/actor_status"}))
    # The recorder keeps every 10th policy message (weights_every): the replay and the forgery may be
    # among them. A replay is one the bag holds after a newer policy, whether or not it holds the
    # original (the learner's nonces grow with its versions).
    versions = [deserialize_message(m.data, PolicyWeights).version for m in read_messages(out / BAG, {"/rswa/policy"})]
    signed = [v for v in versions if v != 10**6]
    expected = {"bad_signature": 1, "unsigned": keyless_beats + 1 + versions.count(10**6),
                "replayed": sum(v <= max(signed[:i], default=-1) for i, v in enumerate(signed))}
    assert report["failed"] == {reason: n for reason, n in expected.items() if n}, (report, versions)
    assert len(report["run_ids"]) == 2 and report["run_ids"]["another-run"] == 1
    # One byte flipped in one recorded batch of the run is one more bad signature.
    flipped = tmp_path / "flipped"
    writer = BagWriter(flipped, compression="none")
    done = False
    for m in read_messages(out / BAG):
        data = m.data
        if not done and m.topic == "/rswa/transitions" and b"actor-0" in data:
            data, done = bytearray(data), True
            data[len(data) // 3] ^= 0x01
        writer.add_topic(m.topic, m.msgtype, m.qos)
        writer.write(m.topic, bytes(data), m.log_time_ns)
    writer.close()
    assert verify_bag(flipped, read_key(key_file))["failed"]["bad_signature"] == 2


@pytest.mark.process
def test_replay_keeps_the_signatures_or_re_signs_for_a_new_run(ros_env, key, tmp_path):
    import json

    from helpers import HELPERS, result_line

    actor = Signer(key, "run-a")
    write_bag(tmp_path / "bag", [(topics.TRANSITIONS, actor.sign(batch(sequence=i), topics.TRANSITIONS))
                                 for i in range(5)])
    key_file = str(tmp_path / "run.key")
    for replay_args, expected in (([], {"wrong_run": 5}), (["--key", key_file, "--run-id", "run-b"], {})):
        listener = subprocess.Popen([sys.executable, str(HELPERS / "count_topic.py"), "5", "30", key_file, "run-b"],
                                    env=ros_env, stdout=subprocess.PIPE, text=True)
        assert listener.stdout.readline().strip() == "ready"
        player = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "replay", str(tmp_path / "bag"),
                                 "--rate", "10", *replay_args], env=ros_env, capture_output=True, text=True,
                                timeout=120)
        assert player.returncode == 0, player.stderr
        result = json.loads(result_line(listener, 40))
        # As recorded, they are run-a's (wrong for a run-b receiver); re-signed, they are run-b's.
        assert result["count"] == 5 and result["refused"] == expected, (replay_args, result)
