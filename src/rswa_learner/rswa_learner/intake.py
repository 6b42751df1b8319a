"""Learner-side bookkeeping of incoming batches and of the flow-control budget. No rclpy here,
so it is tested without DDS; the node calls it from its callbacks."""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

from rswa_core.options import default
from rswa_core.data.transitions import Transitions
from rswa_ros.convert import BATCH_SIZE, BatchError, msg_to_transitions


@dataclass
class ActorRecord:
    incarnation: int = 0  # the start of the actor process this record counts (TransitionBatch.incarnation)
    next_sequence: int = 0
    accepted_steps: int = 0  # of this incarnation
    earlier_steps: int = 0  # accepted from the id's earlier incarnations
    last_seen: float = 0.0
    policy_version: int = 0
    # Flow control, in the actor's own frame: the newest sequence received from it (accepted or not)
    # and how many steps it may still send after that one. Every batch it sends, rejected ones too,
    # uses up its grant, exactly as the actor counts it.
    received_sequence: int = -1
    granted: int = 0
    batch_size: int = 1  # its full TransitionBatch (from its heartbeat): grants come in multiples of it
    last_trickle: int = 0  # when it last got one of the quanta left after the even shares (their serial)
    policy_latency_s: float = math.nan  # its newest policy's age at arrival, from its heartbeat


@dataclass
class Intake:
    """Validates TransitionBatch messages and tracks each actor's sequence numbers and counts.

    Sequences count per (actor_id, incarnation): one id has one live incarnation, the newest heard
    (a batch or a heartbeat). A newer one retires the older, and rejoins from its own sequence 0;
    the older one's late batches are refused (stale_incarnation)."""

    env_id: str
    obs_dim: int
    action_dim: int
    heartbeat_timeout: float = default("heartbeat_timeout")
    actors: dict[str, ActorRecord] = field(default_factory=dict)
    rejected: Counter = field(default_factory=Counter)
    accepted_batches: int = 0
    accepted_steps: int = 0
    sequence_gaps: int = 0
    rejoined: int = 0  # actors that came back under their id as a new incarnation
    retired: list[str] = field(default_factory=list)  # ids whose older incarnation was retired, not yet taken
    version_lags: list[int] = field(default_factory=list)

    def accept(self, msg, current_version: int, current_policy_only: bool, now: float | None = None) -> Transitions:
        """Returns the decoded batch, or raises BatchError (counted under its reason). current_policy_only:
        the schedule's (PPO's): a batch must come from the current policy and carry its log-probs."""
        now = time.monotonic() if now is None else now
        try:
            record = self._record_of(msg.actor_id, msg.incarnation)
            self._use_grant(record, msg)
            t = msg_to_transitions(msg, self.obs_dim, self.action_dim, self.env_id)
            if record is not None and record.accepted_steps == 0:
                record = None  # known from heartbeats only
            if record is not None and msg.sequence < record.next_sequence:
                raise BatchError("duplicate_or_stale_sequence",
                                 f"{msg.actor_id} sent sequence {msg.sequence}, expected >= {record.next_sequence}")
            if current_policy_only and msg.policy_version != current_version:
                raise BatchError("stale_policy", f"PPO batch from policy {msg.policy_version}, "
                                                 f"current is {current_version}")
            if current_policy_only and len(t.log_prob) != len(t):
                raise BatchError("missing_log_prob", "PPO needs the behaviour log-prob of every step")
        except BatchError as e:
            self.rejected[e.reason] += 1
            raise
        if record is None:  # first batch of this incarnation (or of this learner process): no gap to count
            record = self.actors.setdefault(msg.actor_id, ActorRecord(msg.incarnation))
            record.next_sequence = msg.sequence
        self.sequence_gaps += msg.sequence - record.next_sequence
        record.next_sequence = msg.sequence + 1
        record.received_sequence = max(record.received_sequence, msg.sequence)
        record.accepted_steps += len(t)
        record.last_seen = now
        record.policy_version = msg.policy_version
        self.accepted_batches += 1
        self.accepted_steps += len(t)
        self.version_lags.append(current_version - msg.policy_version)
        return t

    def _record_of(self, actor_id: str, incarnation: int) -> ActorRecord | None:
        """The record of this incarnation of actor_id (None: the id is new). A newer incarnation
        retires the record of the older; raises BatchError for an older one."""
        record = self.actors.get(actor_id)
        if record is None or record.incarnation == incarnation:
            return record
        if incarnation < record.incarnation:
            raise BatchError("stale_incarnation", f"{actor_id} incarnation {incarnation} was followed by "
                                                  f"{record.incarnation}")
        self.rejoined += 1
        self.retired.append(actor_id)
        self.actors[actor_id] = ActorRecord(incarnation, batch_size=record.batch_size,
                                            earlier_steps=record.earlier_steps + record.accepted_steps)
        return self.actors[actor_id]

    def take_retired(self) -> list[str]:
        """The ids whose older incarnation was retired since the last call (their streams end)."""
        retired, self.retired = self.retired, []
        return retired

    @staticmethod
    def _use_grant(record: ActorRecord | None, msg) -> None:
        if record is not None and msg.sequence > record.received_sequence:
            record.received_sequence = msg.sequence
            record.granted = max(record.granted - len(msg.reward), 0)

    def heard_from(self, actor_id: str, now: float | None = None, batch_size: int = 0, incarnation: int = 0,
                   policy_latency_s: float = math.nan) -> None:
        """An actor's heartbeat: it counts as live even while paused and sending nothing. An older
        incarnation's late heartbeat is ignored."""
        try:
            record = self._record_of(actor_id, incarnation)
        except BatchError:
            return
        if record is None:
            record = self.actors[actor_id] = ActorRecord(incarnation)
        record.last_seen = time.monotonic() if now is None else now
        record.policy_latency_s = policy_latency_s
        if batch_size > 0:
            record.batch_size = batch_size

    def live_actors(self, now: float | None = None) -> list[str]:
        now = time.monotonic() if now is None else now
        return sorted(a for a, r in self.actors.items() if now - r.last_seen <= self.heartbeat_timeout)

    def lead_steps(self, batches: int, now: float | None = None) -> int:
        """`batches` full batches of every live actor: how far they may run ahead of the learner."""
        return batches * max(sum(self.actors[a].batch_size for a in self.live_actors(now)), BATCH_SIZE)

    def policy_latency(self, now: float | None = None) -> float:
        """The mean over live actors of their newest policy's age at its arrival; NaN: none known."""
        ages = [self.actors[a].policy_latency_s for a in self.live_actors(now)]
        ages = [a for a in ages if math.isfinite(a)]
        return sum(ages) / len(ages) if ages else math.nan

    def take_version_lag(self) -> float:
        lags, self.version_lags = self.version_lags, []
        return sum(lags) / len(lags) if lags else math.nan


