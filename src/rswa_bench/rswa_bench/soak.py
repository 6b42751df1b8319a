"""`rswa bench soak`: a distributed run (learner, 2 actors, recorder) with faults on a schedule: an
actor SIGKILLed and started again under its own id every `actor_every` s (the two in turn), the
recorder stopped and started again into a new bag every `recorder_every` s, and the learner SIGKILLed
once at `learner_at` s and resumed from its checkpoint. Every process's RSS, open file descriptors
and threads are sampled every `sample_every` s (from /proc: Linux only). The schedule's seconds count
from the learner's first accepted batch, so a slow start on a busy machine takes nothing from it.

The soak lasts its minutes, whatever the machine's speed: env steps are counted, not budgeted. At
the schedule's end, and SETTLE_S after the last actor start at the latest, it stops the run as an
operator would: the actors first, then the learner once it has taken what they sent (its
checkpoint), then the recorder. With `budget`, the run may end sooner, at its budget. At the end:

- ended cleanly: the learner exited on its own at the budget, or on the soak's SIGINT, with code 0
  and its summary written;
- lasted the schedule: it ran to the schedule's end, so every planned fault happened (a budget that
  a fast machine finishes sooner fails this);
- rejoined: every start of every actor sent data (with a budget: those made with a tenth of it or
  more left), as the bags' incarnations show. An actor sends only on a grant the learner made to
  that start, so sending means the learner took it back under its id;
- accepted once: the learner's replay holds no transition twice and as many as it counted; each
  replay transition missing from the bags came while the recorder was away (the recorder's gap); each
  bag transition missing from the replay was lost with the killed learner: sent after its last
  checkpoint, before the resumed learner's first stats record (the earlier bound is not checked);
- growth: each process's RSS, fds and threads from `warmup` s on (the learner's from its restart),
  first minute's mean against last minute's.

The CLI hands in the node commands (rswa_runner's, as `rswa train` starts them), so nothing here
starts a node by name."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from rswa_core.run.run_dir import CHECKPOINT, STATS, SUMMARY, node_log, read_jsonl, read_progress, read_summary

SOAK_JSON, SOAK_PLOT = "soak.json", "soak.png"


@dataclass
class Schedule:
    minutes: float
    actor_every: float = 180.0
    recorder_every: float = 420.0
    learner_at: float | None = None  # default: half way
    sample_every: float = 10.0
    warmup: float = 300.0  # growth is measured after it

    def __post_init__(self):
        if self.learner_at is None:
            self.learner_at = self.minutes * 30.0
        for name in ("minutes", "actor_every", "recorder_every", "sample_every"):
            if getattr(self, name) <= 0:
                raise ValueError(f"soak: {name.replace('_', '-')} must be > 0")
        if not 0 < self.learner_at < self.minutes * 60:
            raise ValueError(f"soak: learner-at {self.learner_at:g} s is outside the {self.minutes:g}-minute schedule")


@dataclass
class Node:
    name: str
    argv: list[str]
    log: Path
    proc: subprocess.Popen | None = None
    starts: list[float] = field(default_factory=list)  # soak seconds of each start
    samples: list[tuple[float, int, int, int]] = field(default_factory=list)  # (s, rss bytes, fds, threads)

    def start(self, at: float, argv: list[str] | None = None) -> None:
        self.argv = argv or self.argv
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log, "a") as out:
            self.proc = subprocess.Popen(self.argv, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        self.starts.append(at)

    def kill(self, sig: int) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()

    def sample(self, at: float) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            status = Path(f"/proc/{self.proc.pid}/status").read_text()
            fds = len(os.listdir(f"/proc/{self.proc.pid}/fd"))
        except (FileNotFoundError, ProcessLookupError):  # it ended between the poll and the read
            return
        fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
        rss = int(fields["VmRSS"].split()[0]) * 1024
        self.samples.append((round(at, 1), rss, fds, int(fields["Threads"])))


def growth(samples: list[tuple[float, int, int, int]], since: float) -> dict | None:
    """RSS, fds and threads: the mean of the first minute from `since` against the last minute's."""
    kept = [s for s in samples if s[0] >= since]
    if len(kept) < 2 or kept[-1][0] - kept[0][0] < 120:
        return None
    first = [s for s in kept if s[0] < kept[0][0] + 60]
    last = [s for s in kept if s[0] > kept[-1][0] - 60]
    out = {}
    for i, key in ((1, "rss"), (2, "fds"), (3, "threads")):
        a, b = np.mean([s[i] for s in first]), np.mean([s[i] for s in last])
        out[key] = {"first": round(float(a), 1), "last": round(float(b), 1), "growth": round(float(b / a - 1), 4)}
    out["from_s"], out["to_s"] = kept[0][0], kept[-1][0]
    return out


