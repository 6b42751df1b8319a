"""`rswa report EXPERIMENT_DIR`: the results of an experiment as a Markdown table, a JSON file with the
same numbers, learning curves (PNG and SVG), and, per pair (the reference weighting vs each other
one), the difference of means with a bootstrap confidence interval.

Numbers come from each run directory's evaluations.jsonl only: every E env steps, the deterministic
policy's return averaged over the configured evaluation episodes.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from rswa_core.run_dir import read_jsonl
from rswa_tools.plot import label


@dataclass
class RunResult:
    env: str
    algo: str
    weighting: str
    seed: int
    total_env_steps: int
    steps: np.ndarray  # evaluation points
    returns: np.ndarray
    finished: bool
    path: Path

    @property
    def final(self) -> float:
        """The return of the last evaluation, that of the final policy."""
        return float(self.returns[-1])

    @property
    def auc(self) -> float:
        return area_under_curve(self.steps, self.returns)


def area_under_curve(steps, returns) -> float:
    """Trapezoidal area under the evaluation curve divided by its span: the mean return over
    training, in return units (a single evaluation is its own mean)."""
    steps, returns = np.asarray(steps, float), np.asarray(returns, float)
    if len(steps) == 1:
        return float(returns[0])
    return float(np.sum((returns[1:] + returns[:-1]) / 2 * np.diff(steps)) / (steps[-1] - steps[0]))


def bootstrap_diff_ci(a, b, resamples: int = 10_000, level: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """mean(a) - mean(b) and its percentile bootstrap interval, resampling each sample (e.g. the
    seeds of one method) with replacement independently."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) == 0 or len(b) == 0:
        raise ValueError("bootstrap_diff_ci needs two non-empty samples")
    rng = np.random.default_rng(seed)
    means_a = a[rng.integers(0, len(a), (resamples, len(a)))].mean(1)
    means_b = b[rng.integers(0, len(b), (resamples, len(b)))].mean(1)
    tail = (1 - level) / 2 * 100
    lo, hi = np.percentile(means_a - means_b, [tail, 100 - tail])
    return float(a.mean() - b.mean()), float(lo), float(hi)


def load_runs(exp_dir: Path) -> list[RunResult]:
    """Every run directory under exp_dir (one holding config.yaml), with its evaluations."""
    runs = []
    for config in sorted(Path(exp_dir).rglob("config.yaml")):
        run = config.parent
        cfg = yaml.safe_load(config.read_text())
        evals = read_jsonl(run / "evaluations.jsonl")
        summary = {}
        if (run / "summary.json").exists():
            summary = json.loads((run / "summary.json").read_text())
        runs.append(RunResult(cfg["env"], cfg["algo"], cfg["ensemble"]["weighting"], int(cfg["seed"]),
                              int(cfg["total_env_steps"]), np.asarray([e["env_steps"] for e in evals], float),
                              np.asarray([e["return"] for e in evals], float), bool(summary.get("finished")), run))
    return runs


