"""The learner's intake and flow-control bookkeeping, without DDS (table-driven)."""

from __future__ import annotations

import numpy as np
import pytest

from rswa_core.data.transitions import Transitions
from rswa_ros.convert import BatchError, transitions_to_msg
from rswa_learner.intake import Intake, flow_budget


def transitions(n=4, value=0.0, obs_dim=3, log_prob=True):
    return Transitions(obs=np.full((n, obs_dim), value, np.float32), action=np.full((n, 1), value, np.float32),
                       reward=np.full(n, value, np.float32), next_obs=np.full((n, obs_dim), value, np.float32),
                       terminated=np.zeros(n, bool), truncated=np.zeros(n, bool),
                       log_prob=np.full(n, value, np.float32) if log_prob else np.zeros(0, np.float32),
                       episode_id=np.zeros(n, np.uint64))


def msg(actor="a", seq=0, n=4, version=1, obs_dim=3, incarnation=0):
    return transitions_to_msg(transitions(n, obs_dim=obs_dim), actor, seq, version, "E-v5", incarnation=incarnation)


class SimulatedActor:
    """An actor node's sending side as the protocol tests play it: its SendBudget, the steps of its
    unsent batch, its sequence, and the grants on their way to it."""

    def __init__(self, name: str, batch: int):
        from rswa_actor.flow import SendBudget

        self.name, self.batch, self.budget = name, batch, SendBudget()
        self.pending, self.sequence, self.grants = 0, 0, []

    def turn(self, rng, to_learner: list) -> None:
        """Maybe take a grant, step if the budget allows, and send a batch as the actor node flushes:
        when it is full, or when the budget allows no more steps."""
        if self.grants and rng.random() < 0.3:
            self.budget.on_grant(*self.grants.pop(0))
        if self.budget.allows(self.pending):
            self.pending += 1
        if self.pending and (self.pending == self.batch or not self.budget.allows(self.pending)):
            to_learner.append(msg(actor=self.name, seq=self.sequence, n=self.pending))
            self.budget.on_sent(self.sequence, self.pending)
            self.sequence, self.pending = self.sequence + 1, 0


def test_sequences_gaps_duplicates():
    intake = Intake("E-v5", 3, 1)
    intake.accept(msg(seq=10), 1, False, now=0.0)  # first batch: no gap, whatever its number
    intake.accept(msg(seq=13), 1, False, now=0.0)  # 11 and 12 missing
    with pytest.raises(BatchError, match="duplicate"):
        intake.accept(msg(seq=13), 1, False, now=0.0)
    assert intake.sequence_gaps == 2 and intake.accepted_steps == 8
    assert intake.rejected["duplicate_or_stale_sequence"] == 1


def test_a_restarted_actor_rejoins_under_its_id_and_its_old_start_is_refused():
    """Sequences count per (actor_id, incarnation): a newer start is accepted from its own sequence
    0 (no duplicate, no gap), retires the older one, and the older one's late batches are refused."""
    intake = Intake("E-v5", 3, 1)
    for seq in range(3):
        intake.accept(msg(seq=seq, incarnation=100), 1, False, now=0.0)
    intake.accept(msg(seq=0, incarnation=200), 1, False, now=1.0)
    assert intake.take_retired() == ["a"] and intake.take_retired() == [] and intake.rejoined == 1
    with pytest.raises(BatchError, match="stale_incarnation"):
        intake.accept(msg(seq=3, incarnation=100), 1, False, now=1.0)
    intake.accept(msg(seq=1, incarnation=200), 1, False, now=1.0)
    assert intake.rejected == {"stale_incarnation": 1} and intake.sequence_gaps == 0
    assert intake.accepted_steps == 5 * 4 and intake.actors["a"].accepted_steps == 2 * 4
    assert intake.actors["a"].earlier_steps == 3 * 4, "the id's total keeps its older start's steps"


def test_a_restarted_actor_gets_grants_of_its_own_start_only():
    """Its heartbeat registers the new start before its first batch, and the grant names that start:
    the old start's late heartbeat neither revives it nor takes the grant."""
    from rswa_actor.actor_node import grant_from_msg
    from rswa_msgs.msg import FlowControl

    intake = Intake("E-v5", 3, 1)
    intake.heard_from("a", now=0.0, batch_size=4, incarnation=100)
    for seq in range(2):
        intake.accept(msg(seq=seq, incarnation=100), 1, False, now=0.0)
    intake.heard_from("a", now=1.0, batch_size=4, incarnation=200)
    intake.heard_from("a", now=1.5, batch_size=4, incarnation=100)  # late, from before the restart
    budget = flow_budget(intake, 16, intake.accepted_steps, now=2.0)
    assert budget == {"a": (200, -1, 8)}, "the new start, nothing received from it yet"
    flow = FlowControl(actor_ids=["a"], actor_incarnation=[200], actor_last_sequence=[-1], actor_steps_granted=[8])
    assert grant_from_msg(flow, "a", 200).steps_granted == 8
    assert grant_from_msg(flow, "a", 100).last_sequence is None, "the old start is not on the list"
    old = FlowControl(actor_ids=["a"], actor_last_sequence=[1], actor_steps_granted=[8])  # a learner of schema 2
    assert grant_from_msg(old, "a", 200).steps_granted == 8


