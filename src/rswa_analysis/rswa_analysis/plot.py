"""Learning curves like the paper's Fig. 1 (`rswa plot`, `rswa report`), and the report's other figures.

Mean evaluation return against env steps, a shaded band of one standard deviation across seeds,
one line per algorithm x weighting, one panel per env.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rswa_core.config import to_dict
from rswa_core.run.run_dir import (CONFIG, EVALUATIONS, STATS, read_config, read_jsonl, read_summary,
                                   stop_at_return_met)

from .labels import label, run_labels


@dataclass
class Curve:
    env: str
    label: str  # "TD3+RSWA"
    seed: int
    steps: np.ndarray
    returns: np.ndarray
    source: str
    stopped: bool = False  # ended by stop_at_return: drawn at its last return after it stopped


def evaluation_points(records) -> tuple[np.ndarray, np.ndarray]:
    seen: dict[int, float] = {}
    for steps, value in records:
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            seen[int(steps)] = float(value)
    xs = sorted(seen)
    return np.asarray(xs, float), np.asarray([seen[x] for x in xs], float)


def load_run(run: Path) -> Curve:
    cfg = read_config(run)
    curve = Curve(cfg.env, label(cfg.algo, cfg.ensemble.weighting), int(cfg.seed), np.zeros(0), np.zeros(0), str(run))
    summary = read_summary(run, missing={})
    if (run / EVALUATIONS).exists():  # one record per evaluation, final one included
        records = read_jsonl(run / EVALUATIONS)
        curve.steps, curve.returns = evaluation_points((r["env_steps"], r["return"]) for r in records)
        curve.stopped = bool(stop_at_return_met(summary))
        return curve
    # Older run directories: evaluations only inside the periodic stats, the final one in the summary.
    points = [(r["eval_env_steps"], r["eval_return"]) for r in read_jsonl(run / STATS)]
    if summary.get("eval_return") is not None and not math.isnan(summary["eval_return"]):
        points.append((summary["eval_env_steps"], summary["eval_return"]))
    curve.steps, curve.returns = evaluation_points(points)
    return curve


def labelled(curves: list[Curve]) -> list[Curve]:
    """The curves, those of run directories labelled by what differs between them (run_labels)."""
    runs = [i for i, c in enumerate(curves) if (Path(c.source) / CONFIG).exists()]
    configs = [to_dict(read_config(curves[i].source)) for i in runs]
    for i, text in zip(runs, run_labels(configs)):
        curves[i].label = text
    return curves


def aggregate(curves: list[Curve]):
    """(env, label) -> (grid, mean, std, seeds). Each seed's curve is interpolated on the union of
    evaluation steps, within the range all seeds ran; a seed that stopped at stop_at_return counts at
    its last return after it stopped, since it ended solved."""
    groups: dict[tuple[str, str], list[Curve]] = defaultdict(list)
    for c in curves:
        if len(c.steps):
            groups[(c.env, c.label)].append(c)
    out = {}
    for key, members in groups.items():
        running = [c.steps.max() for c in members if not c.stopped]
        grid = common_grid([c.steps for c in members], min(running) if running else max(c.steps.max() for c in members))
        values = np.stack([np.interp(grid, c.steps, c.returns) for c in members])  # holds the last value beyond it
        out[key] = (grid, values.mean(0), values.std(0), len(members))
    return out


def common_grid(steps: list[np.ndarray], hi: float | None = None) -> np.ndarray:
    """The union of the runs' evaluation steps, from where all have begun up to hi (default: where
    the first has ended)."""
    lo = max(s.min() for s in steps)
    hi = min(s.max() for s in steps) if hi is None else hi
    grid = np.unique(np.concatenate(steps))
    return grid[(grid >= lo) & (grid <= hi)]


def label_axes(ax, title: str, ylabel: str, legend_size: int = 8, legend_outside: bool = False) -> None:
    ax.set_title(title)
    ax.set_xlabel("env steps")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if legend_outside:
        ax.legend(fontsize=legend_size - 1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(fontsize=legend_size)


def panels(count: int, width: float, height: float):
    """A figure of `count` panels side by side, drawn without a display: (figure, axes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, count, figsize=(width * count, height), squeeze=False)
    return fig, axes[0]


def curves_figure(curves: list[Curve]):
    """(figure, aggregate(curves)): one panel per env, a line and a one-std band per label."""
    groups = aggregate(curves)
    if not groups:
        raise ValueError("no evaluation returns in these runs")
    envs = sorted({env for env, _ in groups})
    lines = max(sum(e == env for e, _ in groups) for env in envs)
    many = lines > 6  # then the legend goes beside the panel, and the colours come from a longer cycle
    fig, axes = panels(len(envs), 9.5 if many else 5.5, max(4.0, 0.28 * lines) if many else 4.0)
    for ax, env in zip(axes, envs):
        if many:
            ax.set_prop_cycle(color=[plt_colors(i) for i in range(lines)])
        for (e, name), (grid, mean, std, n) in sorted(groups.items()):
            if e != env:
                continue
            line, = ax.plot(grid, mean, label=f"{name} ({n} seed{'s' if n > 1 else ''})")
            ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.12 if many else 0.2)
        label_axes(ax, env, "mean evaluation return", legend_outside=many)
    fig.tight_layout()
    return fig, groups


