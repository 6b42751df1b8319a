"""The acting loop, as Acme's EnvironmentLoop: one env, a policy, an adder. The local run and the
actor node both step through it; they differ only in the adder's sink (Trainer.add, or a publish)
and in where the policy comes from (the trainer's newest, or the latest broadcast)."""

from __future__ import annotations

from rswa_core.acting.policy import PolicyActor
from rswa_core.data.adder import TransitionAdder
from rswa_core.progress import PhaseTimes


class EnvironmentLoop:
    """obs is None between episodes: the next step resets first (so an actor resets a robot only
    when it may act). `episodes` is the id of the episode running, bumped as each ends."""

    def __init__(self, env, adder: TransitionAdder, reset_seed: int | None, episodes: int = 0,
                 phases: PhaseTimes | None = None):
        self.env, self.adder = env, adder
        self.obs, self.episodes, self.reset_seed = None, episodes, reset_seed
        self.phases = phases or PhaseTimes()  # acting (the policy), env (its step and resets), adder (storing)

    def reset(self) -> None:
        """The first reset uses reset_seed; later ones continue the env's own generator."""
        self.obs, _ = self.env.reset(seed=self.reset_seed)
        self.reset_seed = None

    def step(self, policy: PolicyActor, random: bool, policy_version: int) -> bool:
        """One env step into the adder; True when it ended the episode."""
        phases = self.phases
        t = phases.mark()
        if self.obs is None:
            self.reset()
            t = phases.add("env", t)
        a_norm, a_env, log_prob = policy.act(self.obs, random=random)
        t = phases.add("acting", t)
        next_obs, reward, terminated, truncated, _ = self.env.step(a_env)
        t = phases.add("env", t)
        # Stored: the env-unit action of the unclipped sample, PPO's log-prob being of it. TD3's, SAC's
        # and random actions are inside the box, where it is the very action the env got.
        self.adder.add(self.obs, policy.scale.to_env(a_norm), reward, next_obs, terminated, truncated, log_prob,
                       self.episodes, 0 if random else policy_version)
        phases.add("storing", t)
        if terminated or truncated:
            self.end_episode()
            return True
        self.obs = next_obs
        return False

    def end_episode(self) -> None:
        """Where an episode ends without a step ending it too (a robot gone quiet mid-episode)."""
        self.episodes += 1
        self.obs = None
