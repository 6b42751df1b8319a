"""One declaration per statistic (rswa_core/run/statistics.py): every LearnerStats field is declared
there or is one of the message's identity fields, every learner's update returns exactly the
declared update statistics, and no list of statistic names or TensorBoard tag is written anywhere
else in the source."""

from __future__ import annotations

import ast
import math

import torch

from helpers import ROOT, small_config

from rswa_core.data.buffers import synthetic_update_inputs
from rswa_core.agents.factory import make_learner
from rswa_core.run.statistics import (BY_NAME, PER_CRITIC_UPDATE_KEYS, STATISTICS, UPDATE_STATS, tensorboard_scalars,
                                      update_values)

# What a LearnerStats message says beside the statistics: whose run it is, its counters, its target
# and the signing refusals (a map, sent as two lists).
IDENTITY = {"header", "algorithm", "weighting", "ensemble_size", "update_step", "env_steps", "replay_size",
            "refused_reasons", "refused_counts", "stop_at_return"}


def test_every_learner_stats_field_is_a_declared_statistic_or_an_identity_field():
    from rswa_msgs.msg import LearnerStats

    fields = set(LearnerStats.get_fields_and_field_types())
    assert fields - IDENTITY == set(BY_NAME), (sorted(fields - IDENTITY - set(BY_NAME)),
                                               sorted(set(BY_NAME) - fields))
    assert not IDENTITY & set(BY_NAME)
    tags = [s.tensorboard for s in STATISTICS if s.tensorboard]
    assert len(tags) == len(set(tags)), "two statistics share a TensorBoard tag"


def test_the_learners_updates_return_the_declared_update_statistics_and_nothing_else():
    """Each key an update returns is declared (the rest read as NaN: alpha for TD3, approx_kl for
    SAC), and each declared update statistic comes from some learner."""
    returned = set()
    for algo, weighting in [("td3", "rswa"), ("sac", "rswa"), ("ppo", "rswa"), ("td3", "none")]:
        cfg = small_config(algo, weighting)
        learner, inputs = make_learner(cfg, 4, 1, [-3.0], [3.0]), synthetic_update_inputs(cfg, 4, 1)
        for _ in range(3 if algo == "td3" else 1):  # TD3's actor, and so actor_loss, waits policy_delay updates
            stats = learner.update(inputs())
        assert set(stats) <= set(UPDATE_STATS) | set(PER_CRITIC_UPDATE_KEYS.values()), (algo, sorted(stats))
        returned |= set(stats)
    assert returned == set(UPDATE_STATS) | set(PER_CRITIC_UPDATE_KEYS.values())


def test_tensorboard_gets_each_tagged_statistic_the_per_critic_ones_as_their_largest():
    values = {s.name: ([0.1, 0.7, 0.2] if s.per_critic else float(i)) for i, s in enumerate(STATISTICS)}
    scalars = tensorboard_scalars(values.__getitem__)
    assert scalars["critics/weight_max"] == 0.7 and scalars["loss/critic"] == values["critic_loss"]
    assert "eval/return" not in scalars  # logged at its evaluation's env step instead


def test_an_updates_statistics_read_the_same_for_the_message_and_the_file():
    """update_values: one conversion for LearnerStats and stats.jsonl; a statistic this learner has
    not is NaN, and a bf16 learner's per-critic tensors come as floats."""
    values = update_values({"critic_loss": torch.tensor(0.5), "weights": torch.tensor([0.25, 0.75]).bfloat16(),
                            "td_errors": torch.tensor([1.0, 3.0])})
    assert set(values) == set(UPDATE_STATS) | set(PER_CRITIC_UPDATE_KEYS)
    assert values["critic_loss"] == 0.5 and math.isnan(values["alpha"]) and math.isnan(values["approx_kl"])
    assert values["critic_weights"] == [0.25, 0.75] and values["critic_td_errors"] == [1.0, 3.0]
    assert "critic_weights" not in update_values({"critic_loss": 1.0}), "a plain learner has no per-critic lists"


def written_by_hand(tree: ast.AST) -> list[str]:
    """A TensorBoard tag as a string, or a tuple/list/set of three or more statistic names."""
    tags = {s.tensorboard for s in STATISTICS if s.tensorboard}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and node.value in tags:
            found.append(f"tag {node.value!r}")
        elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            names = [e.value for e in node.elts if isinstance(e, ast.Constant) and e.value in BY_NAME]
            if len(names) >= 3:
                found.append(f"names {names}")
    return found


def test_no_statistic_is_declared_by_hand_outside_statistics_py():
    written = {}
    for path in sorted((ROOT / "src").rglob("*.py")):
        if path.name != "statistics.py":
            found = written_by_hand(ast.parse(path.read_text(), str(path)))
            if found:
                written[str(path.relative_to(ROOT))] = found
    assert not written, f"statistics named by hand (use rswa_core.run.statistics): {written}"
    assert written_by_hand(ast.parse('KEYS = ("critic_loss", "actor_loss", "q_mean")'))
    assert written_by_hand(ast.parse('w.scalars(0, {"loss/critic": 1.0})'))


def test_the_monitor_shows_every_statistic_declared_with_a_column_and_nothing_by_hand():
    """The learner table's columns are the run's counters, then each statistic that names a monitor
    column, in declared order, with its value; a statistic this learner has not (NaN) reads "-"."""
    from rich.console import Console

    from rswa_msgs.msg import LearnerStats
    from rswa_tools.monitor import MonitorState, render

    msg = LearnerStats(algorithm="ppo", weighting="rswa", ensemble_size=100, update_step=320, env_steps=20480,
                       replay_size=2048, critic_loss=0.123456, actor_loss=float("nan"), alpha=float("nan"),
                       q_mean=41.25, approx_kl=0.0123, entropy=1.5, policy_version=7, updates_per_s=45.25,
                       env_steps_per_s=999.5, update_to_data_ratio=0.015625, version_lag_mean=0.5, num_actors=2,
                       batches_rejected=3, sequence_gaps=1, eval_return=float("nan"))
    state = MonitorState()
    state.on_stats(msg, now=0.0)
    console = Console(record=True, width=120)
    console.print(render(state, now=0.0))
    lines = console.export_text().splitlines()

    def table(first_column: str) -> dict[str, str]:
        i = next(i for i, line in enumerate(lines) if line.strip("┃ ").startswith(first_column))
        columns = [c.strip() for c in lines[i].strip("┃ ").split("┃")]
        cells = [c.strip() for c in lines[i + 2].strip("│ ").split("│")]
        assert all("…" not in text for text in columns + cells), "a 120-column terminal shows every value whole"
        return dict(zip(columns, cells))

    node, update = table("updates"), table("critic loss")
    declared = {source: [s.monitor for s in STATISTICS if s.monitor and s.source == source]
                for source in ("node", "update")}
    assert list(node) == ["updates", "env steps", "replay", *declared["node"], "refused"]
    assert list(update) == declared["update"]
    assert (node["updates"], node["policy"], node["upd/s"], node["update:data"], node["lag"]) == \
        ("320", "v7", "45.2", "0.016", "0.50")
    assert (node["actors"], node["rejected"], node["gaps"], node["refused"]) == ("2", "3", "1", "-")
    assert (update["critic loss"], update["actor loss"], update["alpha"], update["KL"], update["entropy"]) == \
        ("0.1235", "-", "-", "0.0123", "1.5")
