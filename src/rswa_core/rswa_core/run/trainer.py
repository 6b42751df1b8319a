"""The trainer: everything about a run except where its transitions come from.

It owns the learner, its data schedule (rswa_core.run.schedule: the replay or rollout buffer, when an
update is due, how far actors may run ahead), the evaluation and checkpoint schedules, and its run
directory (written through run_dir.RunLog alone). Two drivers feed it and call step() after their
data: `rswa_core.run.local` steps an env in this process, and the learner node takes batches from DDS.
Either can resume the other's run, since both write one checkpoint schema.

Thread-safe where the learner node needs it: add() (its executor thread) and update() (its update
thread) share the buffer under one lock.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from rswa_core.acting.policy import PolicyActor
from rswa_core.data.buffers import OfflineBuffer, ReplayBuffer, bootstrap_masks, mixed_batch
from rswa_core.run.checkpoint import load_checkpoint, save_checkpoint
from rswa_core.config import TrainConfig
from rswa_core.options import default
from rswa_core.acting.envs import make_env
from rswa_core.agents.factory import make_learner
from rswa_core.cpu import this_machine
from rswa_core import seeds
from rswa_core.agents.networks import ActionScale
from rswa_core.progress import PhaseTimes, Progress, RunClock
from rswa_core.run.statistics import PER_CRITIC_UPDATE_KEYS, update_values
from rswa_core.run.run_dir import RunLog, new_run_dir, read_config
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


@dataclass
class Evaluation:
    returns: list[float]  # undiscounted, per episode
    discounted_returns: list[float]  # from each episode's first state, with the algorithm's gamma
    start_obs: np.ndarray  # [episodes, obs_dim]

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))


def run_episodes(actor: PolicyActor, env, episodes: int, seed: int, gamma: float = 0.99) -> Evaluation:
    """`episodes` deterministic-policy episodes, episode i seeded seed + i."""
    returns, discounted, starts = [], [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        starts.append(obs)
        done, total, total_discounted, discount = False, 0.0, 0.0, 1.0
        while not done:
            _, env_action, _ = actor.act(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(env_action)
            total += float(reward)
            total_discounted += discount * float(reward)
            discount *= gamma
            done = terminated or truncated
        returns.append(total)
        discounted.append(total_discounted)
    return Evaluation(returns, discounted, np.asarray(starts, np.float32))


def evaluate(actor: PolicyActor, env, episodes: int, seed: int) -> float:
    """Mean undiscounted return of `episodes` deterministic-policy episodes."""
    return run_episodes(actor, env, episodes, seed).mean_return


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
        self.eval_env = make_env(cfg.env, cfg.seed + seeds.EVALUATION)
        obs_space, action_space = self.eval_env.observation_space, self.eval_env.action_space
        self.obs_dim, self.action_dim = obs_space.shape[0], action_space.shape[0]
        self.scale = ActionScale(action_space.low, action_space.high)
        self.learner = make_learner(cfg, self.obs_dim, self.action_dim, action_space.low, action_space.high)
        self.schedule = make_schedule(cfg, self.obs_dim, self.action_dim, cfg.seed + seeds.REPLAY)
        self.buffer = self.schedule.buffer
        # seed_from data apart from the online buffer when offline_ratio > 0
        self.offline = OfflineBuffer(self.obs_dim, self.action_dim, cfg.seed + seeds.OFFLINE, bootstrap_masks(cfg),
                                     cfg.ensemble.bootstrap_p) if cfg.offline_ratio else None
        self.lock = threading.Lock()
        # The state a checkpoint holds (see state()).
        self.env_steps = 0
        self.policy_version = 0  # bumped by a driver that hands the policy out (the learner node)
        self.next_eval = cfg.eval_every
        self.next_checkpoint = checkpoint_every
        self.seeded = 0
        self.resumed_acting_state: dict = {}  # the driver's own state as the checkpoint held it (the local loop's RNG)
        self._read_acting_state: Callable[[], dict] = lambda: self.resumed_acting_state
        self._read_transport: Callable[[], dict] = dict
        self.open_episodes: dict[str, Episode | None] = {}  # per stream, the episode its last batch left open
        self.last_eval: tuple[int, float] | None = None  # (env_steps, return)
        self.best_eval: tuple[int, float] | None = None  # (env_steps, return) of the highest evaluation
        self.last_eval_update = -1  # the update step of the policy last evaluated
        self.reached_target: dict | None = None  # the evaluation that met stop_at_return, once one has
        self.clock = RunClock()
        self.phases = PhaseTimes()  # where this process's time goes (summary.json's time_by_phase)
        self.machines = [this_machine()]  # every machine that trained this run, in order, this one last
        self.last_stats: dict = {}
        self._env_steps_per_s: float | None = None  # the driver's latest measured rate, for the progress file
        self.finished = False
        self._update_clock: tuple[int, float, float] | None = None  # (update, wall, process CPU) of the first update
        self.update_timing: dict = {}  # this process's pace (see _time_update)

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
        self._read_transport = transport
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
            evaluations = trainer.run_log.evaluations()
            if evaluations:
                trainer.last_eval = (evaluations[-1]["env_steps"], evaluations[-1]["return"])
                trainer.last_eval_update = evaluations[-1]["update_step"]
                best = max(evaluations, key=lambda e: e["return"])
                trainer.best_eval = (best["env_steps"], best["return"])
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
            self.seed_buffer.add_transitions(t, self.scale.to_norm(t.action))
            self.seeded += len(t)

    @property
    def seed_buffer(self) -> ReplayBuffer:
        """Where seed_from data goes: the offline buffer (offline_ratio > 0), else the replay buffer."""
        return self.buffer if self.offline is None else self.offline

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
        return self.reached_target is None and self.schedule.update_due(self.env_steps, self.learner.update_step)

    def update(self) -> bool:
        """One update if one is due (PPO: one iteration over a full rollout). False: none was due."""
        if not self.update_due():
            return False
        t = self.phases.mark()
        with self.lock:
            if self.offline is not None:
                batch = mixed_batch(self.buffer, self.offline, self.schedule.batch_size, self.cfg.offline_ratio,
                                    self.learner.device)
            else:
                batch = self.buffer.next_batch(self.schedule.batch_size, self.learner.device)
        t = self.phases.add("sampling", t)
        self.last_stats = self.learner.update(batch)
        self.phases.add("update", t)
        self._time_update()
        return True

    def _time_update(self) -> None:
        """Updates per wall second and CPU seconds (all of this process's threads) per update, from
        the first update this process made to the newest: what `rswa bench tax` compares."""
        now, cpu, step = time.monotonic(), time.process_time(), self.learner.update_step
        if self._update_clock is None:
            self._update_clock = (step, now, cpu)
            return
        step0, now0, cpu0 = self._update_clock
        n = step - step0
        self.update_timing = {"updates": n, "seconds": round(now - now0, 3),
                              "updates_per_s": round(n / max(now - now0, 1e-9), 2),
                              "cpu_s_per_update": round((cpu - cpu0) / n, 6)}

    def env_steps_allowed(self, lead: int) -> int:
        """How far actors may run ahead: the flow-control budget that keeps the schedule above.
        lead: env steps they may run ahead of the update-to-data ratio (off-policy only)."""
        if self.reached_target is not None:
            return self.env_steps
        return self.schedule.env_steps_allowed(self.env_steps, self.learner.update_step, lead)

    def warming_up(self) -> bool:
        return self.schedule.warming_up(self.env_steps)

    def done(self) -> bool:
        """The budget is spent and learned from, or an evaluation met stop_at_return."""
        return self.reached_target is not None or (self.env_steps >= self.cfg.total_env_steps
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
        """At each multiple of eval_every, until an evaluation meets the target: a distributed run's
        actors still send data while it stops, and its last evaluation is the one that met it."""
        if self.reached_target is not None or not self.cfg.eval_episodes or self.env_steps < self.next_eval:
            return
        t = self.phases.mark()
        at = self.evaluate()[0]
        self.phases.add("evaluation", t)
        while self.next_eval <= at:
            self.next_eval += self.cfg.eval_every

    def evaluate(self) -> tuple[int, float]:
        """The deterministic policy's mean return, at the env steps read once as it starts: a
        distributed learner's intake thread adds data meanwhile. The record also holds the learner's
        value of the episodes' first states beside the discounted return they then got (its bias)."""
        cfg = self.cfg
        with self.lock:
            at, update_step = self.env_steps, self.learner.update_step
        run = run_episodes(self.acting_policy(cfg.seed), self.eval_env, cfg.eval_episodes, cfg.seed + seeds.EVALUATION,
                           cfg.algo_params().gamma)
        ret = run.mean_return
        value = self.learner.value_estimate(run.start_obs)
        wall_s, cpu_s = round(self.wall_s(), 2), round(self.cpu_s(), 2)
        self.last_eval, self.last_eval_update = (at, ret), update_step
        if self.best_eval is None or ret > self.best_eval[1]:
            self.best_eval = (at, ret)
        self.run_log.evaluation({"env_steps": at, "return": ret, "episodes": cfg.eval_episodes,
                                 "update_step": update_step, "wall_s": wall_s, "cpu_s": cpu_s,
                                 "value_estimate": float(np.mean(value)),
                                 "discounted_return": float(np.mean(run.discounted_returns))})
        self.log(f"eval at {at} env steps: return {ret:.1f}")
        target = cfg.stop_at_return
        if target is not None and ret >= target and self.reached_target is None:
            self.reached_target = {"threshold": target, "return": ret, "env_steps": at,
                                   "update_step": update_step, "wall_s": wall_s}
            self.log(f"return {ret:.1f} >= stop_at_return {target:g}: stopping after {at} env steps "
                     f"and {wall_s:.0f} s")
        return at, ret

    def checkpoint_due(self) -> bool:
        return self.env_steps >= self.next_checkpoint

    def state(self) -> dict:
        """The checkpoint schema, the same for every driver. PPO's partial rollout is dropped (on-policy
        data of a policy that the resumed run may not reproduce; the local driver stops at a rollout's
        end, distributed learners lose it), and so is the env's own state: a resumed run starts fresh
        episodes."""
        s = {"learner": self.learner.state(), "env_steps": self.env_steps, "policy_version": self.policy_version,
             "next_eval": self.next_eval, "seeded": self.seeded, "acting": self._read_acting_state(),
             "wall_s": self.wall_s(), "cpu_s": self.cpu_s(), "reached_target": self.reached_target,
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
        self.next_eval, self.seeded = int(s["next_eval"]), int(s["seeded"])
        self.resumed_acting_state = s["acting"]
        self.clock = RunClock(float(s.get("wall_s", 0.0)), float(s.get("cpu_s", 0.0)))
        self.reached_target = s.get("reached_target")
        here = self.machines[-1]
        self.machines = [m for m in s.get("machines", []) if m != here] + [here]
        self.next_checkpoint = (self.env_steps // self.checkpoint_every + 1) * self.checkpoint_every
        if "replay" in s:
            self.buffer.load_state(s["replay"])
        if "offline" in s and self.offline is not None:
            self.offline.load_state(s["offline"])
        if self.cfg.seed_from and not len(self.seed_buffer):  # not in this checkpoint: it is read again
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
        summary = self.write_summary()
        self.write_progress()
        return summary

    def finish(self) -> dict:
        """The end of the run: the final policy is always evaluated, then checkpointed."""
        if self.cfg.eval_episodes and self.last_eval_update != self.learner.update_step:
            self.evaluate()
        self.finished = True
        self.clock.stop()
        summary = self.checkpoint()
        reached = " (stop_at_return reached)" if self.reached_target else ""
        self.note(f"finished at env step {self.env_steps}{reached}")
        return summary

    # --- what a run directory tells its readers ---
    def summary(self) -> dict:
        """With the driver's transport: where the data came from (batch counts, actors)."""
        cfg = self.cfg
        eval_steps, eval_return = self.last_eval or (0, math.nan)
        best_steps, best_return = self.best_eval or (0, math.nan)
        return {"algo": cfg.algo, "weighting": cfg.ensemble.weighting, "k": cfg.ensemble.k, "env": cfg.env,
                "seed": cfg.seed, "runner": self.runner, "update_step": self.learner.update_step,
                "env_steps": self.env_steps, "policy_version": self.policy_version, "finished": self.finished,
                "stopped_at_target": self.reached_target, "wall_s": round(self.wall_s(), 2),
                "cpu_s": round(self.cpu_s(), 2), "eval_return": eval_return, "eval_env_steps": eval_steps,
                "best_eval_return": best_return, "best_eval_env_steps": best_steps, "seeded_transitions": self.seeded,
                "transport": self._read_transport(), "update_timing": self.update_timing, "machines": self.machines,
                "time_by_phase": self.phases.summary(other=self.runner == "local")}

    def progress(self, env_steps_per_s: float, updates_per_s: float) -> Progress:
        eval_return = self.last_eval[1] if self.last_eval else math.nan
        best_steps, best_return = self.best_eval or (0, math.nan)
        return Progress(self.env_steps, self.cfg.total_env_steps, self.learner.update_step, env_steps_per_s,
                        updates_per_s, eval_return, best_return, best_steps, self.cfg.stop_at_return)

    def record_stats(self, stats: dict, **driver: float | int | dict) -> None:
        """A line of stats.jsonl: counters, the update stats (a snapshot of last_stats: the update
        thread replaces it whole) with the K critics' |TD errors| and weights, and the driver's own."""
        t = self.phases.mark()
        values = update_values(stats)
        for name in PER_CRITIC_UPDATE_KEYS:
            if name in values:  # K numbers a line: six decimals keep the file small
                values[name] = [round(v, 6) for v in values[name]]
        record = {"time": time.time(), "wall_s": round(self.wall_s(), 2), "update_step": self.learner.update_step,
                  "env_steps": self.env_steps, "replay_size": len(self.buffer), **values}
        self.run_log.stats({**record, **driver})
        self.phases.add("statistics", t)

    def write_summary(self) -> dict:
        summary = self.summary()
        self.run_log.summary(summary)
        return summary

    def write_progress(self, env_steps_per_s: float | None = None) -> None:
        """env_steps_per_s: the driver's newest measurement; without one, the last it gave."""
        if env_steps_per_s is not None:
            self._env_steps_per_s = env_steps_per_s
        t = self.phases.mark()
        self.run_log.progress({
            "env_steps": self.env_steps, "total_env_steps": self.cfg.total_env_steps,
            "update_step": self.learner.update_step,
            "eval_return": self.last_eval[1] if self.last_eval else None,
            "best_eval_return": self.best_eval[1] if self.best_eval else None,
            "stop_at_return": self.cfg.stop_at_return, "wall_s": round(self.wall_s(), 2),
            "env_steps_per_s": self._env_steps_per_s, "time": time.time()})
        self.phases.add("statistics", t)