def _mean_std(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def summarize(runs: list[RunResult], reference: str = "rswa", resamples: int = 10_000) -> dict:
    """Per (env, algo, weighting): final and AUC mean and std over seeds (finished runs only); per
    (env, algo): reference weighting minus each other weighting, with 95% bootstrap intervals."""
    groups: dict[tuple[str, str, str], list[RunResult]] = defaultdict(list)
    unfinished = []
    for r in runs:
        if r.finished and len(r.steps):
            groups[(r.env, r.algo, r.weighting)].append(r)
        else:
            unfinished.append(str(r.path))
    order = {w: i for i, w in enumerate(("none", reference, "rswa", "rswu", "averaged", "bootstrapped"))}
    cells = []
    for (env, algo, weighting), members in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1],
                                                                                  order.get(kv[0][2], 99))):
        members.sort(key=lambda r: r.seed)
        final_mean, final_std = _mean_std([r.final for r in members])
        auc_mean, auc_std = _mean_std([r.auc for r in members])
        cells.append({"env": env, "algo": algo, "weighting": weighting, "label": label(algo, weighting),
                      "seeds": [r.seed for r in members], "env_steps": members[0].total_env_steps,
                      "final": [r.final for r in members], "auc": [r.auc for r in members],
                      "final_mean": final_mean, "final_std": final_std, "auc_mean": auc_mean, "auc_std": auc_std})
    comparisons = []
    by_key = {(c["env"], c["algo"], c["weighting"]): c for c in cells}
    for (env, algo, weighting), ref in by_key.items():
        if weighting != reference:
            continue
        for (e2, a2, w2), other in by_key.items():
            if (e2, a2) != (env, algo) or w2 == reference:
                continue
            row = {"env": env, "algo": algo, "reference": ref["label"], "baseline": other["label"],
                   "seeds": [len(ref["seeds"]), len(other["seeds"])]}
            for metric in ("final", "auc"):
                diff, lo, hi = bootstrap_diff_ci(ref[metric], other[metric], resamples)
                row[metric] = {"diff": diff, "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0)}
            comparisons.append(row)
    return {"cells": cells, "comparisons": comparisons, "unfinished": unfinished, "reference": reference}


def _fmt(x: float) -> str:
    return f"{x:.1f}" if math.isfinite(x) else "-"


def markdown(results: dict, title: str, protocol: str) -> str:
    lines = [f"# {title}", "", protocol, ""]
    envs = sorted({c["env"] for c in results["cells"]})
    for env in envs:
        rows = [c for c in results["cells"] if c["env"] == env]
        lines += [f"## {env}", "", "| method | final return | area under curve | seeds |", "|---|---:|---:|---|"]
        for c in rows:
            lines.append(f"| {c['label']} | {_fmt(c['final_mean'])} ± {_fmt(c['final_std'])} | "
                         f"{_fmt(c['auc_mean'])} ± {_fmt(c['auc_std'])} | {', '.join(map(str, c['seeds']))} |")
        lines.append("")
    if results["comparisons"]:
        lines += ["## Pairwise: difference of means with a 95% bootstrap interval", "",
                  "Positive: the reference weighting did better. * marks an interval that excludes 0.", "",
                  "| env | pair | Δ final return [95% CI] | Δ area under curve [95% CI] |", "|---|---|---:|---:|"]
        for row in results["comparisons"]:
            cols = []
            for metric in ("final", "auc"):
                m = row[metric]
                cols.append(f"{m['diff']:+.1f} [{m['ci95'][0]:+.1f}, {m['ci95'][1]:+.1f}]"
                            + (" *" if m["excludes_zero"] else ""))
            lines.append(f"| {row['env']} | {row['reference']} − {row['baseline']} | {cols[0]} | {cols[1]} |")
        lines.append("")
    if results["unfinished"]:
        lines += [f"Left out, not finished: {len(results['unfinished'])} runs.", ""]
    return "\n".join(lines)


PROTOCOL = ("Evaluation protocol: every `eval_every` env steps and at the end of the run, the deterministic "
            "policy (no exploration noise; SAC and PPO use the mean action) runs `eval_episodes` episodes "
            "on a separate env seeded `seed + 10000 + i`; the mean return is one evaluation. *Final return* is "
            "the last evaluation; *area under curve* is the trapezoidal mean of all evaluations over env "
            "steps. Mean ± standard deviation (ddof 1) over seeds. Intervals: percentile bootstrap over "
            "seeds, 10,000 resamples; with 3 seeds per method they are coarse.")


def write_report(exp_dir: Path, out_dir: Path | None = None, figure: bool = True) -> dict:
    """Writes results.md, results.json and curves.png/.svg into out_dir (default EXPERIMENT_DIR/report)."""
    exp_dir = Path(exp_dir)
    out_dir = Path(out_dir) if out_dir else exp_dir / "report"
    spec = {}
    if (exp_dir / "experiment.yaml").exists():
        spec = yaml.safe_load((exp_dir / "experiment.yaml").read_text()) or {}
    runs = load_runs(exp_dir)
    if not runs:
        raise ValueError(f"{exp_dir}: no run directories (config.yaml) under it")
    results = summarize(runs, spec.get("reference", "rswa"))
    if not results["cells"]:
        raise ValueError(f"{exp_dir}: no finished run with evaluations yet")
    out_dir.mkdir(parents=True, exist_ok=True)
    title = f"Experiment {spec.get('name', exp_dir.name)}"
    text = markdown(results, title, PROTOCOL)
    written = []
    if figure:
        from rswa_tools import plot

        fig, _ = plot.make_figure([r.path for r in runs if r.finished and len(r.steps)])
        written = plot.save(fig, str(out_dir / "curves.png"))
        text += "\n![learning curves](curves.png)\n"
    (out_dir / "results.md").write_text(text)
    (out_dir / "results.json").write_text(json.dumps(results, indent=2))
    results["written"] = [str(out_dir / "results.md"), str(out_dir / "results.json"), *written]
    return results