def _row_keys(obs, reward, next_obs) -> list[bytes]:
    """A transition's identity (the replay keeps actions normalised, a bag in env units: not the action)."""
    rows = np.concatenate([np.asarray(obs, np.float32), np.asarray(reward, np.float32).reshape(-1, 1),
                           np.asarray(next_obs, np.float32)], axis=1)
    return [hashlib.blake2b(r.tobytes(), digest_size=16).digest() for r in rows]


def _stats_timeline(run_dir: Path, t0_ns: int) -> list[tuple[float, int]]:
    """(soak seconds, env_steps) of each of the learner's stats records, both of its lives."""
    return [(r["time"] - t0_ns / 1e9, r["env_steps"]) for r in read_jsonl(run_dir / STATS)]


def _learner_back(timeline: list[tuple[float, int]], restart: float) -> float | None:
    """Soak seconds of the resumed learner's first stats record: from then on it takes batches again."""
    after = [at for at, _ in timeline if at > restart]
    return round(min(after), 1) if after else None


def accounting(run_dir: Path, bags: list[Path], learner_back: float | None, t0_ns: int, env_id: str, obs_dim: int,
               action_dim: int) -> dict:
    """The learner's replay against what the bags recorded (see the module's docstring)."""
    from rswa_core.run.checkpoint import load_checkpoint
    from rswa_recorder.bag_io import LoadReport, transitions_from_bag

    replay = load_checkpoint(run_dir / CHECKPOINT)[0]["replay"]["arrays"]
    replay_keys = _row_keys(replay["obs"], replay["reward"], replay["next_obs"])
    recorded: dict[bytes, float] = {}  # transition -> soak seconds of its batch's stamp
    starts: dict[str, set[int]] = {}  # actor -> the incarnations that sent what the bags hold
    duplicates_in_bags = 0
    for bag in bags:
        for msg, t in transitions_from_bag(bag, env_id, obs_dim, action_dim, LoadReport()):
            stamp = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec - t0_ns) / 1e9
            for key in _row_keys(t.obs, t.reward, t.next_obs):
                duplicates_in_bags += key in recorded
                recorded[key] = stamp
            starts.setdefault(msg.actor_id, set()).add(msg.incarnation)
    sent = {a: sorted((i - t0_ns) / 1e9 for i in s) for a, s in starts.items()}  # soak seconds of each start
    unique = set(replay_keys)
    lost = [s for k, s in recorded.items() if k not in unique]
    return {"replay": len(replay_keys), "replay_twice": len(replay_keys) - len(unique), "recorded": len(recorded),
            "recorded_twice": duplicates_in_bags, "recorder_gap": len(unique - recorded.keys()),
            "lost_at_learner_kill": len(lost), "lost_s": [round(min(lost), 1), round(max(lost), 1)] if lost else None,
            "lost_after_the_learner_was_back": sum(learner_back is None or s > learner_back for s in lost),
            "starts_recorded": {a: len(s) for a, s in sorted(starts.items())}, "starts_sent_s": sent}


def silent_starts(starts: dict[str, list[float]], sent: dict[str, list[float]], steps_at, budget: int | None) -> list:
    """The actor starts owed data that sent none: each start (with a budget: made with a tenth of it
    or more left, else the learner may have none to grant it) whose process sent nothing before the
    actor's next start. starts: the soak's start times; sent: the bags' starts that sent."""
    silent = []
    for actor, times in starts.items():
        for begun, then in zip(times, [*times[1:], float("inf")]):
            owed = budget is None or steps_at(begun) < 0.9 * budget
            # An incarnation is the process's own clock at its start: after the soak's start, before the next.
            if owed and not any(begun - 1.0 <= s < then for s in sent.get(actor, [])):
                silent.append({"actor": actor, "started_s": round(begun, 1)})
    return silent


