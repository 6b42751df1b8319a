"""The trainer: everything about a run except where its transitions come from.

It owns the learner, its data schedule (rswa_core.run.schedule: the replay or rollout buffer, when an
update is due, how far actors may run ahead), the checkpoint schedule and its run directory (written
through run_dir.RunLog alone). Three parts hold a role each: the batches it draws
(data.buffers.BatchSource), its evaluations (run.evaluation.Evaluator) and its reports
(run.reporting.RunReporter).

Two drivers feed it and call step() after their data: `rswa_core.run.local` steps an env in this
process, and the learner node takes batches from DDS. Either can resume the other's run, since both
write one checkpoint schema.

Thread-safe where the learner node needs it: add() (its executor thread) and update() (its update
thread) share the buffer under one lock.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from rswa_core.acting.policy import PolicyActor
from rswa_core.data.buffers import BatchSource, OfflineBuffer, bootstrap_masks
from rswa_core.run.checkpoint import load_checkpoint, save_checkpoint
from rswa_core.config import TrainConfig
from rswa_core.options import default
from rswa_core.agents.factory import make_learner
from rswa_core.cpu import this_machine
from rswa_core import seeds
from rswa_core.agents.networks import ActionScale
from rswa_core.progress import PhaseTimes, RunClock
from rswa_core.run.evaluation import Evaluator
from rswa_core.run.reporting import RunFacts, RunReporter
from rswa_core.run.run_dir import STOP_AT_RETURN_MET, RunLog, new_run_dir, read_config, stop_at_return_met
from rswa_core.run.schedule import make_schedule
from rswa_core.data.transitions import Transitions, episode_segments



@dataclass
class Episode:
    """A training episode, ended by a terminated or truncated transition."""

    stream: str  # the actor that ran it
    episode_id: int
    episode_return: float
    length: int
    policy_version: int  # of the batch it ended in
    env_steps: int  # the trainer's env steps at its end (so far, while open)


# Fills a trainer's buffer from its seed_from (rswa_recorder.bag_io.seed_trainer_from_bag).
SeedLoader = Callable[["Trainer", str, Callable[[str], None]], object]


class Trainer:
    """One run in one run directory. Start one with Trainer.start, continue one with Trainer.resume."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, runner: str,
                 checkpoint_every: int = default("checkpoint_every"), save_replay: bool | None = None,
                 log: Callable[[str], None] = print):
        self.cfg, self.runner, self.log = cfg, runner, log
        self.run_log = RunLog(run_dir)
        self.checkpoint_every = checkpoint_every
        # A local run always keeps its buffer in checkpoints (its resume is then exact); else the option.
        self.save_replay = (runner == "local" or default("save_replay")) if save_replay is None else save_replay
        self.evaluator = Evaluator(cfg)
        obs_space, action_space = self.evaluator.env.observation_space, self.evaluator.env.action_space
        self.obs_dim, self.action_dim = obs_space.shape[0], action_space.shape[0]
        self.scale = ActionScale(action_space.low, action_space.high)
        self.learner = make_learner(cfg, self.obs_dim, self.action_dim, action_space.low, action_space.high)
        self.schedule = make_schedule(cfg, self.obs_dim, self.action_dim, cfg.seed + seeds.REPLAY)
        self.buffer = self.schedule.buffer
        # seed_from data apart from the online buffer when offline_ratio > 0
        self.offline = OfflineBuffer(self.obs_dim, self.action_dim, cfg.seed + seeds.OFFLINE, bootstrap_masks(cfg),
                                     cfg.ensemble.bootstrap_p) if cfg.offline_ratio else None
        self.batches = BatchSource(self.buffer, self.offline, self.schedule.batch_size, cfg.offline_ratio)
        self.lock = threading.Lock()
        # The state a checkpoint holds (see state()).
        self.env_steps = 0
        self.policy_version = 0  # bumped by a driver that hands the policy out (the learner node)
        self.next_checkpoint = checkpoint_every
        self.seeded = 0
        self.resumed_acting_state: dict = {}  # the driver's own state as the checkpoint held it (the local loop's RNG)
        self._read_acting_state: Callable[[], dict] = lambda: self.resumed_acting_state
        self.open_episodes: dict[str, Episode | None] = {}  # per stream, the episode its last batch left open
        self.clock = RunClock()
        self.phases = PhaseTimes()  # where this process's time goes (summary.json's time_by_phase)
        self.machines = [this_machine()]  # every machine that trained this run, in order, this one last
        self.last_stats: dict = {}
        self.finished = False
        self.reporter = RunReporter(cfg, runner, self.run_log, self.evaluator, self.phases, self.facts)

    @property
    def run_dir(self) -> Path:
        return self.run_log.path

    @property
    def update_step(self) -> int:
        return self.learner.update_step

    @property
    def actor_changes(self) -> int:
        """How often the acting policy changed: a driver that acts in-process reloads it then."""
        return self.learner.actor_changes

    @property
    def replay_size(self) -> int:
        return len(self.buffer)

    def policy_state(self) -> dict:
        return self.learner.policy_state()

    @property
    def policy_spec(self):
        """What an actor needs to build the policy that policy_state() fills."""
        return self.learner.spec

    def attach(self, transport: Callable[[], dict], acting_state: Callable[[], dict] | None = None) -> None:
        """What only the driver knows, read at each checkpoint: where the data came from (the
        summary's transport) and, if it acts, its acting state (kept for an exact resume)."""
        self.reporter.transport = transport
        if acting_state is not None:
            self._read_acting_state = acting_state

    # --- a run directory: new or continued ---
    @classmethod
    def start(cls, cfg: TrainConfig, run_dir: Path, runner: str, seed_loader: SeedLoader | None = None,
              **kw) -> "Trainer":
        new_run_dir(run_dir, cfg)
        return cls.resume(run_dir, runner, seed_loader, **kw)

    @classmethod
    def resume(cls, run_dir: Path, runner: str, seed_loader: SeedLoader | None = None, **kw) -> "Trainer":
        """Continue from checkpoints/latest; a run directory without one (an experiment cell not yet
        run) starts from scratch with its config. seed_loader(trainer, seed_from, log) fills the
        buffer from seed_from where the run does not hold that data yet (the drivers pass the bag
        reader, which the core does not import)."""
        trainer = cls(read_config(run_dir), run_dir, runner, **kw)
        if trainer.run_log.has_checkpoint():
            state, _ = load_checkpoint(trainer.run_log.checkpoint)
            trainer.load_state(state)
            trainer.run_log.rewind(trainer.env_steps)
            trainer.evaluator.resume(trainer.run_log.evaluations())
            message = (f"resumed at env step {trainer.env_steps} (update {trainer.learner.update_step}, "
                       f"policy version {trainer.policy_version}"
                       + trainer.schedule.resume_note() + ")")
        else:
            message = "started"
        trainer.note(message)
        if seed_loader is not None and trainer.needs_seed_data():
            seed_loader(trainer, trainer.cfg.seed_from, trainer.log)
        return trainer

    def note(self, event: str) -> None:
        """A start, resume or finish: logged, and kept in runner.log (which driver did what, when)."""
        self.run_log.note(event, self.runner)
        self.log(f"{self.runner}: {self.describe()} -> {self.run_dir}: {event}")

    def describe(self) -> str:
        cfg = self.cfg
        return (f"{cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, seed {cfg.seed}, "
                f"obs {self.obs_dim}, action {self.action_dim}, {cfg.total_env_steps} env steps")

    # --- data in ---
    def add(self, t: Transitions, stream: str, policy_version: int = 0) -> list[Episode]:
        """Transitions with env-unit actions, as actors send them; stream: who sent them (PPO keeps
        each stream contiguous for GAE); policy_version: the policy that acted. Returns the episodes
        that these transitions ended, as written to episodes.jsonl."""
        action = self.scale.to_norm(t.action)
        with self.lock:
            self.buffer.add_transitions(t, action, stream)
            steps_before = self.env_steps
            self.env_steps += len(t)
        return self._end_episodes(t, stream, policy_version, steps_before)

    def _end_episodes(self, t: Transitions, stream: str, policy_version: int, steps_before: int) -> list[Episode]:
        """Episode returns from the transitions themselves, so actors send nothing but transitions.
        An episode spans batches: its open part is kept per stream, by episode id."""
        open_episode = self.open_episodes.get(stream)
        ended = []
        for start, stop, episode_ended in episode_segments(t.terminated | t.truncated):
            episode_id = int(t.episode_id[stop - 1])
            episode = Episode(stream, episode_id, float(t.reward[start:stop].sum(dtype=np.float64)), stop - start,
                              policy_version, steps_before + stop)
            if open_episode is not None and open_episode.episode_id == episode_id:
                episode.episode_return += open_episode.episode_return
                episode.length += open_episode.length
            open_episode = None if episode_ended else episode
            if episode_ended:
                ended.append(episode)
        self.open_episodes[stream] = open_episode
        for e in ended:
            self.run_log.episode({"env_steps": e.env_steps, "actor_id": e.stream, "episode_id": e.episode_id,
                                  "return": e.episode_return, "length": e.length, "policy_version": e.policy_version})
        return ended

    def end_stream(self, stream: str) -> None:
        """A stream's sender restarted: its open episode and trajectory end here, never joined to
        what its next start sends under the same name."""
        with self.lock:
            self.buffer.end_stream(stream)
            self.open_episodes.pop(stream, None)

    def seed(self, t: Transitions) -> None:
        """seed_from data into the offline buffer (offline_ratio > 0) or the replay buffer. It counts
        for neither total_env_steps nor the update-to-data ratio."""
        if not self.schedule.takes_seed_data:
            raise ValueError("seed_from needs an off-policy algorithm: PPO learns from its own policy only")
        with self.lock:
            self.batches.seed_buffer.add_transitions(t, self.scale.to_norm(t.action))
            self.seeded += len(t)

    def needs_seed_data(self) -> bool:
        """seed_from names a bag whose data this run does not hold: a new run, or one resumed
        from a checkpoint without the buffer it went into (load_state then forgot the count)."""
        return bool(self.cfg.seed_from) and not self.seeded

    def next_policy_version(self) -> int:
        """A new version for the policy a driver hands out (the learner node's broadcasts)."""
        with self.lock:
            self.policy_version += 1
            return self.policy_version

    # --- learning, on the data schedule (rswa_core.run.schedule) ---
    def step(self, max_updates: int | None = None, on_updates: Callable[[int], None] | None = None) -> int:
        """What both drivers call after their data: every update due (at most max_updates), then
        on_updates(n) if there were n > 0 (a driver hands out the new policy), then an evaluation and
        a checkpoint if due. Returns n."""
        updates = 0
        while (max_updates is None or updates < max_updates) and self.update():
            updates += 1
        if updates and on_updates is not None:
            on_updates(updates)
        self.evaluate_if_due()
        if self.checkpoint_due():
            self.checkpoint()
        return updates

    def update_due(self) -> bool:
        return (self.evaluator.stop_at_return_met is None
                and self.schedule.update_due(self.env_steps, self.learner.update_step))

    def update(self) -> bool:
        """One update if one is due (PPO: one iteration over a full rollout). False: none was due."""
        if not self.update_due():
            return False
        t = self.phases.mark()
        with self.lock:
            batch = self.batches.next(self.learner.device)
        t = self.phases.add("sampling", t)
        self.last_stats = self.learner.update(batch)
        self.phases.add("update", t)
        self.reporter.pace.mark(self.learner.update_step)
        return True

    def env_steps_allowed(self, lead: int) -> int:
        """How far actors may run ahead: the flow-control budget that keeps the schedule above.
        lead: env steps they may run ahead of the update-to-data ratio (off-policy only)."""
        if self.evaluator.stop_at_return_met is not None:
            return self.env_steps
        return self.schedule.env_steps_allowed(self.env_steps, self.learner.update_step, lead)

    def warming_up(self) -> bool:
        return self.schedule.warming_up(self.env_steps)

    def done(self) -> bool:
        """The budget is spent and learned from, or an evaluation met stop_at_return."""
        return self.evaluator.stop_at_return_met is not None or (self.env_steps >= self.cfg.total_env_steps
                                                   and not self.update_due())

    def wall_s(self) -> float:
        return self.clock.read()[0]

    def cpu_s(self) -> float:
        return self.clock.read()[1]

    # --- evaluations and checkpoints, each on its own env-step schedule ---
    def acting_policy(self, seed: int) -> PolicyActor:
        actor = PolicyActor(self.learner.spec, seed=seed)
        actor.load_weights(self.learner.policy_state())
        return actor

    def evaluate_if_due(self) -> None:
        if not self.evaluator.due(self.env_steps):
            return
        t = self.phases.mark()
        at = self.evaluate()[0]
        self.phases.add("evaluation", t)
        self.evaluator.scheduled(at)

    def evaluate(self) -> tuple[int, float]:
        """The deterministic policy's mean return, at the env steps read once as it starts: a
        distributed learner's intake thread adds data meanwhile."""
        with self.lock:
            at, update_step = self.env_steps, self.learner.update_step
        ret = self.evaluator.run(self.acting_policy(self.cfg.seed), self.learner.value_estimate, at, update_step,
                                 self.clock.read, self.run_log.evaluation, self.log)
        return at, ret

    def checkpoint_due(self) -> bool:
        return self.env_steps >= self.next_checkpoint

    def state(self) -> dict:
        """The checkpoint schema, the same for every driver. PPO's partial rollout is dropped (on-policy
        data of a policy that the resumed run may not reproduce; the local driver stops at a rollout's
        end, distributed learners lose it), and so is the env's own state: a resumed run starts fresh
        episodes."""
        s = {"learner": self.learner.state(), "env_steps": self.env_steps, "policy_version": self.policy_version,
             "next_eval": self.evaluator.next_at, "seeded": self.seeded, "acting": self._read_acting_state(),
             "wall_s": self.wall_s(), "cpu_s": self.cpu_s(), STOP_AT_RETURN_MET: self.evaluator.stop_at_return_met,
             "machines": self.machines}
        buffer_state = self.buffer.state() if self.save_replay else None
        if buffer_state is not None:
            s["replay"] = buffer_state
        if self.offline is not None:  # always: the run's prior data, which no actor can send again
            s["offline"] = self.offline.state()
        return s

    def load_state(self, s: dict) -> None:
        self.learner.load_state(s["learner"])
        self.env_steps, self.policy_version = int(s["env_steps"]), int(s["policy_version"])
        self.seeded = int(s["seeded"])
        self.evaluator.next_at, self.evaluator.stop_at_return_met = int(s["next_eval"]), stop_at_return_met(s)
        self.resumed_acting_state = s["acting"]
        self.clock = RunClock(float(s.get("wall_s", 0.0)), float(s.get("cpu_s", 0.0)))
        here = self.machines[-1]
        self.machines = [m for m in s.get("machines", []) if m != here] + [here]
        self.next_checkpoint = (self.env_steps // self.checkpoint_every + 1) * self.checkpoint_every
        if "replay" in s:
            self.buffer.load_state(s["replay"])
        if "offline" in s and self.offline is not None:
            self.offline.load_state(s["offline"])
        if self.cfg.seed_from and not len(self.batches.seed_buffer):  # not in this checkpoint: it is read again
            self.seeded = 0

    def checkpoint(self) -> dict:
        """Saves the state and writes the summary and the progress; returns the summary written."""
        t = self.phases.mark()
        with self.lock:
            state = self.state()
        save_checkpoint(self.run_log.checkpoint, state, {"update_step": self.learner.update_step,
                                                         "env_steps": self.env_steps, "algo": self.cfg.algo,
                                                         "env": self.cfg.env, "runner": self.runner})
        while self.next_checkpoint <= self.env_steps:
            self.next_checkpoint += self.checkpoint_every
        self.phases.add("checkpoint", t)
        summary = self.reporter.write_summary()
        self.reporter.write_progress()
        return summary

    def finish(self) -> dict:
        """The end of the run: the final policy is always evaluated, then checkpointed."""
        if self.cfg.eval_episodes and self.evaluator.last_update != self.learner.update_step:
            self.evaluate()
        self.finished = True
        self.clock.stop()
        summary = self.checkpoint()
        reached = " (stop_at_return reached)" if self.evaluator.stop_at_return_met else ""
        self.note(f"finished at env step {self.env_steps}{reached}")
        return summary

    def facts(self) -> RunFacts:
        """The counters the reporter writes."""
        wall_s, cpu_s = self.clock.read()
        return RunFacts(self.learner.update_step, self.env_steps, self.policy_version, self.finished, wall_s, cpu_s,
                        self.seeded, len(self.buffer), self.machines)
