"""An attacker on a signed run's domain: argv key_file other_key_file P,T,S ACTOR,ACTOR...

It captures the latched signed PolicyWeights and, once the learner has published a newer one:
- re-sends the captured message unchanged (a replay);
- publishes forged weights (zeros, version 10**6, a correct sha256, no signature);
- publishes transitions signed with another key;
- publishes validly signed transitions of another run;
- publishes a forged heartbeat of an actor that does not exist, so that it would draw grants.
Each publisher waits for its topic's matches (P on rswa/policy, T on rswa/transitions, S on
rswa/actor_status: the recorder among them, so that the bag holds every attempt) and for every
message to be acknowledged. The replay and the forgery are sent again until each named actor's
heartbeat counts its refusal: an actor's policy reader keeps only the newest message (KEEP_LAST 1),
so a learner policy that arrives before the actor has read the attacker's replaces it unread.
Prints one JSON line: the captured and the newest versions, and how often each policy attack was sent.
"""

from __future__ import annotations

import copy
import json
import sys
import time

import numpy as np
import rclpy
import torch
from rclpy.duration import Duration

from rswa_core.data.transitions import Transitions
from rswa_msgs.msg import ActorStatus, PolicyWeights, TransitionBatch
from rswa_ros import topics
from rswa_ros.convert import msg_to_weights, transitions_to_msg, weights_checksum
from rswa_ros.signing import Signer, read_key

FORGED_VERSION = 10**6
MAX_SENDS = 10


def spin_until(node, predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            sys.exit(f"attacker: timed out waiting for {what}")
        rclpy.spin_once(node, timeout_sec=0.1)


def matched_publisher(node, msg_type, topic: str, qos, subscribers: int):
    pub = node.create_publisher(msg_type, topic, qos)
    spin_until(node, lambda: pub.get_subscription_count() >= subscribers, 60,
               f"{subscribers} subscribers of {topic} (matched: {pub.get_subscription_count()}; on the graph: "
               f"{[i.node_name for i in node.get_subscriptions_info_by_topic(topic)]})")
    return pub


def publish_acked(pub, msg) -> None:
    """One at a time: a KEEP_LAST 1 writer would drop the first of two unacknowledged."""
    pub.publish(msg)
    if not pub.wait_for_all_acked(Duration(seconds=30)):
        sys.exit(f"attacker: {pub.topic_name} not acknowledged")


def send(node, msg_type, topic: str, qos, messages: list, subscribers: int) -> None:
    pub = matched_publisher(node, msg_type, topic, qos, subscribers)
    for msg in messages:
        publish_acked(pub, msg)


def batch(actor: str) -> TransitionBatch:
    n = 64
    t = Transitions(obs=np.zeros((n, 4), np.float32), action=np.full((n, 1), 3.0, np.float32),
                    reward=np.full(n, 1e6, np.float32), next_obs=np.zeros((n, 4), np.float32),
                    terminated=np.zeros(n, bool), truncated=np.zeros(n, bool), log_prob=np.zeros(0, np.float32),
                    episode_id=np.zeros(n, np.uint64))
    return transitions_to_msg(t, actor, 0, 1, "InvertedPendulum-v5")


def until_refused(node, pub, attacks: dict[str, PolicyWeights], actors: list[str]) -> dict[str, int]:
    """Publish each attack (refusal reason: message) until every actor's heartbeat counts that
    reason; returns how often each was sent."""
    counted: dict[str, dict[str, int]] = {}
    sub = node.create_subscription(ActorStatus, topics.ACTOR_STATUS, lambda m: counted.__setitem__(
        m.actor_id, dict(zip(m.refused_reasons, m.refused_counts))), topics.TELEMETRY_QOS)
    sent = dict.fromkeys(attacks, 0)

    def unseen() -> list[str]:
        return [reason for reason in attacks if any(counted.get(a, {}).get(reason, 0) < 1 for a in actors)]

    while unseen():
        if max(sent.values()) == MAX_SENDS:
            sys.exit(f"attacker: the actors' heartbeats never counted {unseen()} after {MAX_SENDS} sends: {counted}")
        for reason in unseen():
            publish_acked(pub, attacks[reason])
            sent[reason] += 1
        deadline = time.monotonic() + 5.0  # heartbeats come each second
        while unseen() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_subscription(sub)
    return sent


def main(key_file: str, other_key_file: str, subscribers: str, actors: str) -> None:
    policy_subs, transition_subs, status_subs = map(int, subscribers.split(","))
    rclpy.init()
    node = rclpy.create_node("rswa_attacker")
    seen: list[PolicyWeights] = []
    capture = node.create_subscription(PolicyWeights, topics.POLICY, seen.append, topics.LATCHED_QOS)
    spin_until(node, lambda: seen, 240, "a policy to capture")
    captured = copy.deepcopy(seen[0])
    spin_until(node, lambda: seen[-1].version > captured.version, 120, "a newer policy than the captured one")
    node.destroy_subscription(capture)  # else its own publisher would count it among the subscribers

    key, other_key = read_key(key_file), read_key(other_key_file)
    run_id = captured.run_id
    send(node, TransitionBatch, topics.TRANSITIONS, topics.TRANSITIONS_QOS,
         [Signer(other_key, run_id).sign(batch("attacker-other-key"), topics.TRANSITIONS),
          Signer(key, "another-run").sign(batch("attacker-other-run"), topics.TRANSITIONS)], transition_subs)
    fake = ActorStatus(actor_id="attacker-ghost", env_id="InvertedPendulum-v5", batch_size=64)
    send(node, ActorStatus, topics.ACTOR_STATUS, topics.TELEMETRY_QOS, [fake], status_subs)
    forged = copy.deepcopy(captured)
    from safetensors.torch import save

    payload = save({name: torch.zeros_like(t) for name, t in msg_to_weights(captured).items()})
    forged.version, forged.safetensors, forged.checksum = FORGED_VERSION, payload, weights_checksum(payload)
    forged.run_id, forged.nonce, forged.signature = "", 0, b""
    policy_pub = matched_publisher(node, PolicyWeights, topics.POLICY, topics.LATCHED_QOS, policy_subs)
    sent = until_refused(node, policy_pub, {"replayed": captured, "unsigned": forged}, actors.split(","))

    print(json.dumps({"captured_version": captured.version, "newest_seen": seen[-1].version, "sent": sent}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main(*sys.argv[1:5])
