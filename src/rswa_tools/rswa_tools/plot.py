"""`rswa plot`: learning curves like the paper's Fig. 1, from run directories or bags.

Mean evaluation return against env steps, a shaded band of one standard deviation across seeds,
one line per algorithm x weighting, one panel per env.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml


@dataclass
class Curve:
    env: str
    label: str  # "TD3+RSWA"
    seed: int
    steps: np.ndarray
    returns: np.ndarray
    source: str


def label(algo: str, weighting: str) -> str:
    return algo.upper() if weighting == "none" else f"{algo.upper()}+{weighting.upper() if weighting in ('rswa', 'rswu') else weighting.capitalize()}"


def _points(records) -> tuple[np.ndarray, np.ndarray]:
    seen: dict[int, float] = {}
    for steps, value in records:
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            seen[int(steps)] = float(value)
    xs = sorted(seen)
    return np.asarray(xs, float), np.asarray([seen[x] for x in xs], float)


def load_run(run: Path) -> Curve:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    curve = Curve(cfg["env"], label(cfg["algo"], cfg["ensemble"]["weighting"]), int(cfg["seed"]), np.zeros(0),
                  np.zeros(0), str(run))
    evaluations = run / "evaluations.jsonl"
    if evaluations.exists():  # one record per evaluation, final one included
        from rswa_core.run_dir import read_jsonl

        curve.steps, curve.returns = _points((r["env_steps"], r["return"]) for r in read_jsonl(evaluations))
        return curve
    # Older run directories: evaluations only inside the periodic stats, the final one in the summary.
    records = [json.loads(line) for line in (run / "stats.jsonl").read_text().splitlines() if line.strip()]
    points = [(r["eval_env_steps"], r["eval_return"]) for r in records]
    summary = run / "summary.json"
    if summary.exists():
        s = json.loads(summary.read_text())
        if s.get("eval_return") is not None and not math.isnan(s["eval_return"]):
            points.append((s["eval_env_steps"], s["eval_return"]))
    curve.steps, curve.returns = _points(points)
    return curve


def load_bag(bag: Path) -> Curve:
    from rswa_msgs.msg import LearnerStats, TransitionBatch

    from rswa_recorder.bag import read_messages
    from rswa_recorder.bag_io import decode

    points, name, env = [], None, "?"
    for m in read_messages(bag, {"/rswa/stats", "/rswa/transitions"}):
        if m.topic == "/rswa/stats":
            s = decode(m.data, LearnerStats)
            name = label(s.algorithm, s.weighting)
            points.append((s.eval_env_steps, s.eval_return))
        elif env == "?":
            env = decode(m.data, TransitionBatch).env_id
    steps, returns = _points(points)
    return Curve(env, name or "?", hash(str(bag)) % 10_000, steps, returns, str(bag))


def load(path: Path) -> Curve:
    path = Path(path)
    if (path / "config.yaml").exists() and ((path / "evaluations.jsonl").exists() or (path / "stats.jsonl").exists()):
        return load_run(path)
    if (path / "metadata.yaml").exists() or path.suffix == ".mcap":
        return load_bag(path)
    raise ValueError(f"{path} is neither a run directory (stats.jsonl) nor a bag")


def aggregate(curves: list[Curve]):
    """(env, label) -> (grid, mean, std, seeds). Each seed's curve is interpolated on the union of
    evaluation steps, within its own range only."""
    groups: dict[tuple[str, str], list[Curve]] = defaultdict(list)
    for c in curves:
        if len(c.steps):
            groups[(c.env, c.label)].append(c)
    out = {}
    for key, members in groups.items():
        lo = max(c.steps.min() for c in members)
        hi = min(c.steps.max() for c in members)
        grid = np.unique(np.concatenate([c.steps for c in members]))
        grid = grid[(grid >= lo) & (grid <= hi)]
        values = np.stack([np.interp(grid, c.steps, c.returns) for c in members])
        out[key] = (grid, values.mean(0), values.std(0), len(members))
    return out


def make_figure(paths):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = [load(Path(p)) for p in paths]
    groups = aggregate(curves)
    if not groups:
        raise ValueError("no evaluation returns in these runs")
    envs = sorted({env for env, _ in groups})
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 4), squeeze=False)
    for ax, env in zip(axes[0], envs):
        for (e, label), (grid, mean, std, n) in sorted(groups.items()):
            if e != env:
                continue
            line, = ax.plot(grid, mean, label=f"{label} ({n} seed{'s' if n > 1 else ''})")
            ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2)
        ax.set_title(env)
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean evaluation return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig, groups


def save(fig, output: str) -> list[str]:
    """Writes the PNG and the SVG beside it (or the one format named)."""
    out = Path(output)
    written = []
    for suffix in ([out.suffix] if out.suffix in (".png", ".svg") else [".png"]) + \
                  ([".svg"] if out.suffix == ".png" else []) + ([".png"] if out.suffix == ".svg" else []):
        path = out.with_suffix(suffix)
        fig.savefig(path, dpi=120)
        written.append(str(path))
    return written
