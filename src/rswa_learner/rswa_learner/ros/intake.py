"""Learner-side bookkeeping of incoming batches and of the flow-control budget. No rclpy here,
so it is tested without DDS; the node calls it from its callbacks."""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

from .convert import BatchError, Transitions, msg_to_transitions


@dataclass
class ActorRecord:
    next_sequence: int = 0
    accepted_steps: int = 0
    last_seen: float = 0.0
    policy_version: int = 0


@dataclass
class Intake:
    """Validates TransitionBatch messages and tracks each actor's sequence numbers and counts."""

    env_id: str
    obs_dim: int
    action_dim: int
    heartbeat_timeout: float = 5.0
    actors: dict[str, ActorRecord] = field(default_factory=dict)
    rejected: Counter = field(default_factory=Counter)
    accepted_batches: int = 0
    accepted_steps: int = 0
    sequence_gaps: int = 0
    version_lags: list[int] = field(default_factory=list)

    def accept(self, msg, current_version: int, on_policy: bool, now: float | None = None) -> Transitions:
        """Returns the decoded batch, or raises BatchError (counted under its reason)."""
        now = time.monotonic() if now is None else now
        try:
            t = msg_to_transitions(msg, self.obs_dim, self.action_dim, self.env_id)
            record = self.actors.get(msg.actor_id)
            if record is not None and record.accepted_steps == 0:
                record = None  # known from heartbeats only
            if record is not None and msg.sequence < record.next_sequence:
                raise BatchError("duplicate_or_stale_sequence",
                                 f"{msg.actor_id} sent sequence {msg.sequence}, expected >= {record.next_sequence}")
            if on_policy and msg.policy_version != current_version:
                raise BatchError("stale_policy", f"PPO batch from policy {msg.policy_version}, "
                                                 f"current is {current_version}")
            if on_policy and len(t.log_prob) != len(t):
                raise BatchError("missing_log_prob", "PPO needs the behaviour log-prob of every step")
        except BatchError as e:
            self.rejected[e.reason] += 1
            raise
        if record is None:  # first batch of this actor (or of this learner process): no gap to count
            record = self.actors.setdefault(msg.actor_id, ActorRecord())
            record.next_sequence = msg.sequence
        self.sequence_gaps += msg.sequence - record.next_sequence
        record.next_sequence = msg.sequence + 1
        record.accepted_steps += len(t)
        record.last_seen = now
        record.policy_version = msg.policy_version
        self.accepted_batches += 1
        self.accepted_steps += len(t)
        self.version_lags.append(current_version - msg.policy_version)
        return t

    def heard_from(self, actor_id: str, now: float | None = None) -> None:
        """An actor's heartbeat: it counts as live even while paused and sending nothing."""
        record = self.actors.setdefault(actor_id, ActorRecord(next_sequence=0))
        record.last_seen = time.monotonic() if now is None else now

    def live_actors(self, now: float | None = None) -> list[str]:
        now = time.monotonic() if now is None else now
        return sorted(a for a, r in self.actors.items() if now - r.last_seen <= self.heartbeat_timeout)

    def take_version_lag(self) -> float:
        lags, self.version_lags = self.version_lags, []
        return sum(lags) / len(lags) if lags else math.nan


def flow_budget(intake: Intake, allowed_total: int, now: float | None = None) -> dict[str, tuple[int, int]]:
    """Split the learner's remaining budget (allowed_total - accepted) evenly over the live actors:
    actor -> (last accepted sequence or -1, transitions granted after it)."""
    live = intake.live_actors(now)
    if not live:
        return {}
    # Rounded up: a remainder smaller than the number of actors must still be granted, or the
    # last few steps of a run would never be sent.
    share = -(-max(allowed_total - intake.accepted_steps, 0) // len(live))
    out = {}
    for a in live:
        r = intake.actors[a]
        out[a] = (r.next_sequence - 1 if r.accepted_steps else -1, share)
    return out
