"""When a run learns, from what, and how far its actors may run ahead: one data schedule per kind
of algorithm, so that the trainer and its drivers ask the schedule and never branch on the kind.

Off-policy (TD3, SAC): random actions for warmup_steps, then updates_per_step updates per env step,
each on a minibatch sampled from the replay buffer, whichever policy acted. On-policy (PPO): one
update (an iteration of epochs) over each full rollout, of the current policy's data only.
"""

from __future__ import annotations

import math

from rswa_core.data.buffers import ReplayBuffer, RolloutBuffer, make_buffer


class OffPolicySchedule:
    current_policy_only = False  # a batch from any policy version is learned from
    exact_grants = False  # actors send whole batches; the learner does not wait on a remainder
    takes_seed_data = True

    def __init__(self, cfg, buffer: ReplayBuffer):
        self.buffer = buffer
        self.warmup_steps, self.updates_per_step = cfg.warmup_steps, cfg.updates_per_step
        self.total_env_steps, self.batch_size = cfg.total_env_steps, cfg.algo_params().batch_size

    def warming_up(self, env_steps: int) -> bool:
        return env_steps < self.warmup_steps

    def target_updates(self, env_steps: int) -> int:
        return int(max(env_steps - self.warmup_steps, 0) * self.updates_per_step)

    def update_due(self, env_steps: int, update_step: int) -> bool:
        return update_step < self.target_updates(env_steps) and len(self.buffer) > 0

    def env_steps_allowed(self, env_steps: int, update_step: int, lead: int) -> int:
        """lead: env steps the actors may run ahead of the update-to-data ratio."""
        allowed = self.warmup_steps + int(update_step / self.updates_per_step) + lead
        if len(self.buffer) == 0:
            # Resumed without the replay buffer: updates wait for data, so data must not wait for
            # updates (a run stopped with `lead` steps not yet learned from deadlocked here).
            allowed = max(allowed, env_steps + lead)
        return min(allowed, self.total_env_steps)

    def update_to_data_ratio(self, env_steps: int, update_step: int) -> float:
        learning_steps = env_steps - self.warmup_steps
        return update_step / learning_steps if learning_steps > 0 else math.nan

    def publish_due(self, update_step: int, publish_every: int) -> bool:
        """Whether a driver that hands the policy out does so after this update."""
        return update_step % publish_every == 0

    def resume_note(self) -> str:
        return "" if len(self.buffer) else ", empty replay buffer"

    def steps_to_clean_stop(self) -> int:
        """Env steps before a checkpoint loses no data: none, the replay buffer is kept whole."""
        return 0


class OnPolicySchedule:
    current_policy_only = True  # a batch from an older policy is rejected, and must carry log-probs
    exact_grants = True  # the rollout's last steps go out a step at a time if they must
    takes_seed_data = False
    warmup_steps = 0
    batch_size = 0  # the whole rollout

    def __init__(self, cfg, buffer: RolloutBuffer):
        self.buffer = buffer
        self.rollout_steps, self.total_env_steps = cfg.ppo.rollout_steps, cfg.total_env_steps

    def warming_up(self, env_steps: int) -> bool:
        return False

    def update_due(self, env_steps: int, update_step: int) -> bool:
        return len(self.buffer) >= self.rollout_steps

    def env_steps_allowed(self, env_steps: int, update_step: int, lead: int) -> int:
        """No lead: data beyond the rollout would come from a policy about to be replaced."""
        return min(env_steps + max(self.rollout_steps - len(self.buffer), 0), self.total_env_steps)

    def update_to_data_ratio(self, env_steps: int, update_step: int) -> float:
        return math.nan  # an update is a rollout's epochs, not a step's

    def publish_due(self, update_step: int, publish_every: int) -> bool:
        return True  # a new policy version after every iteration: its rollout is the next one's data

    def resume_note(self) -> str:
        return ""

    def steps_to_clean_stop(self) -> int:
        """Env steps to the rollout's end: a checkpoint drops a partial rollout, whose steps would be
        counted and never learned from."""
        return self.rollout_steps - len(self.buffer) if len(self.buffer) else 0


def make_schedule(cfg, obs_dim: int, action_dim: int, seed: int) -> OffPolicySchedule | OnPolicySchedule:
    """The schedule of a run of cfg, with the buffer it learns from (seeded with seed)."""
    buffer = make_buffer(cfg, obs_dim, action_dim, seed)
    return OnPolicySchedule(cfg, buffer) if buffer.on_policy else OffPolicySchedule(cfg, buffer)
