"""The actor's side of flow control: turns the learner's grants into a limit on steps sent.
No rclpy here, so the protocol is tested against the learner's side without DDS."""

from __future__ import annotations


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

    def allows(self, pending: int) -> bool:
        """May one more step be taken while `pending` steps wait unsent in the current batch?"""
        return self.limit is not None and self.sent_steps + pending < self.limit