def plt_colors(i: int):
    import matplotlib

    return matplotlib.colormaps["tab20"](i % 20)


def value_figure(runs):
    """The learner's value estimate of the evaluation episodes' first states (solid) against the
    discounted return they got (dashed), mean over seeds, one panel per env. runs: rswa report's
    RunResults, with value estimates at every evaluation."""
    envs = sorted({r.env for r in runs})
    fig, axes = panels(len(envs), 6.5, 4.2)
    for ax, env in zip(axes, envs):
        labels = sorted({r.label for r in runs if r.env == env})
        for name in labels:
            members = [r for r in runs if r.env == env and r.label == name]
            grid = common_grid([r.steps for r in members])
            estimate = np.mean([np.interp(grid, r.steps, np.asarray(r.value_estimates, float)) for r in members], 0)
            actual = np.mean([np.interp(grid, r.steps, np.asarray(r.discounted_returns, float)) for r in members], 0)
            line, = ax.plot(grid, estimate, label=f"{name}: estimate ({len(members)} seeds)")
            ax.plot(grid, actual, linestyle="--", color=line.get_color(), label=f"{name}: discounted return")
        label_axes(ax, env, "value of the evaluation start states", legend_size=7)
    fig.tight_layout()
    return fig


def time_to_threshold_figure(cells: list[dict]):
    """Env steps to the threshold, one row per method and one dot per seed (seeds at the same step
    side by side); a seed that never reached it is an x at its budget. cells: rswa report's cells
    with time_to_threshold."""
    envs = sorted({c["env"] for c in cells})
    rows = max(sum(c["env"] == env for c in cells) for env in envs)
    fig, axes = panels(len(envs), 10.0, 0.42 * rows + 1.8)
    for ax, env in zip(axes, envs):
        mine = [c for c in cells if c["env"] == env]
        for y, c in enumerate(mine):
            t = c["time_to_threshold"]
            xs = [c["env_steps"] if s is None else s for s in t["env_steps"]]
            for x, dy, never in _side_by_side(xs, [s is None for s in t["env_steps"]]):
                ax.scatter([x], [y + dy], marker="x" if never else "o", color="tab:red" if never else "tab:blue",
                           zorder=3)
            if t["median_env_steps"] is not None:
                ax.plot([t["median_env_steps"]] * 2, [y - 0.35, y + 0.35], color="black")
        ax.set_yticks(range(len(mine)), [f"{c['label']} ({c['time_to_threshold']['reached']}/"
                                         f"{c['time_to_threshold']['seeds']})" for c in mine], fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel(f"env steps to a return of {mine[0]['time_to_threshold']['threshold']:g}")
        ax.set_title(f"{env}: a dot per seed, the median's bar; x: never, drawn at the budget", fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return fig


def _side_by_side(xs: list[float], never: list[bool]) -> list[tuple[float, float, bool]]:
    """(x, vertical offset, never) per seed: seeds at the same x are spread over the row."""
    out, seen = [], {}
    for x, n in zip(xs, never):
        i = seen.get(x, 0)
        seen[x] = i + 1
        out.append((x, 0.12 * ((i + 1) // 2) * (1 if i % 2 else -1), n))
    return out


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


def performance_profile_figure(cells: list[dict], normalizers: dict[str, float]):
    """rliable's performance profile of final returns across envs: for each tau, the fraction of runs
    whose normalised score (final return / the env's normalizer) exceeds it, with stratified
    bootstrap bands. cells: rswa report's cells; only envs with a normalizer and methods with the
    same seed count in every one of them (rliable's [runs, tasks] arrays). None if nothing fits."""
    from rliable import library as rly
    from rliable import plot_utils

    envs = sorted({c["env"] for c in cells} & set(normalizers))
    by_method: dict[str, dict[str, list[float]]] = defaultdict(dict)
    for c in cells:
        if c["env"] in envs:
            by_method[c["weighting"]][c["env"]] = [x / normalizers[c["env"]] for x in c["final"]]
    scores = {m: np.array([per_env[e] for e in envs]).T for m, per_env in by_method.items()
              if set(per_env) == set(envs) and len({len(v) for v in per_env.values()}) == 1}
    if not scores:
        return None
    top = max(float(s.max()) for s in scores.values())
    taus = np.linspace(0.0, max(top, 1.0) * 1.05, 81)
    state = np.random.get_state()  # rliable resamples from numpy's global generator
    np.random.seed(0)
    try:
        profiles, bands = rly.create_performance_profile(scores, taus, reps=500)
    finally:
        np.random.set_state(state)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    names = sorted(scores)
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=bands, ax=ax,
                                         colors=dict(zip(names, [plt_colors(i) for i in range(len(names))])),
                                         xlabel=r"normalised final return $\tau$", labelsize="medium")
    runs = ", ".join(f"{m}: {scores[m].shape[0]} seeds" for m in names)
    ax.set_title(f"Fraction of runs above tau, over {', '.join(envs)} ({runs})", fontsize=8)
    ax.legend(names, fontsize=8)
    fig.tight_layout()
    return fig
