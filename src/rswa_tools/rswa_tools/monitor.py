"""`rswa monitor`: a live terminal dashboard of a training run, from its ROS topics alone."""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from rswa_core.run.statistics import monitor_columns

SPARK = "▁▂▃▄▅▆▇█"


def sparkline(values, width: int = 40) -> str:
    vals = [v for v in list(values)[-width:] if v is not None and not math.isnan(v)]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    span = hi - lo or 1.0
    return "".join(SPARK[min(int((v - lo) / span * (len(SPARK) - 1) + 0.5), len(SPARK) - 1)] for v in vals)


def fmt(x, spec: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def started(incarnation: int) -> str:
    """When this start of an actor process began (its incarnation: the start's wall clock in ns)."""
    return time.strftime("%H:%M:%S", time.localtime(incarnation / 1e9)) if incarnation else "-"


@dataclass
class MonitorState:
    """Everything the dashboard shows; fed by the subscriptions, read by render()."""

    domain: int = 0
    stats: object = None
    stats_time: float = 0.0
    actors: dict = field(default_factory=dict)  # actor_id -> (ActorStatus, time received)
    episodes: dict = field(default_factory=dict)  # actor_id -> deque of returns
    eval_history: deque = field(default_factory=lambda: deque(maxlen=200))

    def on_stats(self, msg, now: float | None = None) -> None:
        self.stats, self.stats_time = msg, time.monotonic() if now is None else now
        new_eval = not self.eval_history or self.eval_history[-1][0] != msg.eval_env_steps
        if not math.isnan(msg.eval_return) and new_eval:
            self.eval_history.append((msg.eval_env_steps, msg.eval_return))

    def on_status(self, msg, now: float | None = None) -> None:
        self.actors[msg.actor_id] = (msg, time.monotonic() if now is None else now)

    def on_episode(self, msg) -> None:
        self.episodes.setdefault(msg.actor_id, deque(maxlen=100)).append(msg.episode_return)


STATES = {0: "warm-up", 1: "running", 2: "paused", 3: "stopping"}


def refusals(msg) -> str:
    """Messages refused by signing, per reason ("-" for none)."""
    return " ".join(f"{r} {n}" for r, n in zip(msg.refused_reasons, msg.refused_counts)) or "-"


def one_row_table(title: str, columns: list[tuple[str, str]]) -> Table:
    table = Table(title=title, expand=True)
    for heading, _ in columns:
        table.add_column(heading, justify="right")
    table.add_row(*(text for _, text in columns))
    return table


def render(state: MonitorState, now: float | None = None, learner_timeout: float = 5.0):
    now = time.monotonic() if now is None else now
    s = state.stats
    if s is None or now - state.stats_time > learner_timeout:
        return Panel(Text(f"no learner found on domain {state.domain}", style="bold red"), title="rswa monitor")
    # The run's counters and the node's statistics, then the last update's: every statistic declared
    # with a monitor column (rswa_core/run/statistics.py), in two tables that fit a 120-column terminal.
    learner = one_row_table(f"learner: {s.algorithm} + {s.weighting} (K={s.ensemble_size})", [
        ("updates", str(s.update_step)), ("env steps", str(s.env_steps)), ("replay", str(s.replay_size)),
        *monitor_columns(s, "node"), ("refused", refusals(s))])
    update = one_row_table("last update", monitor_columns(s, "update"))
    td = f"|TD| per critic: mean {fmt(s.td_error_mean)}  std {fmt(s.td_error_std)}  " \
         f"min {fmt(s.td_error_min)}  max {fmt(s.td_error_max)}"
    weights = list(s.critic_weights)
    if weights:
        w = sorted(weights, reverse=True)
        ws = f"weights w_k (sorted): {sparkline(w, 50)}  max {w[0]:.3f}  min {w[-1]:.4f}"
    else:
        ws = "weights w_k: -"
    evals = [r for _, r in state.eval_history]
    ev = f"eval return: {fmt(s.eval_return, '.1f')} at {s.eval_env_steps} steps  {sparkline(evals, 50)}"
    actors = Table(title="actors", expand=True)
    for col in ("actor", "started", "state", "steps/s", "env steps", "episodes", "last return", "mean return",
                "heartbeat", "policy lag", "refused"):
        actors.add_column(col, justify="right")
    for actor_id, (a, t) in sorted(state.actors.items()):
        actors.add_row(actor_id, started(a.incarnation), STATES.get(a.state, str(a.state)),
                       fmt(a.env_steps_per_s, ".0f"), str(a.env_steps), str(a.episodes),
                       fmt(a.last_episode_return, ".1f"), fmt(a.mean_episode_return, ".1f"),
                       f"{now - t:.1f}s", str(max(s.policy_version - a.policy_version, 0)), refusals(a))
    return Group(learner, update, Text(td), Text(ws), Text(ev), actors)


def run_monitor(domain: int, refresh: float = 1.0, duration: float | None = None) -> int:
    import rclpy
    from rich.live import Live

    from rswa_msgs.msg import ActorStatus, EpisodeReturn, LearnerStats

    from rswa_ros import topics

    rclpy.init(args=[])
    node = rclpy.create_node("rswa_monitor")
    state = MonitorState(domain=domain)
    node.create_subscription(LearnerStats, topics.STATS, state.on_stats, topics.TELEMETRY_QOS)
    node.create_subscription(ActorStatus, topics.ACTOR_STATUS, state.on_status, topics.TELEMETRY_QOS)
    node.create_subscription(EpisodeReturn, topics.EPISODES, state.on_episode, topics.TELEMETRY_QOS)
    start = time.monotonic()
    try:
        with Live(render(state), refresh_per_second=4) as live:
            while rclpy.ok() and (duration is None or time.monotonic() - start < duration):
                rclpy.spin_once(node, timeout_sec=refresh / 4)
                live.update(render(state))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
