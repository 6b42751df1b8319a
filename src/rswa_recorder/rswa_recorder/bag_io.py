"""Bags and ROS messages: decoding recorded transitions (for `--seed-from`), `rswa bag info` and
`rswa bag verify`."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from .bag import BagError, ReadReport, qos_yaml, read_messages
from rswa_ros.convert import BatchError, msg_to_transitions
from rswa_ros.signing import Verifier, sender_of
from rswa_ros.topics import RECORDABLE, SIGNED, STATS, TELEMETRY_QOS, TRANSITIONS, qualified, type_class


def qos_to_yaml(qos: QoSProfile) -> str:
    """The offered_qos_profiles a bag records for a topic read with this profile."""
    return qos_yaml(qos.reliability == ReliabilityPolicy.RELIABLE, qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                    qos.depth)


def qos_from_yaml(offered: str, topic: str) -> QoSProfile:
    """The first offered profile of a bag channel; rswa's own QoS for the topic when there is none."""
    fallback = RECORDABLE.get(topic.lstrip("/"), (None, TELEMETRY_QOS))[1]
    try:
        profile = (yaml.safe_load(offered) or [None])[0]
        reliable = profile["reliability"] == "reliable"
        latched = profile["durability"] == "transient_local"
        depth = int(profile.get("depth") or fallback.depth)
    except (yaml.YAMLError, TypeError, KeyError, IndexError, ValueError):
        return fallback
    return QoSProfile(depth=max(depth, 1), history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(msgtype: str):
    """rswa_msgs/msg/TransitionBatch -> the class; only rswa types (a bag names its own types)."""
    package, _, name = msgtype.partition("/msg/")
    if package != "rswa_msgs" or not name.isidentifier():
        raise BagError(f"topic type {msgtype!r} is not an rswa type")
    cls = type_class(msgtype)
    if cls is None:
        raise BagError(f"rswa_msgs has no message {name} (bag from a newer rswa?)")
    return cls


def _cdr_default(field_type: str, offset: int) -> bytes:
    """The CDR bytes of a field's default value at this offset of a message (after its 4-byte header)."""
    def pad(alignment: int) -> bytes:
        return b"\0" * (-(offset - 4) % alignment)
    if field_type == "string":
        return pad(4) + (1).to_bytes(4, "little") + b"\0"  # the length counts the terminating NUL
    if field_type.startswith("sequence<"):
        return pad(4) + bytes(4)
    size = {"uint64": 8, "int64": 8, "double": 8, "uint32": 4, "int32": 4, "float": 4, "uint8": 1, "boolean": 1}
    if field_type not in size:
        raise ValueError(f"no CDR default for {field_type}")
    return pad(size[field_type]) + bytes(size[field_type])


def decode(data: bytes, cls):
    """A recorded message as today's class. A bag from before fields were appended to its type holds
    shorter messages: they decode with the missing trailing fields at their defaults."""
    try:
        return deserialize_message(data, cls)
    except Exception:
        fields = list(cls.get_fields_and_field_types().values())
    for missing in range(1, len(fields)):
        padded = bytes(data)
        for field_type in fields[-missing:]:
            padded += _cdr_default(field_type, len(padded))
        try:
            return deserialize_message(padded, cls)
        except Exception:
            continue
    return deserialize_message(data, cls)  # raises: not this type, with or without appended fields


@dataclass
class LoadReport:
    batches: int = 0
    transitions: int = 0
    skipped: Counter = field(default_factory=Counter)
    read: ReadReport = field(default_factory=ReadReport)


def transitions_from_bag(bag, env_id: str, obs_dim: int, action_dim: int, report: LoadReport,
                         topic: str = qualified(TRANSITIONS)):
    """Yield (msg, Transitions) for every batch of the bag that fits env_id and the dims; count the rest."""
    for m in read_messages(bag, {topic}, report.read):
        cls = message_class(m.msgtype)
        try:
            msg = decode(m.data, cls)
            t = msg_to_transitions(msg, obs_dim, action_dim, env_id)
        except BatchError as e:
            report.skipped[e.reason] += 1
            continue
        except Exception as e:  # bytes that are not a valid CDR TransitionBatch
            report.skipped[f"undecodable ({type(e).__name__})"] += 1
            continue
        report.batches += 1
        report.transitions += len(t)
        yield msg, t


def batch_lengths(bag, topic: str = qualified(TRANSITIONS)) -> list[int]:
    """Steps per recorded TransitionBatch, in order (how full the batches travelled)."""
    from rswa_msgs.msg import TransitionBatch

    return [len(decode(m.data, TransitionBatch).reward) for m in read_messages(bag, {topic})]


def seed_trainer_from_bag(trainer, bag, log=print) -> LoadReport:
    """Fill a trainer's replay (or offline) buffer with the bag's transitions that fit its env; a bag
    that gives none is an error (a missing path, a file that is no bag, a bag of another env)."""
    report = LoadReport()
    try:
        for _, t in transitions_from_bag(bag, trainer.cfg.env, trainer.obs_dim, trainer.action_dim, report):
            trainer.seed(t)
    except BagError as e:
        raise BagError(f"seed_from {bag}: {e}") from None
    if report.transitions == 0:
        raise BagError(f"seed_from {bag}: no transitions for {trainer.cfg.env} (obs {trainer.obs_dim}, action "
                       f"{trainer.action_dim}); skipped {dict(report.skipped)}")
    buffer = "offline" if trainer.offline is not None else "replay"
    log(f"seeded the {buffer} buffer from {bag}: {report.transitions} transitions in {report.batches} batches; "
        f"skipped {dict(report.skipped) or 'none'}"
        + (f"; truncated: {report.read.truncated}" if report.read.truncated else ""))
    return report


def bag_info(bag) -> dict:
    read = ReadReport()
    topics: dict[str, dict] = {}
    envs, actors, versions, returns = Counter(), Counter(), [], []
    incarnations: dict[str, set[int]] = {}  # actor id -> the starts of its process that sent (0: before schema 3)
    first = last = None
    for m in read_messages(bag, report=read):
        entry = topics.setdefault(m.topic, {"type": m.msgtype, "count": 0})
        entry["count"] += 1
        first = m.log_time_ns if first is None else min(first, m.log_time_ns)
        last = m.log_time_ns if last is None else max(last, m.log_time_ns)
        if m.msgtype.endswith("/TransitionBatch"):
            msg = decode(m.data, message_class(m.msgtype))
            envs[msg.env_id] += msg.num_steps
            actors[msg.actor_id] += msg.num_steps
            incarnations.setdefault(msg.actor_id, set()).add(msg.incarnation)
            versions.append(msg.policy_version)
        elif m.msgtype.endswith("/EpisodeReturn"):
            msg = decode(m.data, message_class(m.msgtype))
            if not msg.evaluation:
                returns.append(msg.episode_return)
    if not topics:
        raise BagError(f"{bag}: no readable messages" + (f" ({'; '.join(read.truncated)})" if read.truncated else ""))
    info = {"bag": str(bag), "files": read.files, "duration_s": round((last - first) / 1e9, 3),
            "messages": read.messages, "topics": topics, "env_ids": dict(envs), "actors": dict(actors),
            "incarnations": {a: len(starts) for a, starts in sorted(incarnations.items())},
            "policy_versions": [min(versions), max(versions)] if versions else None,
            "episodes": len(returns)}
    if returns:
        info["episode_return"] = {"mean": float(np.mean(returns)), "min": float(np.min(returns)),
                                  "max": float(np.max(returns)), "last10_mean": float(np.mean(returns[-10:]))}
    if read.truncated:
        info["truncated"] = read.truncated
    return info


SIGNED_TOPICS = tuple(map(qualified, SIGNED))
RECORDED_STATS, RECORDED_TRANSITIONS = qualified(STATS), qualified(TRANSITIONS)


def verify_bag(bag, key: bytes) -> dict:
    """Every signed-topic message of the bag checked as its receiver would (signature, then nonce
    order per sender), per run id; failures by reason, with the first few named."""
    read = ReadReport()
    verifiers: dict[str, Verifier] = {}
    verified: Counter = Counter()
    failed: Counter = Counter()
    examples: list[str] = []
    for m in read_messages(bag, set(SIGNED_TOPICS), read):
        try:
            msg = decode(m.data, message_class(m.msgtype))
        except Exception as e:  # bytes that are not a valid CDR message of that type
            reason, msg = f"undecodable ({type(e).__name__})", None
        else:
            verifier = verifiers.setdefault(msg.run_id, Verifier(key, msg.run_id or "(none)"))
            reason = verifier.check(msg, m.topic)
        if reason is None:
            verified[msg.run_id] += 1
            continue
        failed[reason] += 1
        if len(examples) < 5:
            sender = sender_of(msg) if msg is not None else "?"
            examples.append(f"{m.topic} at {m.log_time_ns / 1e9:.3f} s from {sender}: {reason}")
    if not verified and not failed:
        raise BagError(f"{bag}: no messages on {', '.join(SIGNED_TOPICS)}"
                       + (f" ({'; '.join(read.truncated)})" if read.truncated else ""))
    report = {"bag": str(bag), "verified": sum(verified.values()), "run_ids": dict(verified),
              "failed": dict(failed), "first_failures": examples}
    if read.truncated:
        report["truncated"] = read.truncated
    return report
