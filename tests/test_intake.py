"""Issue 4: the learner's intake and flow-control bookkeeping, without DDS (table-driven)."""

from __future__ import annotations

import numpy as np
import pytest

from rswa_learner.ros.convert import BatchError, Transitions, transitions_to_msg
from rswa_learner.ros.intake import Intake, flow_budget


def msg(actor="a", seq=0, n=4, version=1, obs_dim=3):
    t = Transitions(obs=np.zeros((n, obs_dim), np.float32), action=np.zeros((n, 1), np.float32),
                    reward=np.zeros(n, np.float32), next_obs=np.zeros((n, obs_dim), np.float32),
                    terminated=np.zeros(n, bool), truncated=np.zeros(n, bool), log_prob=np.zeros(n, np.float32),
                    episode_id=np.zeros(n, np.uint64))
    return transitions_to_msg(t, actor, seq, version, "E-v5")


def test_sequences_gaps_duplicates():
    intake = Intake("E-v5", 3, 1)
    intake.accept(msg(seq=10), 1, False, now=0.0)  # first batch: no gap, whatever its number
    intake.accept(msg(seq=13), 1, False, now=0.0)  # 11 and 12 missing
    with pytest.raises(BatchError, match="duplicate"):
        intake.accept(msg(seq=13), 1, False, now=0.0)
    assert intake.sequence_gaps == 2 and intake.accepted_steps == 8 and intake.rejected["duplicate_or_stale_sequence"] == 1


def test_ppo_rejects_other_policy_versions():
    intake = Intake("E-v5", 3, 1)
    with pytest.raises(BatchError, match="stale_policy"):
        intake.accept(msg(version=1), 2, True)
    intake.accept(msg(version=2), 2, True)


@pytest.mark.parametrize("accepted, allowed, actors, expect_share", [(0, 100, 2, 50), (99, 100, 2, 1),
                                                                     (100, 100, 3, 0), (0, 10, 3, 4)])
def test_flow_budget_split(accepted, allowed, actors, expect_share):
    intake = Intake("E-v5", 3, 1, heartbeat_timeout=5.0)
    for i in range(actors):
        intake.heard_from(f"a{i}", now=0.0)
    intake.accepted_steps = accepted
    budget = flow_budget(intake, allowed, now=1.0)
    assert sorted(budget) == [f"a{i}" for i in range(actors)]
    assert {granted for _, granted in budget.values()} == {expect_share}
    assert flow_budget(intake, allowed, now=100.0) == {}, "silent actors get no budget"
