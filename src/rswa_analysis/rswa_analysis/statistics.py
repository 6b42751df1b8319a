"""The report's statistics, rliable's (Agarwal et al., 2021): the interquartile mean with stratified
bootstrap intervals, the probability of improvement, and the verdicts drawn from them."""

from __future__ import annotations

import functools
import itertools
import math
from collections import defaultdict

import numpy as np

from rswa_core.run.run_dir import STOP_AT_RETURN_MET
from .records import LAST_TRAINING_EPISODES, RunResult, machines_of


RESAMPLES = 2000  # bootstrap resamples per interval (rliable's default, 50,000, takes minutes per report)
LEVEL = 0.95


# --- rliable's estimates, on one task: scores are [runs, 1] ---
def _interval(scores, func, resamples: int, seed: int) -> tuple[float, float, float]:
    """rliable's point estimate and percentile interval of func over scores (an array, or a pair
    of arrays resampled independently)."""
    import warnings

    from rliable import library as rly

    # rliable draws its resampling indices from numpy's global generator, whatever random_state says
    global_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch's notice that rliable's RandomState argument will change
            warnings.simplefilter("ignore", FutureWarning)
            point, interval = rly.get_interval_estimates({"x": scores}, func, reps=resamples,
                                                         confidence_interval_size=LEVEL,
                                                         random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(global_state)
    lo, hi = np.ravel(interval["x"])
    return float(np.ravel(point["x"])[0]), float(lo), float(hi)


def iqm_interval(scores, resamples: int = RESAMPLES, seed: int = 0) -> tuple[float, float, float]:
    """The interquartile mean of the scores and its stratified bootstrap interval."""
    from rliable import metrics

    return _interval(np.asarray(scores, float).reshape(-1, 1), lambda s: np.array([metrics.aggregate_iqm(s)]),
                     resamples, seed)


def improvement_interval(x, y, resamples: int = RESAMPLES, seed: int = 0) -> tuple[float, float, float]:
    """P(X > Y) for a random run of each (ties count half), and its bootstrap interval, the runs of
    each resampled independently."""
    from rliable import metrics

    pair = (np.asarray(x, float).reshape(-1, 1), np.asarray(y, float).reshape(-1, 1))
    return _interval(pair, metrics.probability_of_improvement, resamples, seed)


@functools.cache
def smallest_callable_p(n: int, m: int, resamples: int = RESAMPLES) -> list[float] | None:
    """The least P(X > Y) that n seeds against m could show with its interval above 0.5, as
    improvement_interval computes it: over every order of n + m distinct returns, the smallest P
    whose interval clears 0.5, with that interval ([P, lo, hi]). None where no order clears it."""
    orders = []
    for ranks in itertools.combinations(range(n + m), n):  # the reference's seeds' ranks among all
        x = np.asarray(ranks, float)
        y = np.setdiff1d(np.arange(n + m), ranks).astype(float)
        orders.append((float(np.mean(x[:, None] > y[None, :])), x, y))
    for p, x, y in sorted((o for o in orders if o[0] > 0.5), key=lambda o: o[0]):
        point, lo, hi = improvement_interval(x, y, resamples)
        if lo > 0.5:
            return [point, lo, hi]
    return None


def mean_std(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def _time_to(members: list[RunResult], threshold: float) -> dict:
    """Env steps and training CPU seconds to the first evaluation >= threshold, per seed (None: never).
    CPU seconds, not wall: a cell paused or beside other work keeps its CPU seconds."""
    steps, cpus = [], []
    for r in members:
        i = r.first_reaching(threshold)
        steps.append(None if i is None else int(r.steps[i]))
        cpus.append(None if i is None or i >= len(r.eval_cpu_s) else r.eval_cpu_s[i])
    reached = [s for s in steps if s is not None]
    return {"threshold": threshold, "reached": len(reached), "seeds": len(members), "env_steps": steps,
            "cpu_s": cpus, "median_env_steps": _censored_median(steps),
            "median_cpu_s": _censored_median(cpus) if all(c is not None for s, c in zip(steps, cpus) if s) else None}


def _censored_median(values: list) -> float | None:
    """The median where a seed that never reached counts as later than every one that did; None
    when half or more never reached (the median is then not known)."""
    ranked = sorted(math.inf if v is None else v for v in values)
    median = float(np.median(ranked)) if ranked else math.inf
    return None if math.isinf(median) else median


def _sooner_scores(steps: list, budget: float) -> list[float]:
    """Steps to the threshold as scores where higher is better: a seed that never reached ranks
    below every seed that did (and ties with the others that never did)."""
    return [-(budget * 10.0) if s is None else -float(s) for s in steps]


def summarize(runs: list[RunResult], reference: str = "rswa", thresholds: dict[str, float] | None = None,
              resamples: int = RESAMPLES) -> dict:
    """Per (env, label): final return and AUC, mean ± std and IQM with its interval over seeds, and
    the time to each env's threshold (finished runs only); per env: the reference method against
    each other one, as probabilities of improvement with intervals."""
    thresholds = thresholds or {}
    groups: dict[tuple[str, str], list[RunResult]] = defaultdict(list)
    unfinished = []
    for r in runs:
        if r.reported:
            groups[(r.env, r.label)].append(r)
        else:
            unfinished.append(str(r.path))
    cells = []
    for (env, text), members in sorted(groups.items()):
        members.sort(key=lambda r: r.seed)
        cell = {"env": env, "label": text, "algo": members[0].algo, "weighting": members[0].weighting,
                "seeds": [r.seed for r in members], "env_steps": members[0].total_env_steps,
                STOP_AT_RETURN_MET: sum(bool(r.stop_at_return_met) for r in members)}
        for metric in ("final", "auc"):
            values = [getattr(r, metric) for r in members]
            mean, std = mean_std(values)
            iqm, lo, hi = iqm_interval(values, resamples)
            cell.update({metric: values, f"{metric}_mean": mean, f"{metric}_std": std, f"{metric}_iqm": iqm,
                         f"{metric}_iqm_ci95": [lo, hi]})
        if env in thresholds:
            cell["time_to_threshold"] = _time_to(members, thresholds[env])
        diagnostics = [r.critics for r in members if r.critics is not None]
        if diagnostics:
            cell["critics"] = {key: float(np.mean([d[key] for d in diagnostics]))
                               for key in ("td_error_spread", "same_worst_critic", "weight_of_worst_critic")}
            cell["critics"].update(k=diagnostics[0]["k"], seeds=len(diagnostics))
        updates = [r.updates for r in members if r.updates is not None]
        if updates:
            cell["updates"] = {key: float(np.mean([d[key] for d in updates]))
                               for key in ("grad_clip_rate", "value_diversity")}
            cell["updates"]["seeds"] = len(updates)
        if all(r.cpu_s for r in members):
            cell["cost"] = {"cpu_s_per_1m_env_steps": float(np.mean([r.cpu_s / r.env_steps * 1e6 for r in members])),
                            "updates_per_cpu_s": float(np.mean([r.update_step / r.cpu_s for r in members]))}
        if all(r.training_returns for r in members):
            cell["training_return"] = [float(np.mean(r.training_returns[-LAST_TRAINING_EPISODES:])) for r in members]
        if all(r.value_estimates[-1] is not None for r in members):
            cell["final_value"] = {"estimate": [r.value_estimates[-1] for r in members],
                                   "discounted_return": [r.discounted_returns[-1] for r in members]}
        cells.append(cell)
    planned = defaultdict(int)  # (env, label) -> its runs, finished or not
    for r in runs:
        planned[(r.env, r.label)] += 1
    comparisons = []
    for env in sorted({c["env"] for c in cells}):
        in_env = [c for c in cells if c["env"] == env]
        ref = reference_cell(in_env, reference)
        if ref is None:
            continue
        for other in in_env:
            if other is ref:
                continue
            row = {"env": env, "reference": ref["label"], "baseline": other["label"],
                   "seeds": [len(ref["seeds"]), len(other["seeds"])],
                   "planned": [planned[(env, ref["label"])], planned[(env, other["label"])]]}
            row["complete"] = row["seeds"] == row["planned"]
            for metric in ("final", "auc"):
                p, lo, hi = improvement_interval(ref[metric], other[metric], resamples)
                row[metric] = {"p_improvement": p, "ci95": [lo, hi], "excludes_half": bool(lo > 0.5 or hi < 0.5)}
            if "time_to_threshold" in ref:
                budget = max(ref["env_steps"], other["env_steps"])
                p, lo, hi = improvement_interval(_sooner_scores(ref["time_to_threshold"]["env_steps"], budget),
                                                 _sooner_scores(other["time_to_threshold"]["env_steps"], budget),
                                                 resamples)
                row["sooner"] = {"p_improvement": p, "ci95": [lo, hi], "excludes_half": bool(lo > 0.5 or hi < 0.5)}
            row["smallest_callable_p"] = smallest_callable_p(*row["planned"], resamples)
            comparisons.append(row)
    return {"cells": cells, "comparisons": comparisons, "unfinished": unfinished,
            "not_started": sum(not r.started for r in runs), "machines": machines_of(runs), "reference": reference,
            "resamples": resamples, "thresholds": thresholds, "verdicts": verdicts(runs, cells, comparisons, reference)}


def verdicts(runs: list[RunResult], cells: list[dict], comparisons: list[dict], reference: str) -> list[dict]:
    """Per env and method, whether the reference beats it: supported where the interval of
    P(final higher) or of P(AUC higher) lies above 0.5 once every seed of both has finished; not
    supported where neither does; not yet measured while a seed of either is still to finish. In a
    grid of one run per (env, weighting, seed) the methods are the weightings; in a sweep (`vary`)
    they are its cells, the reference its base, and any run of the env unfinished leaves every row
    not yet measured (a cell's seeds count its own unfinished runs)."""
    rows = []
    for env in sorted({r.env for r in runs}):
        in_env = [r for r in runs if r.env == env]
        seeds = [(r.weighting, r.seed) for r in in_env]
        if len(seeds) == len(set(seeds)):
            rows += _grid_verdicts(env, in_env, cells, comparisons, reference)
        else:
            rows += _sweep_verdicts(env, in_env, cells, comparisons, reference)
    return rows


def _grid_verdicts(env: str, in_env: list[RunResult], cells: list[dict], comparisons: list[dict],
                   reference: str) -> list[dict]:
    weightings = {r.weighting for r in in_env}
    if reference not in weightings:  # a label (the spec's reference): its weighting is the reference
        named = [r.weighting for r in in_env if r.label == reference]
        if not named:
            return []
        reference = named[0]
    rows = []
    for method in sorted(weightings - {reference}):
        row = {"env": env, "reference": reference, "baseline": method}
        for side, weighting in (("reference", reference), ("baseline", method)):
            group = [r for r in in_env if r.weighting == weighting]
            row[f"{side}_seeds"] = {"finished": sum(r.reported for r in group), "all": len(group)}
            found = [c for c in cells if c["env"] == env and c["weighting"] == weighting]
            if found:
                row[f"{side}_cell"] = _verdict_cell(found[0])
        rows.append(_decide(row, comparisons))
    return rows


def _sweep_verdicts(env: str, in_env: list[RunResult], cells: list[dict], comparisons: list[dict],
                    reference: str) -> list[dict]:
    env_cells = [c for c in cells if c["env"] == env]
    base = reference_cell(env_cells, reference)
    if base is None:
        return []
    def pending(c: dict) -> int:  # the cell's planned runs not finished yet
        return sum(not r.reported for r in in_env if r.label == c["label"])

    unfinished = sum(not r.reported for r in in_env)  # a verdict waits for the env's every run
    rows = []
    for cell in env_cells:
        if cell is base:
            continue
        row = {"env": env, "reference": base["label"], "baseline": cell["label"],
               "pending_runs": unfinished,
               "reference_cell": _verdict_cell(base), "baseline_cell": _verdict_cell(cell)}
        for side, c in (("reference", base), ("baseline", cell)):
            row[f"{side}_seeds"] = {"finished": len(c["seeds"]), "all": len(c["seeds"]) + pending(c)}
        rows.append(_decide(row, comparisons))
    return rows


def _verdict_cell(cell: dict) -> dict:
    return {k: cell.get(k) for k in ("label", "final_iqm", "final_iqm_ci95", "auc_iqm", "auc_iqm_ci95", "cost",
                                     "updates")}


def clip_rates_differ(reference: dict | None, baseline: dict | None) -> bool:
    """Whether the two cells' gradient-norm clips cut their steps at rates more than 2x apart, where
    either cuts more than 5% of them: then the clip, not only the method, tells the arms apart."""
    rates = [((c or {}).get("updates") or {}).get("grad_clip_rate") for c in (reference, baseline)]
    if None in rates or max(rates) <= 0.05:
        return False
    return max(rates) > 2 * min(rates)


def _decide(row: dict, comparisons: list[dict]) -> dict:
    labels = (row.get("reference_cell", {}).get("label"), row.get("baseline_cell", {}).get("label"))
    match = [c for c in comparisons if c["env"] == row["env"] and (c["reference"], c["baseline"]) == labels]
    if match:
        row.update({m: match[0][m] for m in ("final", "auc", "smallest_callable_p") if m in match[0]})
    complete = not row.get("pending_runs") and all(row[f"{side}_seeds"]["finished"] == row[f"{side}_seeds"]["all"]
                                                   for side in ("reference", "baseline"))
    if not (complete and match):
        row["verdict"] = "not yet measured"
    elif any(row[m]["ci95"][0] > 0.5 for m in ("final", "auc")):
        row["verdict"] = "supported"
    elif any(row[m]["ci95"][1] < 0.5 for m in ("final", "auc")):
        row["verdict"] = "not supported: the baseline is better"
    else:
        row["verdict"] = "not supported"
    return row


def published_tables(spec: dict) -> list[dict]:
    """A spec's `published:`, one table or a list of them."""
    value = spec.get("published") or []
    return value if isinstance(value, list) else [value]


def parity(cells: list[dict], tables: list[dict]) -> list[dict]:
    """A method held to published tables ({source, method, scores: {env: [mean, std]}, metric}):
    the metric each table gives, mean over seeds, against the published mean ± std (within, above
    or below). metric "training" (the default): each seed's last LAST_TRAINING_EPISODES training
    episodes, beside the final evaluation; "evaluation": the final evaluation, as learning curves of
    deterministic evaluations give it (std with ddof 1 both)."""
    return [row for published in tables for row in _parity_rows(cells, published)]


def _parity_rows(cells: list[dict], published: dict) -> list[dict]:
    rows = []
    metric = published.get("metric", "training")
    for env, (mean, std) in published["scores"].items():
        found = [c for c in cells if c["env"] == env and c["weighting"] == published["method"]]
        row = {"env": env, "method": published["method"], "published": [mean, std], "source": published["source"],
               "metric": metric}
        if found and (metric == "evaluation" or "training_return" in found[0]):
            c = found[0]
            training = mean_std(c["training_return"]) if "training_return" in c else None
            ours = training[0] if metric == "training" else c["final_mean"]
            row.update({"seeds": len(c["seeds"]), "training_return": training,
                        "final": [c["final_mean"], c["final_std"]],
                        "versus": "within" if abs(ours - mean) <= std else "above" if ours > mean else "below"})
        rows.append(row)
    return rows


def reference_cell(cells: list[dict], reference: str) -> dict | None:
    """The cell whose label is `reference`, else, of those with the weighting `reference`, the one
    with the shortest label (the base of a sweep)."""
    for c in cells:
        if c["label"] == reference:
            return c
    candidates = [c for c in cells if c["weighting"] == reference]
    return min(candidates, key=lambda c: (len(c["label"]), c["label"])) if candidates else None


def spec_thresholds(spec: dict, envs) -> dict[str, float]:
    """The spec's `threshold:`, a number for every env or a mapping env -> number."""
    value = spec.get("threshold")
    if value is None:
        return {}
    if isinstance(value, dict):
        return {env: float(value[env]) for env in envs if env in value}
    return {env: float(value) for env in envs}