def main(commands: Callable[[Path], dict[str, list[str]]], run_dir: Path, schedule: Schedule, env_id: str,
         obs_dim: int, action_dim: int, budget: int | None, log) -> dict:
    """commands(bag) -> {recorder, learner, actor-0, actor-1: argv}, the recorder writing into bag.
    budget: the run's env steps, or None: the schedule alone ends it."""
    run_dir = Path(run_dir)
    bags = [run_dir / "bag"]
    first = commands(bags[0])
    nodes = {name: Node(name, argv, node_log(run_dir, name)) for name, argv in first.items()}
    for node in nodes.values():  # the recorder first: it is subscribed before any transition is sent
        node.start(0.0)
    learner, recorder = nodes["learner"], nodes["recorder"]
    actors = [n for name, n in nodes.items() if name.startswith("actor-")]
    # The schedule's clock starts at the learner's first accepted batch: a busy machine's slow start
    # (imports, discovery) is not taken from the schedule, and a start is not killed before it could send.
    launched = time.monotonic()
    startup = _await_training(run_dir, learner, log)
    clock0, t0_ns = time.monotonic(), time.time_ns()
    now = lambda: time.monotonic() - clock0  # noqa: E731
    for node in nodes.values():
        node.starts = [round(launched - clock0, 1)]
    end = schedule.minutes * 60
    stop_at = end  # the schedule's end, later where an actor started less than SETTLE_S before it
    next_actor, next_recorder, next_sample, turn = schedule.actor_every, schedule.recorder_every, 0.0, 0
    learner_restart, recorder_gaps, events = None, [], []
    progress = _Progress(run_dir)
    stopped_by_soak = False
    try:
        # To the stop (or the budget: the learner exits), or a failure: no new env step for STALL_S after the schedule.
        while startup is not None and learner.proc.poll() is None and not (now() > end and progress.stalled(STALL_S)):
            if now() >= stop_at:
                stopped_by_soak = _stop_run(actors, learner, run_dir, log)
                break
            t = now()
            if t >= next_sample:
                for node in nodes.values():
                    node.sample(t)
                next_sample += schedule.sample_every
                log(f"[{t / 60:5.1f} min] " + ", ".join(f"{n.name} {n.samples[-1][1] / 2**20:.0f} MB" for n in
                                                        nodes.values() if n.samples and n.samples[-1][0] == round(t, 1))
                    + f" | {len(events)} faults")
            if t < end and t >= next_actor:
                actor = actors[turn % len(actors)]
                actor.kill(signal.SIGKILL)
                actor.start(now())
                stop_at = max(stop_at, now() + SETTLE_S)  # the new start gets its time to rejoin
                events.append({"s": round(t, 1), "fault": f"{actor.name} SIGKILLed and started again"})
                next_actor, turn = next_actor + schedule.actor_every, turn + 1
            if t < end and t >= next_recorder:
                recorder.kill(signal.SIGTERM)  # the bag closed: its index written
                bags.append(run_dir / f"bag-{len(bags)}")
                recorder.start(now(), commands(bags[-1])["recorder"])
                recorder_gaps.append((t, now()))
                events.append({"s": round(t, 1), "fault": f"recorder stopped, started again into {bags[-1].name}"})
                next_recorder += schedule.recorder_every
            if learner_restart is None and t >= schedule.learner_at:
                learner.kill(signal.SIGKILL)
                learner.start(now())  # resume:=run_dir: from its latest checkpoint
                learner_restart = now()
                events.append({"s": round(t, 1), "fault": "learner SIGKILLed and resumed"})
            time.sleep(0.5)  # the schedule's own tick: nothing here waits on another process
    finally:
        for node in (*actors, recorder, learner):
            node.kill(signal.SIGINT)
    summary = read_summary(run_dir) if (run_dir / SUMMARY).exists() else {}
    ran = round(now(), 1)
    result = {"minutes": schedule.minutes, "ran_s": ran, "startup_s": startup, "stopped_by_soak": stopped_by_soak,
              "schedule": {
        "actor_every_s": schedule.actor_every, "recorder_every_s": schedule.recorder_every,
        "learner_at_s": schedule.learner_at, "sample_every_s": schedule.sample_every, "warmup_s": schedule.warmup},
        "events": events, "finished": bool(summary.get("finished")), "env_steps": summary.get("env_steps"),
        "learner_exit": learner.proc.returncode}
    timeline = _stats_timeline(run_dir, t0_ns)
    back = _learner_back(timeline, learner_restart) if learner_restart is not None else None
    result["learner_back_s"] = back
    result["accounting"] = acc = accounting(run_dir, bags, back, t0_ns, env_id, obs_dim, action_dim)
    acc["recorder_gaps_s"] = [[round(a, 1), round(b, 1)] for a, b in recorder_gaps]
    result["starts"] = {a.name: len(a.starts) for a in actors}
    acc["budget"] = budget

    def steps_at(second: float) -> int:  # env_steps at a soak second (0 before the first stats record)
        return max([n for at, n in timeline if at <= second], default=0)

    acc["silent_starts"] = silent_starts({a.name: a.starts for a in actors}, acc["starts_sent_s"], steps_at, budget)
    result["growth"] = {n.name: growth(n.samples, max(schedule.warmup, n.starts[-1] if n is learner else 0.0))
                        for n in nodes.values()}
    result["samples"] = {n.name: n.samples for n in nodes.values()}
    result["checks"] = checks(result)
    (run_dir / SOAK_JSON).write_text(json.dumps(result, indent=1))
    plot(result, run_dir / SOAK_PLOT)
    del result["samples"]  # in soak.json and the plot; the printed line stays readable
    result["files"] = [str(run_dir / SOAK_JSON), str(run_dir / SOAK_PLOT)]
    return result


