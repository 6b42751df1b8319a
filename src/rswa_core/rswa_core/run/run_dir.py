"""A run directory and its files, one schema for every way of training. Every name is written here
once; readers and writers use these constants.

    config.yaml         the TrainConfig the run started with
    evaluations.jsonl   {env_steps, return, episodes, update_step, wall_s, value_estimate,
                        discounted_return} per evaluation (value_estimate: the learner's value of the
                        episodes' first states; discounted_return: what they then got)
    stats.jsonl         the learner every few seconds: counters, losses, per-critic |TD errors| and
                        weights, and the driver's own fields (rswa_core.run.reporting.RunReporter.stats)
    episodes.jsonl      {env_steps, actor_id, episode_id, return, length, policy_version} per training episode
    progress.json       {env_steps, total_env_steps, update_step, eval_return, best_eval_return, ...}
    summary.json        written at every checkpoint and at the end (rswa_core.run.reporting.RunReporter.summary)
    checkpoints/latest  the trainer's state (see Trainer.state; rswa_core.run.checkpoint's two files)
    runner.log          one line per start, resume and finish, with the driver (local or distributed)
    tensorboard/        the distributed learner's TensorBoard scalars
    bag/                the run recorded by `rswa train` (bag-resumed-TIME/ for each resume)
    logs/NODE.log       each node's output under `rswa train`
    train.log           an experiment cell's output under `rswa experiment`

An experiment directory holds experiment.yaml (its spec), a run directory per cell, and report/.
`rswa plot`, `rswa report` and `rswa experiment` read these files.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path

import yaml

from rswa_core.config import ConfigError, TrainConfig, from_dict, to_dict
from rswa_core.progress import duration

CONFIG, EVALUATIONS, EPISODES, STATS = "config.yaml", "evaluations.jsonl", "episodes.jsonl", "stats.jsonl"
PROGRESS, SUMMARY, CHECKPOINT = "progress.json", "summary.json", Path("checkpoints") / "latest"
RUNNER_LOG, TENSORBOARD, BAG, LOGS, CELL_LOG = "runner.log", "tensorboard", "bag", "logs", "train.log"
EXPERIMENT_SPEC, REPORT = "experiment.yaml", "report"  # in an experiment directory
REPORT_MD, REPORT_JSON = "results.md", "results.json"  # in its report directory
REPORT_RUNS = "runs.json"  # in a report directory too: its finished runs as the report reads them


def node_log(run_dir: str | Path, node: str) -> Path:
    """Where `rswa train` writes a node's output: logs/learner.log, logs/actor-0.log, ..."""
    return Path(run_dir) / LOGS / f"{node}.log"


def resumed_bag(run_dir: str | Path) -> Path:
    """The bag of a resumed run's new part: the first part's bag/ is never appended to."""
    return Path(run_dir) / f"{BAG}-resumed-{time.strftime('%Y%m%d-%H%M%S')}"


_REQUIRED = object()


