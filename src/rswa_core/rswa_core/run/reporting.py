"""Reporting, one of a run's roles: summary.json, progress.json and stats.jsonl, what a run
directory tells its readers while the run goes on (rswa_core.run.run_dir says who reads them)."""

from __future__ import annotations

import math
import time
from typing import Callable, NamedTuple

from rswa_core.config import TrainConfig
from rswa_core.progress import PhaseTimes, Progress
from rswa_core.run.evaluation import Evaluator
from rswa_core.run.run_dir import STOP_AT_RETURN_MET, RunLog
from rswa_core.run.statistics import PER_CRITIC_UPDATE_KEYS, update_values


class RunFacts(NamedTuple):
    """The trainer's counters, as a report reads them."""

    update_step: int
    env_steps: int
    policy_version: int
    finished: bool
    wall_s: float
    cpu_s: float
    seeded: int
    replay_size: int
    machines: list


class UpdatePace:
    """Updates per wall second and CPU seconds (all of this process's threads) per update, from the
    first update this process made to the newest: what `rswa bench tax` compares."""

    def __init__(self):
        self.first: tuple[int, float, float] | None = None  # (update, wall, process CPU)
        self.timing: dict = {}

    def mark(self, update_step: int) -> None:
        now, cpu = time.monotonic(), time.process_time()
        if self.first is None:
            self.first = (update_step, now, cpu)
            return
        step0, now0, cpu0 = self.first
        n = update_step - step0
        self.timing = {"updates": n, "seconds": round(now - now0, 3),
                       "updates_per_s": round(n / max(now - now0, 1e-9), 2),
                       "cpu_s_per_update": round((cpu - cpu0) / n, 6)}


class RunReporter:
    """Writes the run's reports from facts() (the trainer's counters, read at each write), the
    evaluator's last and best, and transport() (where the data came from, the driver's)."""

    def __init__(self, cfg: TrainConfig, runner: str, run_log: RunLog, evaluator: Evaluator, phases: PhaseTimes,
                 facts: Callable[[], RunFacts]):
        self.cfg, self.runner, self.run_log, self.evaluator, self.phases, self.facts = \
            cfg, runner, run_log, evaluator, phases, facts
        self.transport: Callable[[], dict] = dict
        self.pace = UpdatePace()
        self._env_steps_per_s: float | None = None  # the driver's latest measured rate, for the progress file

    def summary(self) -> dict:
        cfg, f, ev = self.cfg, self.facts(), self.evaluator
        eval_steps, eval_return = ev.last or (0, math.nan)
        best_steps, best_return = ev.best or (0, math.nan)
        return {"algo": cfg.algo, "weighting": cfg.ensemble.weighting, "k": cfg.ensemble.k, "env": cfg.env,
                "seed": cfg.seed, "runner": self.runner, "update_step": f.update_step,
                "env_steps": f.env_steps, "policy_version": f.policy_version, "finished": f.finished,
                STOP_AT_RETURN_MET: ev.stop_at_return_met, "wall_s": round(f.wall_s, 2),
                "cpu_s": round(f.cpu_s, 2), "eval_return": eval_return, "eval_env_steps": eval_steps,
                "best_eval_return": best_return, "best_eval_env_steps": best_steps, "seeded_transitions": f.seeded,
                "transport": self.transport(), "update_timing": self.pace.timing, "machines": f.machines,
                "time_by_phase": self.phases.summary(other=self.runner == "local")}

    def write_summary(self) -> dict:
        summary = self.summary()
        self.run_log.summary(summary)
        return summary

    def progress(self, env_steps_per_s: float, updates_per_s: float) -> Progress:
        f, ev = self.facts(), self.evaluator
        eval_return = ev.last[1] if ev.last else math.nan
        best_steps, best_return = ev.best or (0, math.nan)
        return Progress(f.env_steps, self.cfg.total_env_steps, f.update_step, env_steps_per_s, updates_per_s,
                        eval_return, best_return, best_steps, self.cfg.stop_at_return)

    def write_progress(self, env_steps_per_s: float | None = None) -> None:
        """env_steps_per_s: the driver's newest measurement; without one, the last it gave."""
        if env_steps_per_s is not None:
            self._env_steps_per_s = env_steps_per_s
        t = self.phases.mark()
        f, ev = self.facts(), self.evaluator
        self.run_log.progress({
            "env_steps": f.env_steps, "total_env_steps": self.cfg.total_env_steps, "update_step": f.update_step,
            "eval_return": ev.last[1] if ev.last else None, "best_eval_return": ev.best[1] if ev.best else None,
            "stop_at_return": self.cfg.stop_at_return, "wall_s": round(f.wall_s, 2),
            "env_steps_per_s": self._env_steps_per_s, "time": time.time()})
        self.phases.add("statistics", t)

    def stats(self, stats: dict, **driver: float | int | dict) -> None:
        """A line of stats.jsonl: counters, the update stats (a snapshot of the learner's last: the
        update thread replaces it whole) with the K critics' |TD errors| and weights, and the driver's own."""
        t = self.phases.mark()
        values = update_values(stats)
        for name in PER_CRITIC_UPDATE_KEYS:
            if name in values:  # K numbers a line: six decimals keep the file small
                values[name] = [round(v, 6) for v in values[name]]
        f = self.facts()
        record = {"time": time.time(), "wall_s": round(f.wall_s, 2), "update_step": f.update_step,
                  "env_steps": f.env_steps, "replay_size": f.replay_size, **values}
        self.run_log.stats({**record, **driver})
        self.phases.add("statistics", t)