STARTUP_LIMIT_S = 300.0  # from the nodes' start to the learner's first accepted batch
STALL_S = 120.0  # after the schedule: this long without a new env step ends the soak
SETTLE_S = 20.0  # an actor started this long before the stop has had its time to rejoin
QUIET_S = 3.0  # at the stop, after the actors exit: this long without a new env step, the learner has all


def _stop_run(actors: list[Node], learner: Node, run_dir: Path, log) -> bool:
    """The soak's planned end: the actors stop (SIGINT: each sends what it holds), the learner takes
    what is on its way (its env steps quiet for QUIET_S, at most STALL_S), then stops and
    checkpoints. True where the learner was still running to be stopped."""
    for actor in actors:
        actor.kill(signal.SIGINT)
    quiet, deadline = _Progress(run_dir), time.monotonic() + STALL_S
    while not quiet.stalled(QUIET_S) and time.monotonic() < deadline and learner.proc.poll() is None:
        time.sleep(0.5)
    running = learner.proc.poll() is None
    learner.kill(signal.SIGINT)
    log(f"the schedule is over: actors stopped, then the learner at {_latest_env_steps(run_dir)} env steps")
    return running


def _latest_env_steps(run_dir: Path) -> int:
    """The learner's env steps at its newest stats period (0 before the first)."""
    return (read_progress(run_dir) or {}).get("env_steps", 0)


class _Progress:
    """When the learner's env_steps last grew."""

    def __init__(self, run_dir: Path):
        self.run_dir, self.steps, self.since = run_dir, -1, time.monotonic()

    def stalled(self, seconds: float) -> bool:
        steps = _latest_env_steps(self.run_dir)
        if steps > self.steps:
            self.steps, self.since = steps, time.monotonic()
        return time.monotonic() - self.since > seconds


def _await_training(run_dir: Path, learner: Node, log) -> float | None:
    """Seconds from the start to the learner's first accepted batch (its first stats record with an
    env step); None when the learner exits or STARTUP_LIMIT_S passes first."""
    started = time.monotonic()
    while time.monotonic() - started < STARTUP_LIMIT_S and learner.proc.poll() is None:
        if _latest_env_steps(run_dir) > 0:
            waited = round(time.monotonic() - started, 1)
            log(f"first batch accepted {waited:g} s after the start: the schedule starts")
            return waited
        time.sleep(0.5)
    log(f"no batch accepted within {STARTUP_LIMIT_S:g} s of the start (see the node logs in {run_dir})")
    return None


def checks(result: dict) -> dict[str, bool | None]:
    """Each check: True, False, or None where the soak was too short to measure it (growth: after warmup)."""
    acc = result["accounting"]
    grown = [g for g in result["growth"].values() if g is not None]
    ended = result["learner_exit"] == 0 and (result["finished"] or result["stopped_by_soak"])
    return {"ended_cleanly": ended,
            "lasted_the_schedule": result["ran_s"] >= result["minutes"] * 60,
            "rejoined": not acc["silent_starts"],
            "accepted_once": acc["replay_twice"] == 0 and acc["recorded_twice"] == 0
            and acc["replay"] == result["env_steps"] and acc["lost_after_the_learner_was_back"] == 0,
            "rss_within_5_percent": all(g["rss"]["growth"] <= 0.05 for g in grown) if grown else None,
            "fds_and_threads_flat": all(g[k]["last"] <= g[k]["first"] + 1 for g in grown for k in ("fds", "threads"))
            if grown else None}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, samples in result["samples"].items():
        if not samples:
            continue
        s = np.asarray(samples, float)
        for ax, i, scale in zip(axes, (1, 2, 3), (2**-20, 1, 1)):
            ax.plot(s[:, 0] / 60, s[:, i] * scale, ".", ms=3, label=name)
    for ax, label in zip(axes, ("RSS (MB)", "open fds", "threads")):
        ax.set_ylabel(label)
        for e in result["events"]:
            ax.axvline(e["s"] / 60, color="0.85", lw=0.8, zorder=0)
    axes[0].legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel("minutes (grey: a fault)")
    fig.suptitle(f"rswa bench soak: {result['minutes']:g} min, {len(result['events'])} faults, "
                 f"{result['env_steps']} env steps")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