def test_ppo_rejects_other_policy_versions():
    intake = Intake("E-v5", 3, 1)
    with pytest.raises(BatchError, match="stale_policy"):
        intake.accept(msg(version=1), 2, True)
    intake.accept(msg(version=2), 2, True)


@pytest.mark.parametrize("accepted, allowed, actors, expect_grants", [
    (0, 100, 2, [50, 50]), (99, 100, 2, [0, 1]), (100, 100, 3, [0, 0, 0]), (0, 10, 3, [3, 3, 4])])
def test_flow_budget_hands_out_exactly_the_budget(accepted, allowed, actors, expect_grants):
    intake = Intake("E-v5", 3, 1, heartbeat_timeout=5.0)
    for i in range(actors):
        intake.heard_from(f"a{i}", now=0.0)
    intake.accepted_steps = accepted
    budget = flow_budget(intake, allowed, intake.accepted_steps, now=1.0)
    assert sorted(budget) == [f"a{i}" for i in range(actors)]
    assert sorted(granted for _, _, granted in budget.values()) == expect_grants
    assert all(seq == -1 for _, seq, _ in budget.values())
    assert flow_budget(intake, allowed, intake.accepted_steps, now=1.0) == budget, \
        "a repeated grant hands out nothing new"
    assert flow_budget(intake, allowed, intake.accepted_steps, now=100.0) == {}, "silent actors get no budget"
    intake.heard_from("a0", now=100.0)
    assert flow_budget(intake, allowed, intake.accepted_steps, now=100.0) == {"a0": (0, -1, allowed - accepted)}, \
        "their grants return"


def test_rejected_batches_use_up_the_grant_and_free_the_budget():
    intake = Intake("E-v5", 3, 1)
    intake.heard_from("a", now=0.0)
    assert flow_budget(intake, 8, intake.accepted_steps, now=0.0) == {"a": (0, -1, 8)}
    with pytest.raises(BatchError, match="stale_policy"):
        intake.accept(msg(seq=0, n=4, version=1), 2, True, now=0.0)
    # The actor counted those 4 steps as sent; the learner counts them as used and grants 4 more.
    assert flow_budget(intake, 8, intake.accepted_steps, now=0.0) == {"a": (0, 0, 8)}
    intake.accept(msg(seq=1, n=4, version=2), 2, True, now=0.0)
    assert flow_budget(intake, 8, intake.accepted_steps, now=0.0) == {"a": (0, 1, 4)}


@pytest.mark.parametrize("seed", range(5))
def test_flow_protocol_never_overshoots_with_messages_in_flight(seed):
    """Learner (Intake + flow_budget) and actors (SendBudget) exchanging batches and grants through
    queues with random delays: the learner accepts exactly allowed_total steps, never more."""
    import random

    rng = random.Random(seed)
    total, n_actors, batch = 1500, 3, 64
    intake = Intake("E-v5", 3, 1, heartbeat_timeout=1e9)
    actors = {f"a{i}": SimulatedActor(f"a{i}", batch) for i in range(n_actors)}
    to_learner = []  # in-flight batches
    for a in actors:
        intake.heard_from(a, now=0.0)
    for _ in range(200_000):
        if intake.accepted_steps >= total and not to_learner:
            break
        event = rng.random()
        if event < 0.05:  # the learner publishes FlowControl (grants grow as it "updates")
            allowed = min(total, intake.accepted_steps + rng.randint(0, 300))
            for a, (_, seq, granted) in flow_budget(intake, allowed, intake.accepted_steps, now=0.0).items():
                actors[a].grants.append((seq, granted))
        elif event < 0.25 and to_learner:  # a batch arrives, out of order between actors only
            a = rng.choice(sorted({m.actor_id for m in to_learner}))
            m = next(m for m in to_learner if m.actor_id == a)
            to_learner.remove(m)
            intake.accept(m, 1, False, now=0.0)
        else:
            actors[rng.choice(sorted(actors))].turn(rng, to_learner)
        assert intake.accepted_steps <= total
    assert intake.accepted_steps == total


def test_actor_budget_counts_batches_in_flight_and_restarts_with_a_new_learner():
    from rswa_actor.flow import SendBudget

    b = SendBudget()
    b.on_grant(None, 0)  # not yet on the learner's list
    assert not b.allows(0)
    b.on_grant(-1, 100)
    assert b.allows(99) and not b.allows(100)
    b.on_sent(0, 64)
    b.on_grant(-1, 100)  # a grant made before batch 0 arrived: it still covers batch 0
    assert b.limit == 100
    b.on_grant(0, 36)
    assert b.limit == 100
    b.on_sent(1, 36)
    assert not b.allows(0)
    # A restarted learner has received nothing from us: what went to the old one is not counted.
    b.on_grant(None, 0)
    b.on_grant(-1, 50)
    assert b.limit == 100 + 50


