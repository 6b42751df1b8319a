"""Every statistic a run reports, declared once: its name (the LearnerStats field, the stats.jsonl
key), who measures it, its TensorBoard tag and its column in `rswa monitor`. What each means is
written beside its field in rswa_msgs/msg/LearnerStats.msg. The learner node fills LearnerStats,
stats.jsonl and TensorBoard from this list, a local run's stats.jsonl gets the update statistics
from it too, and the monitor's two learner tables show the statistics that name a column."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch


@dataclass(frozen=True)
class Statistic:
    name: str
    source: str  # "update": every learner's update returns it; "node": the learner node measures it
    tensorboard: str | None = None  # its tag, logged each stats period (or at each evaluation, below)
    per_critic: bool = False  # a list over the K critics; TensorBoard gets its largest entry
    per_evaluation: bool = False  # TensorBoard gets it once per evaluation, at the evaluation's env step
    monitor: str | None = None  # its column in `rswa monitor`'s learner table
    shown_as: str = "{:.3g}"  # how the monitor writes it


STATISTICS = (
    Statistic("critic_loss", "update", "loss/critic", monitor="critic loss", shown_as="{:.4g}"),
    Statistic("actor_loss", "update", "loss/actor", monitor="actor loss", shown_as="{:.4g}"),
    Statistic("alpha", "update", "sac/alpha", monitor="alpha"),
    Statistic("q_mean", "update", "critics/q_mean", monitor="Q mean", shown_as="{:.4g}"),
    Statistic("td_error_mean", "update", "critics/td_error_mean"),
    Statistic("td_error_std", "update", "critics/td_error_std"),
    Statistic("td_error_min", "update"),
    Statistic("td_error_max", "update"),
    Statistic("approx_kl", "update", "ppo/approx_kl", monitor="KL"),
    Statistic("entropy", "update", "ppo/entropy", monitor="entropy"),
    Statistic("grad_clip_rate", "update", "ppo/grad_clip_rate", monitor="clipped", shown_as="{:.2f}"),
    Statistic("value_diversity", "update", "ppo/value_diversity"),
    Statistic("critic_weights", "update", "critics/weight_max", per_critic=True),
    Statistic("critic_td_errors", "update", per_critic=True),
    Statistic("policy_version", "node", monitor="policy", shown_as="v{}"),
    Statistic("updates_per_s", "node", "train/updates_per_s", monitor="upd/s", shown_as="{:.1f}"),
    Statistic("env_steps_per_s", "node", "train/env_steps_per_s", monitor="steps/s", shown_as="{:.1f}"),
    Statistic("update_to_data_ratio", "node", "train/update_to_data_ratio", monitor="update:data", shown_as="{:.3f}"),
    Statistic("version_lag_mean", "node", "data/version_lag", monitor="lag", shown_as="{:.2f}"),
    Statistic("policy_latency_s", "node", "data/policy_latency_s"),
    Statistic("num_actors", "node", monitor="actors", shown_as="{}"),
    Statistic("batches_accepted", "node"),
    Statistic("batches_rejected", "node", "data/batches_rejected", monitor="rejected", shown_as="{}"),
    Statistic("sequence_gaps", "node", monitor="gaps", shown_as="{}"),
    Statistic("eval_return", "node", "eval/return", per_evaluation=True),
    Statistic("eval_env_steps", "node"),
    Statistic("eval_best_return", "node"),
    Statistic("eval_best_env_steps", "node"),
)
BY_NAME = {s.name: s for s in STATISTICS}
# The scalars every learner's update returns (its per-critic lists come as "weights" and "td_errors").
UPDATE_STATS = tuple(s.name for s in STATISTICS if s.source == "update" and not s.per_critic)
NODE_STATS = tuple(s.name for s in STATISTICS if s.source == "node")
PER_CRITIC_UPDATE_KEYS = {"critic_weights": "weights", "critic_td_errors": "td_errors"}
EVAL_RETURN_TAG = BY_NAME["eval_return"].tensorboard


def update_values(stats: dict) -> dict:
    """An update's statistics as a record holds them: every scalar of UPDATE_STATS as a float (NaN
    where this learner has none) and each per-critic tensor, where the update made one, as floats."""
    values = {key: float(stats.get(key, math.nan)) for key in UPDATE_STATS}
    for name, key in PER_CRITIC_UPDATE_KEYS.items():
        if key in stats:
            values[name] = torch.as_tensor(stats[key]).float().tolist()  # bf16 learners too
    return values


def tensorboard_scalars(value_of: Callable[[str], object]) -> dict[str, float]:
    """The stats period's TensorBoard scalars, each statistic read by name (those logged per
    evaluation apart)."""
    scalars = {}
    for stat in STATISTICS:
        if stat.tensorboard and not stat.per_evaluation:
            value = value_of(stat.name)
            scalars[stat.tensorboard] = (max(value) if len(value) else math.nan) if stat.per_critic else value
    return scalars


def monitor_columns(stats, source: str) -> list[tuple[str, str]]:
    """(column, text) of each statistic of `source` ("update" or "node") the monitor shows, in
    declared order, read from a LearnerStats message (or anything with the fields); NaN reads "-"."""
    columns = []
    for stat in STATISTICS:
        if stat.monitor and stat.source == source:
            value = getattr(stats, stat.name)
            nan = isinstance(value, float) and math.isnan(value)
            columns.append((stat.monitor, "-" if nan else stat.shown_as.format(value)))
    return columns
