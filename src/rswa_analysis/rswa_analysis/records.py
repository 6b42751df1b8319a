"""An experiment's runs as a report reads them: from run directories (evaluations.jsonl, summary.json,
stats.jsonl) or from an earlier report's runs.json, each with its config and the key that finds it again."""

from __future__ import annotations

import functools
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rswa_core.config import TrainConfig, from_dict, to_dict
from rswa_core.run.run_dir import (CONFIG, EPISODES, EVALUATIONS, REPORT_RUNS, STATS, STOP_AT_RETURN_MET,
                                   read_config, read_jsonl, read_summary, stop_at_return_met)
from .labels import run_labels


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
    stop_at_return_met: dict | None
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
                              bool(summary.get("finished")), stop_at_return_met(summary), run,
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
            STOP_AT_RETURN_MET: r.stop_at_return_met, "cpu_s": r.cpu_s, "update_step": r.update_step,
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
                     e["wall_s"], e["value_estimate"], e["discounted_return"], True, stop_at_return_met(d),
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
