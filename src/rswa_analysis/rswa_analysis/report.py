"""`rswa report EXPERIMENT_DIR`: an experiment's results as Markdown tables, a JSON file with the same
numbers and every seed's value, and learning curves (PNG and SVG).

Numbers come from each run directory's evaluations.jsonl only: every E env steps, the deterministic
policy's return averaged over the configured evaluation episodes. The report keeps its finished
runs as it read them (runs.json, kilobytes a run): with --recorded, a later report over another
experiment directory (a grid continued elsewhere, its earlier run directories gone) reports them
again, and `rswa experiment --recorded` does not run them again. The statistics are rliable's
(Agarwal et al., 2021): the interquartile mean (IQM) with stratified bootstrap intervals, and the
probability of improvement of the reference method over each other one.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from rswa_core import seeds
from rswa_core.config import TrainConfig, from_dict, to_dict
from rswa_core.run_dir import (CONFIG, EPISODES, EVALUATIONS, EXPERIMENT_SPEC, REPORT, REPORT_JSON, REPORT_MD,
                               REPORT_RUNS, STATS, read_config, read_jsonl, read_summary)
from .labels import run_labels

RESAMPLES = 2000  # bootstrap resamples per interval (rliable's default, 50,000, takes minutes per report)
LEVEL = 0.95
LAST_TRAINING_EPISODES = 100  # the window of a run's training return (openrlbenchmark's default window)


@dataclass
class RunResult:
    env: str
    algo: str
    weighting: str
    seed: int
    label: str  # what the run is within its experiment (labels.run_labels)
    total_env_steps: int
    steps: np.ndarray  # evaluation points
    returns: np.ndarray
    wall_s: list  # training wall seconds at each evaluation (None where the run directory predates them)
    value_estimates: list  # the learner's value of the evaluation episodes' first states (None: not recorded)
    discounted_returns: list  # what those episodes then got, discounted
    finished: bool
    stopped_at_target: dict | None
    path: Path
    critics: dict | None = None  # critic_diagnostics of its stats.jsonl (None: no per-critic records)
    updates: dict | None = None  # update_diagnostics of its stats.jsonl (None: not recorded)
    cpu_s: float | None = None  # training CPU seconds over all its processes (None: predates the record)
    update_step: int = 0
    env_steps: int = 0
    training_returns: tuple = ()  # the returns of its training episodes, in the order they ended
    config: dict = field(default_factory=dict)  # its whole TrainConfig, as to_dict gives it
    recorded_in: Path | None = None  # a report's REPORT_RUNS it was read from (path: its run directory then)
    started: bool = True  # False: a cell its spec plans that has no run directory or record yet
    machines: list = field(default_factory=list)  # summary.json's: every machine that trained it (CPU, vector flags)
    eval_cpu_s: list = field(default_factory=list)  # training CPU seconds at each evaluation (None: not recorded)

    @property
    def reported(self) -> bool:
        return self.finished and len(self.steps) > 0

    @property
    def final(self) -> float:
        """The return of the last evaluation, that of the final policy."""
        return float(self.returns[-1])

    @property
    def auc(self) -> float:
        """Over the budget: a run that stopped at its target counts as holding its last return to the end."""
        return area_under_curve(self.steps, self.returns, horizon=self.total_env_steps)

    def first_reaching(self, threshold: float) -> int | None:
        """Index of the first evaluation whose return is >= threshold, or None."""
        hits = np.flatnonzero(self.returns >= threshold)
        return int(hits[0]) if len(hits) else None


def area_under_curve(steps, returns, horizon: float | None = None) -> float:
    """Trapezoidal area under the evaluation curve divided by its span: the mean return over
    training, in return units (a single evaluation is its own mean). horizon: the curve runs on to
    it at its last return (a run that stopped because it had solved), so that every run of a budget
    is averaged over the same span."""
    steps, returns = np.asarray(steps, float), np.asarray(returns, float)
    if horizon is not None and len(steps) and horizon > steps[-1]:
        steps, returns = np.append(steps, horizon), np.append(returns, returns[-1])
    if len(steps) == 1:
        return float(returns[0])
    return float(np.sum((returns[1:] + returns[:-1]) / 2 * np.diff(steps)) / (steps[-1] - steps[0]))


def identity(cfg: dict) -> tuple:
    """RunResult's first fields from a run's config: env, algo, weighting, seed, label (set later by
    label_runs) and budget."""
    return cfg["env"], cfg["algo"], cfg["ensemble"]["weighting"], int(cfg["seed"]), "", int(cfg["total_env_steps"])


def load_runs(exp_dir: Path) -> list[RunResult]:
    """Every run directory under exp_dir (one holding config.yaml), with its evaluations."""
    runs = []
    for run in sorted(config.parent for config in Path(exp_dir).rglob(CONFIG)):
        cfg = to_dict(read_config(run))
        evals = read_jsonl(run / EVALUATIONS)
        summary = read_summary(run, missing={})
        runs.append(RunResult(*identity(cfg),
                              np.asarray([e["env_steps"] for e in evals], float),
                              np.asarray([e["return"] for e in evals], float), [e.get("wall_s") for e in evals],
                              [e.get("value_estimate") for e in evals], [e.get("discounted_return") for e in evals],
                              bool(summary.get("finished")), summary.get("stopped_at_target"), run,
                              *_diagnostics(read_jsonl(run / STATS)), summary.get("cpu_s"),
                              int(summary.get("update_step", 0)), int(summary.get("env_steps", 0)),
                              tuple(e["return"] for e in read_jsonl(run / EPISODES)), cfg,
                              machines=summary.get("machines", []), eval_cpu_s=[e.get("cpu_s") for e in evals]))
    label_runs(runs)
    return runs


def label_runs(runs: list[RunResult]) -> None:
    """Labels among the runs reported (finished, with evaluations), as `rswa plot` labels the same
    runs. A run not reported yet takes the label of the reported runs it would share a label with
    among all runs (its cell's), where there are such."""
    reported = [r for r in runs if r.reported]
    for r, text in zip(reported, run_labels([r.config for r in reported])):
        r.label = text
    among_all = dict(zip(map(id, runs), run_labels([r.config for r in runs])))
    cell_of = {(r.env, among_all[id(r)]): r.label for r in reported}
    for r in runs:
        if not r.reported:  # a cell none of whose runs is reported yet: its label among all runs
            r.label = cell_of.get((r.env, among_all[id(r)]), among_all[id(r)])


def config_key(config: dict) -> str:
    """Two runs with the same key are the same run (deterministic on one machine). The key holds what
    departs from TrainConfig's defaults, so that a field added later, at a default that keeps the old
    behaviour, leaves the keys of recorded runs as they were."""
    return json.dumps(departures(config, _default_config()), sort_keys=True)


@functools.cache
def _default_config() -> dict:
    return to_dict(TrainConfig())


def departures(config: dict, defaults: dict) -> dict:
    """The nested entries of config that are not defaults' own."""
    out = {}
    for key, value in config.items():
        if isinstance(value, dict) and isinstance(defaults.get(key), dict):
            nested = departures(value, defaults[key])
            if nested:
                out[key] = nested
        elif key not in defaults or defaults[key] != value:
            out[key] = value
    return out


# --- a report's runs, kept beside it (REPORT_RUNS) ---
def run_record(r: RunResult, exp_dir: Path | None = None) -> dict:
    """What the report reads of a finished run: its evaluations, its summary's counters, its critics'
    and updates' diagnostics and the training episodes' window (not the episodes, stats or
    checkpoint). Its source: the run directory within its experiment directory."""
    return {"config": r.config, "source": str(source_within(r.path, exp_dir)), "finished": True,
            "stopped_at_target": r.stopped_at_target, "cpu_s": r.cpu_s, "update_step": r.update_step,
            "env_steps": r.env_steps, "critics": r.critics, "updates": r.updates,
            "evaluations": {"env_steps": r.steps.tolist(), "return": r.returns.tolist(), "wall_s": r.wall_s,
                            "cpu_s": r.eval_cpu_s,
                            "value_estimate": r.value_estimates, "discounted_return": r.discounted_returns},
            "last_training_returns": list(r.training_returns[-LAST_TRAINING_EPISODES:]), "machines": r.machines}


def from_record(d: dict, where: Path) -> RunResult:
    """A record as today's config reads it: a field added since takes its default, as a run
    directory's config.yaml does (read_config)."""
    cfg, e = to_dict(from_dict(TrainConfig, d["config"])), d["evaluations"]
    return RunResult(*identity(cfg),
                     np.asarray(e["env_steps"], float), np.asarray(e["return"], float),
                     e["wall_s"], e["value_estimate"], e["discounted_return"], True, d["stopped_at_target"],
                     Path(d["source"]), d["critics"], d.get("updates"), d["cpu_s"], int(d["update_step"]),
                     int(d["env_steps"]),
                     tuple(d["last_training_returns"]), cfg, where, machines=d.get("machines", []),
                     eval_cpu_s=e.get("cpu_s", [None] * len(e["env_steps"])))


def read_records(path: Path, spec: dict | None = None) -> list[RunResult]:
    """The runs kept in a report directory (or its REPORT_RUNS file); ValueError where it has none.
    spec: the experiment's, whose config and set the records must have been made with."""
    path = Path(path)
    path = path / REPORT_RUNS if path.is_dir() else path
    if not path.exists():
        raise ValueError(f"{path}: no report's runs there (rswa report writes them)")
    try:
        data = json.loads(path.read_text())
        made_with = data["experiment"]
        records = [from_record(d, path) for d in data["runs"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: not a report's runs ({type(e).__name__}: {e})") from None
    if spec is not None and any(made_with.get(k) != spec.get(k) for k in ("config", "set")):
        raise ValueError(f"{path}: its runs were made with other settings (config/set) than this experiment's")
    if not records:
        raise ValueError(f"{path}: no report's runs there (rswa report writes them)")
    return records


def write_records(path: Path, runs: list[RunResult], spec: dict, exp_dir: Path | None = None) -> None:
    """runs: the reported ones; exp_dir: the experiment directory their sources are within."""
    kept = sorted(runs, key=lambda r: (r.env, r.label, r.seed))
    path.write_text(json.dumps({"experiment": {k: spec.get(k) for k in ("name", "config", "set")},
                                "runs": [run_record(r, exp_dir) for r in kept]}, indent=1) + "\n")


def source_within(path: Path, exp_dir: Path | None) -> Path:
    """A run directory relative to its experiment directory: a cell's path (ENV/ALGO-WEIGHTING/.../seedN).
    An absolute path that another machine's experiment directory held (a record of an older report)
    keeps what follows that directory's name, the experiment's."""
    path = Path(path)
    if exp_dir is not None and path.is_relative_to(exp_dir):
        return path.relative_to(exp_dir)
    if path.is_absolute() and exp_dir is not None and exp_dir.name in path.parts:
        parts = path.parts
        return Path(*parts[len(parts) - parts[::-1].index(exp_dir.name):])
    return path


def not_started(path: Path, cfg: dict) -> RunResult:
    """A planned run with neither a run directory nor a record: counted, as not finished."""
    return RunResult(*identity(cfg),
                     np.zeros(0), np.zeros(0), [], [], [], False, None, path,
                     config=cfg, started=False)


def with_planned(runs: list[RunResult], planned: dict[Path, dict]) -> list[RunResult]:
    """runs, and a not-started run for each planned config (run directory -> config) none of them is."""
    present = {config_key(r.config) for r in runs}
    out = runs + [not_started(path, cfg) for path, cfg in planned.items() if config_key(cfg) not in present]
    label_runs(out)
    return out


def with_records(runs: list[RunResult], records: list[RunResult]) -> list[RunResult]:
    """runs, and the records of runs they do not hold finished (a run directory outranks its record;
    an unfinished run directory of a recorded run is not work left)."""
    finished = {config_key(r.config) for r in runs if r.reported}
    records = [r for r in records if config_key(r.config) not in finished]
    recorded = {config_key(r.config) for r in records}
    out = [r for r in runs if r.reported or config_key(r.config) not in recorded] + records
    label_runs(out)
    return out


def _diagnostics(records: list[dict]) -> tuple[dict | None, dict | None]:
    return critic_diagnostics(records), update_diagnostics(records)


def update_diagnostics(records: list[dict], from_fraction: float = 0.5) -> dict | None:
    """What PPO's updates did over the later part of training, mean over the stats records (each
    the newest rollout's): the share of minibatch steps whose gradient-norm clip cut the step, and
    how far apart the K value nets' values are (value_diversity). None where no record has them."""
    rows = [r for r in records if math.isfinite(r.get("grad_clip_rate", math.nan))]
    rows = rows[int(len(rows) * from_fraction):]
    if not rows:
        return None
    return {"records": len(rows), **{key: float(np.mean([r[key] for r in rows]))
                                     for key in ("grad_clip_rate", "value_diversity")}}


def critic_diagnostics(records: list[dict], from_fraction: float = 0.5) -> dict | None:
    """What the K critics' |TD errors| and weights did over the later part of training (records
    from `from_fraction` of the run on): how far apart the critics' errors are (their std over mean,
    per record), how often the critic with the largest error is the same one as at the record
    before (1/K by chance), and the weight that critic got. None without an ensemble's records."""
    rows = [r for r in records if len(r.get("critic_td_errors", ())) > 1]
    rows = rows[int(len(rows) * from_fraction):]
    if len(rows) < 2:
        return None
    errors = np.asarray([r["critic_td_errors"] for r in rows], float)  # [records, K]
    weights = np.asarray([r["critic_weights"] for r in rows], float)
    worst = errors.argmax(1)
    return {"records": len(rows), "k": errors.shape[1],
            "td_error_spread": float(np.mean(errors.std(1) / np.maximum(errors.mean(1), 1e-12))),
            "same_worst_critic": float(np.mean(worst[1:] == worst[:-1])),
            "weight_of_worst_critic": float(np.mean(weights[np.arange(len(rows)), worst]))}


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


def _mean_std(values: list[float]) -> tuple[float, float]:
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
                "stopped_at_target": sum(bool(r.stopped_at_target) for r in members)}
        for metric in ("final", "auc"):
            values = [getattr(r, metric) for r in members]
            mean, std = _mean_std(values)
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
            training = _mean_std(c["training_return"]) if "training_return" in c else None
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


def _fmt(x: float | None, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if x is not None and math.isfinite(x) else "-"


def _steps(x) -> str:
    return "never" if x is None else f"{x / 1000:g}k" if x >= 1000 else str(int(x))


def _seconds(x) -> str:
    return "never" if x is None else f"{x:.0f}"


def _probability(m: dict, complete: bool = True) -> str:
    """P [interval], starred where the interval excludes 0.5 and every planned seed of both finished."""
    star = " *" if m["excludes_half"] and complete else ""
    return f"{m['p_improvement']:.2f} [{m['ci95'][0]:.2f}, {m['ci95'][1]:.2f}]{star}"


def _table(intro: str, header: list[str], aligns: str, rows: list[list[str]]) -> list[str]:
    """A paragraph and a markdown table under it; aligns has one l or r per column."""
    rule = "|" + "|".join("---:" if a == "r" else "---" for a in aligns) + "|"
    return ["", intro, "", "| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(r) + " |" for r in rows]


def _time_to_threshold_row(c: dict) -> list[str]:
    t = c["time_to_threshold"]
    median = _steps(t["median_env_steps"]) if t["median_env_steps"] is not None else "-"
    cpus = ", ".join("never" if s is None else "-" if c is None else _seconds(c)  # -: reached, CPU s not recorded
                     for s, c in zip(t["env_steps"], t["cpu_s"]))
    return [c["label"], f"{t['reached']}/{t['seeds']}", median, ", ".join(map(_steps, t["env_steps"])),
            _fmt(t["median_cpu_s"], 0), cpus]


def _value_meanings(cells: list[dict]) -> str:
    """What each algorithm's value estimate is (its learner says), for the algorithms in these cells."""
    from rswa_core.factory import LEARNERS

    algos = sorted({c["algo"] for c in cells})
    if len(algos) == 1:
        return LEARNERS[algos[0]].value_meaning
    return "; ".join(f"{a.upper()}: {LEARNERS[a].value_meaning}" for a in algos)


def _value_row(c: dict) -> list[str]:
    v = c["final_value"]
    mean, std = _mean_std([e - d for e, d in zip(v["estimate"], v["discounted_return"])])
    return [c["label"], _fmt(float(np.mean(v["estimate"]))), _fmt(float(np.mean(v["discounted_return"]))),
            f"{_fmt(mean)} ± {_fmt(std)}"]



def _critics_row(c: dict) -> list[str]:
    d = c["critics"]
    return [c["label"], str(d["k"]), f"{d['td_error_spread']:.4f}", f"{d['same_worst_critic']:.2f}",
            f"{d['weight_of_worst_critic']:.3f}"]


def _updates_row(c: dict) -> list[str]:
    d = c["updates"]
    return [c["label"], str(d["seeds"]), f"{d['grad_clip_rate']:.3f}", f"{d['value_diversity']:.4f}"]


# The tables a cell gets when its runs have the data: (its key, the paragraph, header, alignment, row)
_PER_METHOD_TABLES = (
    ("time_to_threshold",
     lambda cells: f"Time to a return of {cells[0]['time_to_threshold']['threshold']:g} (the first evaluation at or "
                   "above it). A seed that never reached it counts as later than every seed that did; the median is "
                   "`-` when half or more never did. The time is the run's training CPU seconds over all its "
                   "processes, which a paused or shared machine does not inflate as it does wall seconds.",
     ["method", "reached", "env steps: median", "env steps, per seed", "CPU s: median", "CPU s, per seed"],
     "lrrlrl", _time_to_threshold_row),
    ("final_value",
     lambda cells: "Value estimates at the final evaluation: the learner's value of the evaluation episodes' first "
                   f"states ({_value_meanings(cells)}) against the discounted return those episodes then got. "
                   "Bias = estimate − return.",
     ["method", "value estimate", "discounted return", "bias: mean ± std"], "lrrr", _value_row),
    ("critics",
     lambda cells: "The critics over the second half of training, from `stats.jsonl` (a record every few seconds), "
                   "mean over seeds: how far apart the K critics' |TD errors| are (std / mean), how often the critic "
                   "with the largest error is the one that had it at the record before (1/K by chance), and the "
                   "weight that critic got (1/K with equal weights).",
     ["method", "K", "TD-error spread", "same largest-error critic", "its weight"], "lrrrr", _critics_row),
    ("updates",
     lambda cells: "PPO's updates over the second half of training, from `stats.jsonl`, mean over the seeds that "
                   "recorded them: the share of minibatch steps whose gradient-norm clip cut the step, and how far "
                   "apart the K value nets' values are on a rollout (their std over the nets / the mean |value|; 0 "
                   "for one net).",
     ["method", "seeds", "clip rate", "value diversity"], "lrrr", _updates_row),
)

def protocol_text(results: dict) -> str:
    """The protocol, with the seed counts and resamples of the data read."""
    counts = sorted({len(c["seeds"]) for c in results["cells"]})
    seed_counts = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"
    text = ("Evaluation protocol: every `eval_every` env steps and at the end of the run, the deterministic "
            "policy (no exploration noise; SAC and PPO use the mean action) runs `eval_episodes` episodes on a "
            f"separate env seeded `seed + {seeds.EVALUATION} + i`; the mean return is one evaluation. *Final* is the "
            "last evaluation; *AUC* (area under the curve) is the trapezoidal mean of all evaluations over env steps. "
            f"Each method has {seed_counts} seeds here. Mean ± standard deviation (ddof 1) over seeds; IQM is the "
            f"interquartile mean (with fewer than 4 seeds, the plain mean). Intervals are {LEVEL:.0%} "
            f"percentile intervals of rliable's stratified bootstrap over seeds, {results['resamples']:,} "
            "resamples: with this few seeds they are coarse, and an IQM interval cannot be wider than the "
            "seeds' own range.")
    stopped = sum(c["stopped_at_target"] for c in results["cells"])
    if stopped:
        text += (f" {stopped} runs stopped at their stop_at_return: their final return is the evaluation that met "
                 "it, and their AUC holds that return from there to the budget, so that every run is averaged over "
                 "the same span.")
    return text


def markdown(results: dict, title: str) -> str:
    lines = [f"# {title}", "", protocol_text(results), ""]
    for env in sorted({c["env"] for c in results["cells"]}):
        rows = [c for c in results["cells"] if c["env"] == env]
        lines += [f"## {env}", "", "| method | seeds | final: mean ± std | final: IQM [95% CI] | AUC: mean ± std | "
                                   "AUC: IQM [95% CI] |", "|---|---|---:|---:|---:|---:|"]
        for c in rows:
            lines.append(f"| {c['label']} | {', '.join(map(str, c['seeds']))} | {_fmt(c['final_mean'])} ± "
                         f"{_fmt(c['final_std'])} | {_fmt(c['final_iqm'])} [{_fmt(c['final_iqm_ci95'][0])}, "
                         f"{_fmt(c['final_iqm_ci95'][1])}] | {_fmt(c['auc_mean'])} ± {_fmt(c['auc_std'])} | "
                         f"{_fmt(c['auc_iqm'])} [{_fmt(c['auc_iqm_ci95'][0])}, {_fmt(c['auc_iqm_ci95'][1])}] |")
        for key, intro, header, aligns, row in _PER_METHOD_TABLES:
            chosen = [c for c in rows if key in c]
            if chosen:
                lines += _table(intro(chosen), header, aligns, [row(c) for c in chosen])
        lines.append("")
    if results["comparisons"]:
        timed = any("sooner" in row for row in results["comparisons"])
        lines += ["## The reference against each other method", "",
                  "P(higher) is the probability that a random seed of the reference beats a random seed of the "
                  "other (ties count half), with its 95% interval; 0.5 is no difference, and * marks an interval "
                  "that excludes 0.5, once every seed the spec plans for both has finished."
                  + (" P(sooner) is the probability that it reaches the threshold in fewer "
                                          "env steps." if timed else ""), "",
                  "| env | reference vs method | seeds | P(final higher) | P(AUC higher) |"
                  + (" P(sooner) |" if timed else ""),
                  "|---|---|---|---:|---:|" + ("---:|" if timed else "")]
        for row in results["comparisons"]:
            complete = row.get("complete", True)
            cols = [_probability(row["final"], complete), _probability(row["auc"], complete)]
            if timed:
                cols.append(_probability(row["sooner"], complete) if "sooner" in row else "-")
            lines.append(f"| {row['env']} | {row['reference']} vs {row['baseline']} | {row['seeds'][0]} vs "
                         f"{row['seeds'][1]} | " + " | ".join(cols) + " |")
        lines.append("")
    lines += _verdict_lines(results.get("verdicts", [])) + _parity_lines(results.get("parity", []))
    lines += _machine_lines(results.get("machines", []))
    if results["unfinished"]:
        count, waiting = len(results["unfinished"]), results.get("not_started", 0)
        lines += [f"Left out, not finished: {count} run{'s' * (count != 1)}"
                  + (f", {waiting} of them not started." if waiting else "."), ""]
    return "\n".join(lines)


def machine_text(machine: dict) -> str:
    return f"{machine['cpu']} ({', '.join(machine['vector_extensions']) or 'no AVX'}, {machine['cores']} cores)"


def machines_of(runs: list[RunResult]) -> list[dict]:
    """How many reported runs each machine trained (a resumed run counts for each of its machines);
    machine None: runs from before summary.json named its machines."""
    counts: dict[str | None, int] = defaultdict(int)
    for r in runs:
        if r.reported:
            for text in sorted({machine_text(m) for m in r.machines}) or [None]:
                counts[text] += 1
    order = sorted(counts, key=lambda text: (text is None, text or ""))
    return [{"machine": text, "runs": counts[text]} for text in order]


def _machine_lines(machines: list[dict]) -> list[str]:
    if not machines:
        return []
    parts = [f"{m['machine'] or 'not recorded (run before runs named their machine)'}: {m['runs']} "
             f"run{'s' * (m['runs'] != 1)}" for m in machines]
    return [f"Trained on (the CPU seconds above are these machines'): {'; '.join(parts)}.", ""]


def _iqm_text(cell: dict | None, metric: str) -> str:
    if not cell or cell.get(f"{metric}_iqm") is None:
        return "-"
    lo, hi = cell[f"{metric}_iqm_ci95"]
    return f"{_fmt(cell[f'{metric}_iqm'])} [{_fmt(lo)}, {_fmt(hi)}]"


def _cost_text(cell: dict | None, key: str, digits: int) -> str:
    cost = (cell or {}).get("cost")
    return _fmt(cost[key], digits) if cost else "-"


def _verdict_lines(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    table = []
    for v in rows:
        ref, base = v.get("reference_cell"), v.get("baseline_cell")
        seeds = (f"{v['reference_seeds']['finished']}/{v['reference_seeds']['all']} vs "
                 f"{v['baseline_seeds']['finished']}/{v['baseline_seeds']['all']}")
        complete = v["verdict"] != "not yet measured"
        callable_p = v.get("smallest_callable_p")
        table.append([v["env"], f"{v['reference']} vs {v['baseline']}", f"**{v['verdict']}**", seeds,
                      f"{_iqm_text(ref, 'final')} vs {_iqm_text(base, 'final')}",
                      f"{_iqm_text(ref, 'auc')} vs {_iqm_text(base, 'auc')}",
                      _probability(v["final"], complete) if "final" in v else "-",
                      _probability(v["auc"], complete) if "auc" in v else "-",
                      f"{callable_p[0]:.2f} [{callable_p[1]:.2f}, {callable_p[2]:.2f}]" if callable_p else "none",
                      _clip_text(ref, base),
                      *(f"{_cost_text(ref, key, digits)} vs {_cost_text(base, key, digits)}"
                        for key, digits in (("cpu_s_per_1m_env_steps", 0), ("updates_per_cpu_s", 1)))])
    return _table("## Verdict\n\nThe reference against each method, per env: *supported* where the 95% interval of "
                  "P(final higher) or of P(AUC higher) lies above 0.5, *not supported* where neither does, *not yet "
                  "measured* while a seed of either has not finished (seeds: finished/all). *Callable from* is the "
                  "least P(higher) that this many seeds could show with its interval above 0.5 (over every order "
                  "of their returns, the interval computed as here), so a smaller gain could not have been called. "
                  "The clip rate is the share of PPO's minibatch steps whose gradient-norm clip cut the step, over "
                  "the second half of training; *differ* marks rates more than 2x apart where either is above 5%. "
                  "The cost is CPU seconds of training (every thread, over every process of a run) per 1M env "
                  "steps, and updates per CPU second, mean over the finished seeds.",
                  ["env", "claim", "verdict", "seeds", "IQM final [95% CI]", "IQM AUC [95% CI]", "P(final higher)",
                   "P(AUC higher)", "callable from", "clip rate", "CPU s per 1M env steps", "updates per CPU s"],
                  "lllrrrrrrlrr", table) + [""]


def _clip_text(reference: dict | None, baseline: dict | None) -> str:
    rates = [((c or {}).get("updates") or {}).get("grad_clip_rate") for c in (reference, baseline)]
    if rates == [None, None]:
        return "-"
    text = " vs ".join("not recorded" if r is None else f"{r:.2f}" for r in rates)
    return text + (" (differ)" if clip_rates_differ(reference, baseline) else "")


def _parity_lines(rows: list[dict]) -> list[str]:
    lines = []
    for source in dict.fromkeys(p["source"] for p in rows):
        lines += _parity_table([p for p in rows if p["source"] == source])
    return lines


def _parity_table(rows: list[dict]) -> list[str]:
    table = []
    for p in rows:
        if "versus" not in p:
            table.append([p["env"], p["method"], "0", "-", "-", f"{_fmt(p['published'][0])} ± "
                          f"{_fmt(p['published'][1])}", "not yet measured"])
            continue
        training = p["training_return"]
        table.append([p["env"], p["method"], str(p["seeds"]),
                      f"{_fmt(training[0])} ± {_fmt(training[1])}" if training else "-",
                      f"{_fmt(p['final'][0])} ± {_fmt(p['final'][1])}",
                      f"{_fmt(p['published'][0])} ± {_fmt(p['published'][1])}", p["versus"]])
    what = (f"the training episodes' return, here each finished seed's last {LAST_TRAINING_EPISODES} training "
            "episodes (stochastic policy), beside the final deterministic evaluation" if rows[0]["metric"] == "training"
            else "the deterministic evaluation's return at the budget, here each finished seed's final evaluation")
    return _table(f"## Against the published table\n\n{rows[0]['source']}: mean ± std over seeds of {what}. "
                  f"*Versus published*: whether the mean of the {rows[0]['metric']} return lies within the published "
                  "mean ± std, above it or below it.",
                  ["env", "method", "seeds", "training return", "final evaluation", "published", "versus published"],
                  "llrrrrl", table) + [""]


def spec_thresholds(spec: dict, envs) -> dict[str, float]:
    """The spec's `threshold:`, a number for every env or a mapping env -> number."""
    value = spec.get("threshold")
    if value is None:
        return {}
    if isinstance(value, dict):
        return {env: float(value[env]) for env in envs if env in value}
    return {env: float(value) for env in envs}


def write_report(exp_dir: Path, out_dir: Path | None = None, figure: bool = True,
                 resamples: int = RESAMPLES, recorded: Path | None = None,
                 planned: dict[Path, dict] | None = None) -> dict:
    """Writes REPORT_MD, REPORT_JSON, REPORT_RUNS and the figures into out_dir (default
    EXPERIMENT_DIR/REPORT). recorded: a report directory of the same experiment whose runs join those
    under exp_dir (where both hold a run, exp_dir's finished one counts), or of an experiment with the
    same config and set, of whose runs those the spec plans join. planned: every run the
    experiment's spec plans (its run directory -> its config); one that neither exp_dir nor the
    records hold counts as not finished, so that a verdict waits for it."""
    exp_dir = Path(exp_dir)
    out_dir = Path(out_dir) if out_dir else exp_dir / REPORT
    spec = {}
    if (exp_dir / EXPERIMENT_SPEC).exists():
        spec = yaml.safe_load((exp_dir / EXPERIMENT_SPEC).read_text()) or {}
    runs = load_runs(exp_dir)
    if recorded is not None:
        try:
            records = read_records(recorded, spec or None)
        except ValueError as e:
            raise ValueError(f"--recorded {e}") from None
        if planned:
            wanted = {config_key(cfg) for cfg in planned.values()}
            records = [r for r in records if config_key(r.config) in wanted]
        runs = with_records(runs, records)
    if not runs:
        raise ValueError(f"{exp_dir}: no run directories ({CONFIG}) under it")
    runs = with_planned(runs, planned or {})
    results = summarize(runs, str(spec.get("reference", "rswa")), spec_thresholds(spec, {r.env for r in runs}),
                        resamples)
    results["parity"] = parity(results["cells"], published_tables(spec))
    if not results["cells"]:
        raise ValueError(f"{exp_dir}: no finished run with evaluations yet")
    out_dir.mkdir(parents=True, exist_ok=True)
    text = markdown(results, f"Experiment {spec.get('name', exp_dir.name)}")
    reported = [r for r in runs if r.reported]
    write_records(out_dir / REPORT_RUNS, reported, spec, exp_dir)
    written = [str(out_dir / REPORT_RUNS)]
    if figure:
        from . import plot

        fig, _ = plot.curves_figure([plot.Curve(r.env, r.label, r.seed, r.steps, r.returns, str(r.path),
                                                bool(r.stopped_at_target)) for r in reported])
        written += plot.save(fig, str(out_dir / "curves.png"))
        text += "\n![learning curves](curves.png)\n"
        if all(v is not None for r in reported for v in r.value_estimates):
            written += plot.save(plot.value_figure(reported), str(out_dir / "values.png"))
            text += "\n![value estimates against discounted returns](values.png)\n"
        tables = published_tables(spec)
        if tables:  # the first table's means
            profile = plot.performance_profile_figure(results["cells"],
                                                      {env: ms[0] for env, ms in tables[0]["scores"].items()})
            if profile is not None:
                written += plot.save(profile, str(out_dir / "profile.png"))
                text += ("\n![performance profile: final returns over the published means; a method without the same "
                         "finished seeds on every env is left out](profile.png)\n")
        timed = [c for c in results["cells"] if "time_to_threshold" in c]
        if timed:
            written += plot.save(plot.time_to_threshold_figure(timed), str(out_dir / "time_to_threshold.png"))
            text += "\n![env steps to the threshold](time_to_threshold.png)\n"
    (out_dir / REPORT_MD).write_text(text)
    (out_dir / REPORT_JSON).write_text(json.dumps(results, indent=2))
    results["written"] = [str(out_dir / REPORT_MD), str(out_dir / REPORT_JSON), *written]
    results["recorded"] = sum(r.recorded_in is not None for r in reported)
    return results