def read_summary(run_dir: str | Path, missing=_REQUIRED) -> dict:
    """The run's summary.json. With `missing`, that is returned where there is none (a run not ended
    yet) or where it does not parse (a write cut short); without it, those raise."""
    try:
        return json.loads((Path(run_dir) / SUMMARY).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        if missing is _REQUIRED:
            raise
        return missing


STOP_AT_RETURN_MET = "stop_at_return_met"  # summary.json's and the checkpoint's key: the evaluation that met it


def stop_at_return_met(record: dict) -> dict | None:
    """The evaluation that met stop_at_return, as a summary, a checkpoint's state or a report's
    record holds it: {stop_at_return, return, env_steps, update_step, wall_s}, or None. Records
    written before the name was one (stopped_at_target, reached_target, with a threshold) read the same."""
    met = record.get(STOP_AT_RETURN_MET, record.get("stopped_at_target", record.get("reached_target")))
    if met and "threshold" in met:
        met = {"stop_at_return": met["threshold"], **{k: v for k, v in met.items() if k != "threshold"}}
    return met


def summary_line(summary: dict) -> str:
    """What a run's summary.json says, in one line: how it ended, its evaluations and its time."""
    met = stop_at_return_met(summary)
    if met:
        how = f"reached stop_at_return {met['stop_at_return']:g} (eval return {met['return']:.1f})"
    else:
        how = "finished" if summary["finished"] else "stopped"
    line = (f"{how} after {summary['env_steps']} env steps and {summary['update_step']} updates in "
            f"{duration(summary.get('wall_s', 0.0))}; eval return {summary['eval_return']:.1f}")
    best = summary.get("best_eval_return", math.nan)
    if not math.isnan(best) and best != summary["eval_return"]:
        line += f" (best {best:.1f} at {summary['best_eval_env_steps']})"
    return line


def read_progress(run_dir: str | Path) -> dict | None:
    """The run's newest progress record (env steps, budget, returns, rate); None before the first."""
    try:
        return json.loads((Path(run_dir) / PROGRESS).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def is_run_dir(path: str | Path) -> bool:
    """A run directory that has something to plot: its config and evaluations or stats."""
    path = Path(path)
    return (path / CONFIG).exists() and ((path / EVALUATIONS).exists() or (path / STATS).exists())


def default_run_dir(cfg: TrainConfig) -> Path:
    """runs/<algo>-<weighting>-<env>-<time>: where a run goes when no directory is named."""
    return Path("runs") / (f"{cfg.algo}-{cfg.ensemble.weighting}-{cfg.env.replace(':', '_').replace('/', '_')}-"
                           f"{time.strftime('%Y%m%d-%H%M%S')}")


def new_run_dir(run_dir: str | Path, cfg: TrainConfig) -> Path:
    """A run directory for a run not started yet: its config, and empty record files. A directory that
    holds a checkpoint is refused: continuing it is a resume, and overwriting it would lose it."""
    run_dir = Path(run_dir)
    if (run_dir / CHECKPOINT).exists():
        raise ConfigError(f"{run_dir} already holds a run ({CHECKPOINT}); resume it, or choose another directory")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / CONFIG).write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    for name in (EVALUATIONS, EPISODES):
        (run_dir / name).write_text("")
    return run_dir


def read_config(run_dir: str | Path) -> TrainConfig:
    """The config a run directory was started with."""
    path = Path(run_dir) / CONFIG
    if not path.exists():
        raise ConfigError(f"{run_dir} is not a run directory (no {CONFIG})")
    return from_dict(TrainConfig, yaml.safe_load(path.read_text()) or {}).validate()


def read_jsonl(path: Path) -> list[dict]:
    """Records of a JSON-lines file; a torn last line (a killed writer) is skipped."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def append_line(path: Path, line: str) -> None:
    with open(path, "a") as f:
        f.write(line + "\n")


def append_jsonl(path: Path, record: dict) -> None:
    append_line(path, json.dumps(record))


def keep_until(path: Path, env_steps: int, key: str = "env_steps") -> None:
    """Drop records written after the checkpoint a resumed run continues from."""
    path = Path(path)
    if path.exists():
        kept = [r for r in read_jsonl(path) if r.get(key, 0) <= env_steps]
        path.write_text("".join(json.dumps(r) + "\n" for r in kept))


def write_json_atomic(path: Path, record: dict) -> None:
    """Readers (rswa experiment's progress view) never see a half-written file. The temporary file
    is the writing thread's own: the learner's stats timer and update thread both write progress."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.write_text(json.dumps(record, indent=2))
    tmp.replace(path)


class RunLog:
    """The trainer's writes into its run directory, one method per file, so that no other code of a
    run names them: what happened (runner.log), its training episodes, evaluations and stats (one
    JSON line each), its summary and progress (rewritten whole), and its checkpoint."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def note(self, event: str, runner: str) -> None:
        append_line(self.path / RUNNER_LOG, f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {event} ({runner})")

    def episode(self, record: dict) -> None:
        append_jsonl(self.path / EPISODES, record)

    def evaluation(self, record: dict) -> None:
        append_jsonl(self.path / EVALUATIONS, record)

    def stats(self, record: dict) -> None:
        append_jsonl(self.path / STATS, record)

    def summary(self, summary: dict) -> None:
        write_json_atomic(self.path / SUMMARY, summary)

    def progress(self, record: dict) -> None:
        write_json_atomic(self.path / PROGRESS, record)

    @property
    def checkpoint(self) -> Path:
        return self.path / CHECKPOINT

    def has_checkpoint(self) -> bool:
        return self.checkpoint.exists()

    def evaluations(self) -> list[dict]:
        return read_jsonl(self.path / EVALUATIONS)

    def rewind(self, env_steps: int) -> None:
        """A resumed run goes on from its checkpoint: the records written after it are dropped."""
        for name in (EVALUATIONS, EPISODES):
            keep_until(self.path / name, env_steps)
