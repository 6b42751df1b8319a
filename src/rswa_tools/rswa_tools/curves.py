"""The curves `rswa plot` draws: of run directories (rswa_analysis.plot) and of bags, whose learner
statistics hold the evaluations."""

from __future__ import annotations

from pathlib import Path

from rswa_analysis.labels import label
from rswa_analysis.plot import Curve, evaluation_points, labelled, load_run
from rswa_core.run.run_dir import is_run_dir


def load_bag(bag: Path) -> Curve:
    from rswa_msgs.msg import LearnerStats, TransitionBatch

    from rswa_recorder.bag import read_messages
    from rswa_recorder.bag_io import RECORDED_STATS, RECORDED_TRANSITIONS, decode

    points, name, env = [], None, "?"
    for m in read_messages(bag, {RECORDED_STATS, RECORDED_TRANSITIONS}):
        if m.topic == RECORDED_STATS:
            s = decode(m.data, LearnerStats)
            name = label(s.algorithm, s.weighting)
            points.append((s.eval_env_steps, s.eval_return))
        elif env == "?":
            env = decode(m.data, TransitionBatch).env_id
    steps, returns = evaluation_points(points)
    return Curve(env, name or "?", hash(str(bag)) % 10_000, steps, returns, str(bag))


def load(path: Path) -> Curve:
    path = Path(path)
    if is_run_dir(path):
        return load_run(path)
    from rswa_recorder.bag import is_bag

    if is_bag(path):
        return load_bag(path)
    raise ValueError(f"{path} is neither a run directory (config and evaluations) nor a bag")


def load_all(paths) -> list[Curve]:
    """Curves of several runs or bags; the runs are labelled by what differs between them."""
    return labelled([load(Path(p)) for p in paths])
