"""The progress line of a training run: one format for `rswa train` (from the learner's stats
topic) and `rswa train --local` (from the trainer itself)."""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass


class RecentRate:
    """Env steps per second over the last `window` seconds: the rate the time left is reckoned at."""

    def __init__(self, window: float = 30.0):
        self.window = window
        self.samples: deque[tuple[float, int]] = deque()

    def add(self, env_steps: int, now: float | None = None) -> float:
        """Records a sample; returns the rate over the window (NaN until two samples span time)."""
        now = time.monotonic() if now is None else now
        self.samples.append((now, env_steps))
        while len(self.samples) > 2 and now - self.samples[1][0] >= self.window:
            self.samples.popleft()
        (t0, s0), (t1, s1) = self.samples[0], self.samples[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else math.nan


@dataclass
class Progress:
    env_steps: int
    total_env_steps: int
    update_step: int
    env_steps_per_s: float  # recent rate (RecentRate)
    updates_per_s: float
    eval_return: float  # NaN before the first evaluation
    best_return: float  # NaN before the first evaluation
    best_env_steps: int
    stop_at_return: float | None
    extra: str = ""  # what only one driver knows (actors, policy version)


def duration(seconds: float) -> str:
    """'1h02m', '4m05s', '37s'."""
    seconds = int(round(seconds))
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


def time_left(p: Progress) -> str:
    """At the recent rate, to the end of the budget; with stop_at_return the run may end sooner."""
    steps_left = max(p.total_env_steps - p.env_steps, 0)
    if steps_left == 0:
        return "0s left"
    if not p.env_steps_per_s > 0:
        return "time left -"
    left = f"{duration(steps_left / p.env_steps_per_s)} left"
    return f"<= {left}" if p.stop_at_return is not None else left


def progress_line(p: Progress) -> str:
    pct = 100.0 * p.env_steps / max(p.total_env_steps, 1)
    evaluation = "eval -"
    if not math.isnan(p.eval_return):
        evaluation = f"eval {p.eval_return:.1f} (best {p.best_return:.1f} at {p.best_env_steps}"
        evaluation += f", target {p.stop_at_return:g})" if p.stop_at_return is not None else ")"
    elif p.stop_at_return is not None:
        evaluation += f" (target {p.stop_at_return:g})"
    rate = f"{p.env_steps_per_s:6.0f}" if not math.isnan(p.env_steps_per_s) else "     -"
    parts = [f"  {pct:5.1f}%  env steps {p.env_steps:>8}  updates {p.update_step:>8}  {rate} steps/s  "
             f"{p.updates_per_s:6.0f} upd/s  {time_left(p)}  {evaluation}"]
    if p.extra:
        parts.append(p.extra)
    return "  ".join(parts)


class RunClock:
    """The wall and CPU seconds (every thread of the process) a run has trained, over all the
    processes that continued it. CPU seconds are its cost, which a paused process (SIGSTOP) or a busy
    machine does not inflate. It stops at the run's finish, so every file then says the same."""

    def __init__(self, wall_s_before: float = 0.0, cpu_s_before: float = 0.0):
        self.before = (wall_s_before, cpu_s_before)  # of the run's earlier processes (a resumed run)
        self.start = (time.monotonic(), time.process_time())
        self.stopped: tuple[float, float] | None = None

    def read(self) -> tuple[float, float]:
        if self.stopped is not None:
            return self.stopped
        return self.before[0] + time.monotonic() - self.start[0], self.before[1] + time.process_time() - self.start[1]

    def stop(self) -> None:
        self.stopped = self.read()


class PhaseTimes:
    """Wall seconds a process spends in each phase of its run: the update, replay sampling, acting
    (the policy's forward, the env step, the adder), policy reloads, evaluation, checkpoints and
    statistics. summary.json keeps them (`time_by_phase`), so that a run shows where its time went.
    Each measurement is two perf_counter calls: cheap beside an env step.

        t = phases.mark()
        ...
        t = phases.add("env", t)  # the seconds since t go to "env"; returns now
    """

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.start = time.perf_counter()

    @staticmethod
    def mark() -> float:
        return time.perf_counter()

    def add(self, phase: str, since: float) -> float:
        now = time.perf_counter()
        self.seconds[phase] = self.seconds.get(phase, 0.0) + now - since
        return now

    def summary(self, other: bool) -> dict[str, float]:
        """Seconds per phase since this process started; other: the wall time no phase holds (for a
        driver whose phases run on one thread, one after another)."""
        out = {phase: round(s, 3) for phase, s in sorted(self.seconds.items(), key=lambda kv: -kv[1])}
        if other:
            out["other"] = round(time.perf_counter() - self.start - sum(self.seconds.values()), 3)
        return out
