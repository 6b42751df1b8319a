"""`rswa train --local`: a whole run in one process, without DDS. The experiment runner's cells use it:
on 2 cores it spends its CPU on updates rather than on transport. It writes the run directory the
learner node writes (config.yaml, evaluations.jsonl, episodes.jsonl, progress.json, summary.json,
checkpoints/latest) and resumes from its checkpoint."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch
import yaml

from .core.checkpoint import load_checkpoint, save_checkpoint
from .core.config import TrainConfig, load_run_config, to_dict
from .core.loop import LocalTrainer, evaluate
from .run_files import EPISODES, EVALUATIONS, append_jsonl, keep_until, read_jsonl

CHECKPOINT = Path("checkpoints") / "latest"


def run_local(run_dir: Path, cfg: TrainConfig | None = None, checkpoint_every: int = 5000,
              log=print) -> dict:
    """Train in run_dir: a new run with cfg, or (cfg None) the run already there, from its checkpoint.
    Returns the summary."""
    from rswa_actor.envs import make_env

    run_dir = Path(run_dir)
    if cfg is None:
        cfg = load_run_config(run_dir)
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    trainer = LocalTrainer(cfg, make_env(cfg.env, cfg.seed), make_env(cfg.env, cfg.seed + 10_000))
    evaluations, episodes = run_dir / EVALUATIONS, run_dir / EPISODES
    runner_log = open(run_dir / "runner.log", "a")
    if (run_dir / CHECKPOINT).exists():
        state, _ = load_checkpoint(run_dir / CHECKPOINT)
        trainer.load_state(state)
        keep_until(evaluations, trainer.step)
        keep_until(episodes, trainer.step)
        message = f"resumed at env step {trainer.step} (update {trainer.result.updates})"
    else:
        for path in (evaluations, episodes):
            path.write_text("")
        message = "started"
    runner_log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {message}\n")
    runner_log.flush()
    log(f"rswa train --local: {cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, seed "
        f"{cfg.seed}, {cfg.total_env_steps} env steps -> {run_dir}: {message}")

    result = trainer.result
    written = {"evals": len(result.evaluations), "episodes": len(result.episode_returns)}
    clock = {"printed": time.monotonic(), "steps": trainer.step, "t": time.monotonic()}

    def flush_records():
        for steps, ret in result.evaluations[written["evals"]:]:
            append_jsonl(evaluations, {"env_steps": steps, "return": ret, "episodes": cfg.eval_episodes})
        n = written["episodes"]
        for ret, steps in zip(result.episode_returns[n:], result.episode_end_steps[n:]):
            append_jsonl(episodes, {"env_steps": steps, "return": ret})
        written["evals"], written["episodes"] = len(result.evaluations), len(result.episode_returns)

    def progress(step, _result):
        now = time.monotonic()
        if now - clock["printed"] >= 2.0:
            rate = (step - clock["steps"]) / (now - clock["t"])
            clock.update(printed=now, steps=step, t=now)
            _write_progress(run_dir, cfg, step, result, rate)

    while trainer.step < cfg.total_env_steps:
        until = min((trainer.step // checkpoint_every + 1) * checkpoint_every, cfg.total_env_steps)
        trainer.run(until, progress)
        flush_records()
        save_checkpoint(run_dir / CHECKPOINT, trainer.state(), {"env_steps": trainer.step, "algo": cfg.algo,
                                                                 "env": cfg.env})
        _write_progress(run_dir, cfg, trainer.step, result, None)
        last = f"; eval {result.evaluations[-1][1]:.1f}" if result.evaluations else ""
        log(f"  {100 * trainer.step / cfg.total_env_steps:5.1f}%  env steps {trainer.step}  updates "
            f"{result.updates}{last}")
    evals = read_jsonl(evaluations)
    if cfg.eval_episodes and (not evals or evals[-1]["env_steps"] != trainer.step):
        ret = evaluate(trainer.actor, trainer.eval_env, cfg.eval_episodes, cfg.seed + 10_000)
        # The final policy is always evaluated.
        append_jsonl(evaluations, {"env_steps": trainer.step, "return": ret, "episodes": cfg.eval_episodes})
        evals = read_jsonl(evaluations)
    summary = {"algo": cfg.algo, "weighting": cfg.ensemble.weighting, "k": cfg.ensemble.k, "env": cfg.env,
               "seed": cfg.seed, "runner": "local", "update_step": trainer.learner.update_step,
               "env_steps": trainer.step, "finished": True,
               "eval_return": evals[-1]["return"] if evals else float("nan"),
               "eval_env_steps": evals[-1]["env_steps"] if evals else 0}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    _write_progress(run_dir, cfg, trainer.step, result, None)
    runner_log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} finished at env step {trainer.step}\n")
    runner_log.close()
    return summary


def _write_progress(run_dir: Path, cfg: TrainConfig, step: int, result, rate: float | None) -> None:
    record = {"env_steps": step, "total_env_steps": cfg.total_env_steps, "updates": result.updates,
              "eval_return": result.evaluations[-1][1] if result.evaluations else None, "time": time.time()}
    if rate is not None:
        record["env_steps_per_s"] = rate
    tmp = run_dir / "progress.json.tmp"
    tmp.write_text(json.dumps(record))
    tmp.replace(run_dir / "progress.json")