def test_a_reused_message_carries_only_the_new_batch():
    from rswa_ros.convert import msg_to_transitions

    reused = transitions_to_msg(transitions(5, 1.0), "a", 0, 2, "E-v5", stamp=None)
    reused.header.stamp.sec = 99
    again = transitions_to_msg(transitions(2, 3.0, log_prob=False), "b", 1, 0, "E-v5", msg=reused)
    assert again is reused and again.header.stamp.sec == 0 and again.actor_id == "b" and again.num_steps == 2
    t = msg_to_transitions(again, 3, 1, "E-v5")
    assert len(t) == 2 and (t.obs == 3.0).all() and (t.reward == 3.0).all() and t.log_prob.size == 0


@pytest.mark.parametrize("ahead", [0, 1000])
def test_a_trickle_of_budget_is_shared_not_given_to_one_actor(ahead):
    """A learner-bound run grants about one step per FlowControl: the remainder step must rotate (it
    went to the first actor every time, and `make run` split 8000 steps 7334 / 666), also when one
    actor ran ahead before (it got nothing until the other caught up: a 15 s pause on DDS)."""
    intake = Intake("E-v5", 3, 1)
    sequences = {"a": 0, "b": 0}
    if ahead:
        intake.accept(msg(actor="a", seq=0, n=ahead), 1, False, now=0.0)
        sequences["a"] = 1
        intake.heard_from("b", now=0.0)
    allowed = intake.accepted_steps
    for _ in range(100):
        allowed += 1  # one more update: one more step allowed
        for actor, (_, _, granted) in flow_budget(intake, allowed, intake.accepted_steps, now=0.0).items():
            if granted:  # the actor sends its whole grant at once
                intake.accept(msg(actor=actor, seq=sequences[actor], n=granted), 1, False, now=0.0)
                sequences[actor] += 1
        for actor in sequences:
            intake.heard_from(actor, now=0.0)
    steps = {a: intake.actors[a].accepted_steps for a in sequences}
    steps["a"] -= ahead
    assert sum(steps.values()) == 100 and abs(steps["a"] - steps["b"]) <= 1, steps


def test_grants_come_in_whole_batches_unless_exact():
    intake = Intake("E-v5", 3, 1)
    for a in ("a", "b"):
        intake.heard_from(a, now=0.0, batch_size=64)
    assert flow_budget(intake, 300, 0, now=0.0) == {"a": (0, -1, 128), "b": (0, -1, 128)}, "44 steps wait for a batch"
    assert flow_budget(intake, 319, 0, now=0.0) == {"a": (0, -1, 128), "b": (0, -1, 128)}
    assert flow_budget(intake, 320, 0, now=0.0) == {"a": (0, -1, 192), "b": (0, -1, 128)}
    assert flow_budget(intake, 330, 0, exact=True, now=0.0) == {"a": (0, -1, 197), "b": (0, -1, 133)}


@pytest.mark.parametrize("seed, lead", [(0, 512), (1, 512), (2, 512), (0, 32)])
def test_a_learner_bound_run_sends_full_batches_and_exactly_its_total(seed, lead):
    """Learner and actors as in a learner-bound run: the budget grows by one step per update, grants
    travel with random delays, and the last steps go out exactly. At least 90% of transitions
    travel in full batches (about half here without quanta), and the learner accepts exactly the
    total, also with a lead below one batch (no deadlock: exact grants once it waits on data)."""
    import random

    rng = random.Random(seed)
    total, warmup, batch = 3000, 500, 64
    intake = Intake("E-v5", 3, 1, heartbeat_timeout=1e9)
    actors = {f"a{i}": SimulatedActor(f"a{i}", batch) for i in range(2)}
    sizes, to_learner = [], []
    for a in actors:
        intake.heard_from(a, now=0.0, batch_size=batch)
    updates = 0
    for _ in range(400_000):
        if intake.accepted_steps >= total and not to_learner:
            break
        if updates < intake.accepted_steps - warmup and rng.random() < 0.5:
            updates += 1  # the learner is the bottleneck: one update at a time, whenever one is due
        if rng.random() < 0.02:  # FlowControl
            allowed = min(warmup + updates + lead, total)
            waiting = updates >= intake.accepted_steps - warmup and not any(r.granted for r in intake.actors.values())
            exact = allowed >= total or waiting  # as the learner node decides
            for a, (_, seq, granted) in flow_budget(intake, allowed, intake.accepted_steps, exact, now=0.0).items():
                actors[a].grants.append((seq, granted))
        if to_learner and rng.random() < 0.3:
            m = to_learner.pop(0)
            sizes.append(len(m.reward))
            intake.accept(m, 1, False, now=0.0)
        actors[rng.choice(sorted(actors))].turn(rng, to_learner)
        assert intake.accepted_steps <= total
    assert intake.accepted_steps == total
    full = sum(n for n in sizes if n == batch) / total
    assert full >= 0.9 or lead < batch, f"{full:.0%} of transitions in full batches ({len(sizes)} batches)"