def flow_budget(intake: Intake, allowed_total: int, accepted_total: int, exact: bool = False,
                now: float | None = None) -> dict[str, tuple[int, int, int]]:
    """Grant the live actors the budget not yet granted: actor -> (its incarnation, the newest
    sequence received from that incarnation or -1, transitions it may send after that one).

    Grants come in whole batches of each actor's batch_size, so that a budget that trickles in a
    step per update (a learner-bound run) still travels in full batches; the rest waits until it
    makes a batch. exact: the rest goes out too, a step at a time, where it would otherwise never
    go out (the run's last steps, PPO's rollout, a learner waiting on actors that hold no grant).

    Grants are never taken back from a live actor, so the steps in flight are always covered and the
    learner accepts no more than allowed_total; a silent actor's unused grant goes back to the pool.
    """
    live = intake.live_actors(now)
    for a, r in intake.actors.items():
        if a not in live:
            r.granted = 0
    if not live:
        return {}
    records = [intake.actors[a] for a in live]
    free = allowed_total - accepted_total - sum(r.granted for r in records)
    free = _grant(records, free, {id(r): r.batch_size for r in records})
    if exact:
        _grant(records, free, {id(r): 1 for r in records})
    return {a: (r.incarnation, r.received_sequence, r.granted) for a, r in zip(live, records)}


def _grant(records: list[ActorRecord], free: int, quantum: dict[int, int]) -> int:
    """Even shares of `free` in whole quanta, then a quantum at a time to the actors holding the
    least and, of those, to the one that got such a quantum longest ago: a trickle rotates. (Not to
    the one that sent least: one that ran ahead in the warm-up then waited until the others caught
    up, seen as a 15 s pause.) Returns the rest."""
    if free <= 0:
        return free
    share = free // len(records)
    for r in records:
        grant = share // quantum[id(r)] * quantum[id(r)]
        r.granted += grant
        free -= grant
    while True:
        fits = [r for r in records if quantum[id(r)] <= free]
        if not fits:
            return free
        r = min(fits, key=lambda r: (r.granted, r.last_trickle))
        r.last_trickle = max(x.last_trickle for x in records) + 1
        r.granted += quantum[id(r)]
        free -= quantum[id(r)]
