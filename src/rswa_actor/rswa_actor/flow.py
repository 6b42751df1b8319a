"""The actor's side of flow control (the flow gate): turns the learner's grants into a limit on steps sent.
No rclpy here, so the protocol is tested against the learner's side without DDS."""

from __future__ import annotations

import math
from dataclasses import dataclass


class SendBudget:
    """Counts the steps this actor sent and how many more the learner's newest grant allows.

    A grant names the newest batch the learner received from us and the steps we may send after it;
    batches sent since are in flight and already count against it. The limit is fixed once per
    grant, so a repeated or stale grant never lets the actor run on unbounded.
    """

    HISTORY = 1000  # batches remembered; older grants fall back to "everything sent so far"

    def __init__(self) -> None:
        self.sent_steps = 0
        self.limit: int | None = None  # None: no grant, do not step
        self._sent_through: dict[int, int] = {}  # sequence -> cumulative steps sent with it
        self._unheard_base: int | None = 0  # steps sent before this learner first heard from us

    def on_grant(self, last_sequence: int | None, granted: int) -> None:
        """last_sequence None: we are not on the learner's list of live actors (yet); -1: listed, but
        nothing received from us."""
        heard = last_sequence is not None and last_sequence >= 0
        if heard:
            self._unheard_base = None
        elif self._unheard_base is None:
            # A new (restarted) learner: what we sent before went to no one, and what we send from
            # here on counts against its grant.
            self._unheard_base = self.sent_steps
        if last_sequence is None:
            self.limit = None
            return
        base = self._sent_through.get(last_sequence, self.sent_steps) if heard else self._unheard_base
        self.limit = base + granted

    def on_sent(self, sequence: int, steps: int) -> None:
        self.sent_steps += steps
        self._sent_through[sequence] = self.sent_steps
        self._sent_through.pop(sequence - self.HISTORY, None)

    def room(self, pending: int) -> int:
        """Steps that may still be taken while `pending` steps wait unsent in the current batch."""
        return 0 if self.limit is None else max(self.limit - self.sent_steps - pending, 0)

    def allows(self, pending: int) -> bool:
        """May one more step be taken?"""
        return self.room(pending) > 0


@dataclass(frozen=True)
class Grant:
    """What one FlowControl message says to one actor."""

    env_steps: int  # the learner's accepted env steps
    warmup_steps: int
    total_env_steps: int
    last_sequence: int | None  # None: this actor is not (yet) on the learner's list of live actors
    steps_granted: int


class FlowGate:
    """Whether the actor may step now, and whether it acts randomly (warm-up).

    offer() runs on the executor thread; apply() and the flags on the acting loop, which applies each
    grant once, so a stale or repeated grant can never let it run on unbounded."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.budget = SendBudget()
        self.random, self.open = True, False
        self.received_at = -math.inf
        self._newest: tuple[Grant, float] | None = None
        self._applied: Grant | None = None

    def offer(self, grant: Grant, now: float) -> None:
        self._newest = (grant, now)

    def apply(self) -> None:
        newest = self._newest
        if newest is None or newest[0] is self._applied:
            return
        grant, self.received_at = newest
        self._applied = grant
        self.random = grant.env_steps < grant.warmup_steps
        self.open = grant.env_steps < grant.total_env_steps
        self.budget.on_grant(grant.last_sequence, grant.steps_granted)

    def live(self, now: float) -> bool:
        """A learner that is there (heard within the timeout) and not done."""
        return self.open and now - self.received_at <= self.timeout
