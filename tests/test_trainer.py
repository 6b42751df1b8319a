"""The one trainer behind both transports: its schedules and checkpoints in process, then runs that
start in one transport and finish in the other, and the run directories the two write."""

from __future__ import annotations

import ast
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time

import gymnasium
import numpy as np
import pytest
import torch
from helpers import ROOT, SMALL, finish, rswa_train, stats_records, wait_for

from rswa_core.run.checkpoint import STATE_FILE, TENSORS_FILE, load_checkpoint
from rswa_core.config import ConfigError, load_config, overrides_from_items
from rswa_core.acting.envs import make_env
from rswa_core.run.local import run_local
from rswa_core.run.run_dir import (BAG, CHECKPOINT, CONFIG, EPISODES, EVALUATIONS, LOGS, PROGRESS, RUNNER_LOG, STATS,
                                   SUMMARY, TENSORBOARD, new_run_dir, read_jsonl, read_summary)
from rswa_core.run.statistics import NODE_STATS
from rswa_core.run.trainer import Trainer
from rswa_core.data.transitions import Transitions

WARMUP = 300
OVERRIDES = [*SMALL, "eval_every=400"]  # SMALL: 64x64, K=3, warm-up 300, 2 eval episodes


def small(steps: int, **over):
    return load_config(None, {**overrides_from_items(OVERRIDES), "total_env_steps": steps, **over})


def quiet_start(cfg, run_dir, **kw) -> Trainer:
    return Trainer.start(cfg, run_dir, "local", log=lambda _: None, **kw)


def random_transitions(n: int, seed: int = 0) -> Transitions:
    return Transitions.random(n, 4, 1, seed, action_bound=3.0)


def test_update_schedule_and_flow_budget(tmp_path):
    trainer = quiet_start(small(2000, updates_per_step=0.5), tmp_path / "run")
    assert trainer.warming_up() and not trainer.update_due() and trainer.env_steps_allowed(lead=10) == WARMUP + 10
    trainer.add(random_transitions(WARMUP + 100), "a")
    assert trainer.schedule.target_updates(trainer.env_steps) == 50 and not trainer.warming_up()
    assert trainer.step(max_updates=20) == 20, "a driver may take the due updates a few at a time"
    handed_out = []
    assert trainer.step(on_updates=handed_out.append) == 30 and handed_out == [30] and trainer.update_step == 50
    assert trainer.step(on_updates=handed_out.append) == 0 and handed_out == [30], "none due: no hand-out"
    assert trainer.env_steps_allowed(lead=10) == WARMUP + 100 + 10, "the budget keeps the ratio"
    trainer.add(random_transitions(1600, 1), "a")
    while trainer.update():
        pass
    assert trainer.done() and trainer.env_steps_allowed(lead=10) == 2000, "never past the total"


def test_no_evaluation_follows_the_one_that_met_the_target(tmp_path):
    """A distributed run's actors send data while it stops: the evaluation that met stop_at_return
    stays the last one, however many multiples of eval_every the data passes."""
    trainer = quiet_start(small(4000, stop_at_return=-1.0), tmp_path / "run")
    trainer.add(random_transitions(WARMUP + 150), "a")
    trainer.step()
    met = trainer.evaluator.stop_at_return_met
    assert met is not None and met["env_steps"] == WARMUP + 150
    trainer.add(random_transitions(900, 1), "a")
    assert trainer.step() == 0 and len(read_jsonl(trainer.run_dir / EVALUATIONS)) == 1
    assert trainer.finish()["eval_env_steps"] == WARMUP + 150, "the final evaluation is the target's"


def test_ppo_learns_from_each_full_rollout_and_lets_actors_fill_it_only(tmp_path):
    cfg = small(4096, algo="ppo", ppo={"rollout_steps": 256})
    trainer = quiet_start(cfg, tmp_path / "run")
    assert not trainer.warming_up() and trainer.env_steps_allowed(lead=10_000) == 256, "no lead past the rollout"
    def acted(n: int, seed: int) -> Transitions:  # as a PPO actor sends them: with the sample's log-prob
        return dataclasses.replace(random_transitions(n, seed), log_prob=np.full(n, -1.0, np.float32))

    trainer.add(acted(200, 0), "a")
    assert not trainer.update_due() and trainer.env_steps_allowed(lead=10_000) == 256
    trainer.add(acted(56, 1), "a")
    assert trainer.step() == 1 and trainer.replay_size == 0 and trainer.env_steps_allowed(lead=0) == 512
    with pytest.raises(ValueError, match="off-policy"):
        trainer.seed(random_transitions(10))


class _StopsAfter(gymnasium.Wrapper):
    """Sets stop at its n-th step, as a Ctrl-C would land mid-rollout."""

    def __init__(self, env, n: int, stop: threading.Event):
        super().__init__(env)
        self.n, self.stop, self.steps = n, stop, 0

    def step(self, action):
        self.steps += 1
        if self.steps == self.n:
            self.stop.set()
        return self.env.step(action)


@pytest.mark.parametrize("algo, stopped_at", [("ppo", 512), ("td3", 300)])
def test_a_local_run_stopped_mid_rollout_checkpoints_only_steps_it_learned_from(tmp_path, algo, stopped_at):
    """PPO's checkpoint drops a partial rollout: a stopped local run first ends its rollout and
    updates, so the resumed run counts no step it never learned from. Off-policy stops at once."""
    cfg = small(1024, algo=algo, ppo={"rollout_steps": 256, "minibatch_size": 64})
    run, stop, lines = tmp_path / "run", threading.Event(), []
    summary = run_local(quiet_start(cfg, run), env=_StopsAfter(make_env(cfg.env, cfg.seed), 300, stop), stop=stop,
                        log=lines.append)
    assert stop.is_set() and not summary["finished"]
    state, _ = load_checkpoint(run / CHECKPOINT)
    assert state["env_steps"] == stopped_at
    finishing = [line for line in lines if line.startswith("stopping after this rollout")]
    if algo == "ppo":
        per_rollout = cfg.ppo.epochs * 256 // 64  # the learner counts minibatch steps
        assert state["learner"]["update_step"] == 2 * per_rollout and finishing == [
            "stopping after this rollout's last 212 env steps and its update, so that the checkpoint loses none"]
        summary = run_local(Trainer.resume(run, "local", log=lambda _: None), log=lambda _: None)
        assert summary["finished"] and summary["env_steps"] == 1024 and summary["update_step"] == 4 * per_rollout
    else:
        assert finishing == []


def _branches_and_reaches(path) -> tuple[list[str], list[str]]:
    """In one module, by its syntax tree: where it names `on_policy` or compares with "ppo", and
    where it reaches into a trainer's learner or buffer (`trainer.learner`, `self.trainer.buffer`)."""
    branches, reaches = [], []
    for node in ast.walk(ast.parse(path.read_text())):
        at = f"{path.name}:{getattr(node, 'lineno', 0)}"
        if (isinstance(node, ast.Name) and node.id == "on_policy") or \
                (isinstance(node, ast.Attribute) and node.attr == "on_policy"):
            branches.append(at)
        if isinstance(node, ast.Compare) and any(isinstance(c, ast.Constant) and c.value == "ppo"
                                                 for c in [node.left, *node.comparators]):
            branches.append(at)
        if isinstance(node, ast.Attribute) and node.attr in ("learner", "buffer"):
            owner = node.value
            if (isinstance(owner, ast.Name) and owner.id == "trainer") or \
                    (isinstance(owner, ast.Attribute) and owner.attr == "trainer"):
                reaches.append(at)
    return branches, reaches


def test_no_driver_branches_on_the_kind_of_algorithm_or_reaches_past_the_trainer():
    """The data schedule (rswa_core.run.schedule) answers every on- against off-policy question, and the
    drivers hold the trainer, not its learner or buffer."""
    drivers = [ROOT / "src/rswa_core/rswa_core/run/local.py", *(ROOT / "src/rswa_learner/rswa_learner").glob("*.py")]
    found = {p: _branches_and_reaches(p) for p in [*drivers, ROOT / "src/rswa_core/rswa_core/run/trainer.py"]}
    assert not [at for branches, _ in found.values() for at in branches]
    assert not [at for p, (_, reaches) in found.items() if p.name != "trainer.py" for at in reaches]


def test_the_architecture_check_sees_a_branch_and_a_reach(tmp_path):
    """The check above finds what it forbids, written as a driver would write it."""
    driver = tmp_path / "driver.py"
    driver.write_text("def step(self, cfg):\n    if cfg.algo == 'ppo' or self.schedule.on_policy:\n"
                      "        self.trainer.buffer.clear()\n")
    assert _branches_and_reaches(driver) == (["driver.py:2", "driver.py:2"], ["driver.py:3"])


def test_episodes_come_from_the_transitions_across_batches_and_streams(tmp_path):
    """Actors send no episode messages: the trainer sums rewards up to each terminated or truncated
    step, an episode may span batches, and streams (actors) interleave."""
    trainer = quiet_start(small(2000), tmp_path / "run")

    def batch(rewards, episode_ids, ends):
        t = random_transitions(len(rewards))
        t.reward[:] = rewards
        t.episode_id[:] = episode_ids
        t.terminated[list(ends)] = True
        return t

    assert trainer.add(batch([1, 2, 3], [0, 0, 0], []), "a", policy_version=2) == []
    b_ended = trainer.add(batch([10, 20, 5], [7, 7, 8], [1]), "b")
    a_ended = trainer.add(batch([4, 1, 1, 6], [0, 1, 1, 2], [0, 2]), "a", policy_version=3)
    summary = [(e.stream, e.episode_id, e.episode_return, e.length, e.policy_version, e.env_steps)
               for e in b_ended + a_ended]
    assert summary == [("b", 7, 30.0, 2, 0, 5), ("a", 0, 10.0, 4, 3, 7), ("a", 1, 2.0, 2, 3, 9)]
    trainer.add(batch([5], [8], [0]), "b")  # b's episode 8 continues, then ends
    records = read_jsonl(trainer.run_dir / EPISODES)
    assert [(r["actor_id"], r["episode_id"], r["return"], r["length"]) for r in records] == [
        ("b", 7, 30.0, 2), ("a", 0, 10.0, 4), ("a", 1, 2.0, 2), ("b", 8, 10.0, 2)]
    # a's actor restarts inside its episode 2; its new start counts episodes from 2 again (a robot
    # whose counter survived): the new episode 2 is not joined to the old one's 6.
    trainer.end_stream("a")
    (restarted,) = trainer.add(batch([1, 1], [2, 2], [1]), "a")
    assert (restarted.episode_id, restarted.episode_return, restarted.length) == (2, 2.0, 2)


def test_checkpoint_holds_one_schema_and_resumes_exactly(tmp_path):
    run = tmp_path / "run"
    trainer = quiet_start(small(1000), run, checkpoint_every=400)
    summary = run_local(trainer, until=600, log=lambda _: None)
    assert not summary["finished"] and summary["env_steps"] == 600 and summary["update_step"] == 300
    state, meta = load_checkpoint(run / CHECKPOINT)
    assert set(state) == {"learner", "env_steps", "policy_version", "next_eval", "seeded", "acting", "replay",
                          "wall_s", "cpu_s", "stop_at_return_met", "machines"}
    assert meta == {"update_step": 300, "env_steps": 600, "algo": "td3", "env": "InvertedPendulum-v5",
                    "runner": "local"}
    resumed = Trainer.resume(run, "local", log=lambda _: None)
    assert (resumed.env_steps, resumed.learner.update_step, resumed.evaluator.next_at) == (600, 300, 800)
    assert resumed.evaluator.last == trainer.evaluator.last and len(resumed.buffer) == 600
    for (name, a), b in zip(trainer.learner.policy_state().items(), resumed.learner.policy_state().values()):
        assert torch.equal(a, b), name
    with pytest.raises(ConfigError, match="already holds a run"):
        new_run_dir(run, small(1000))


def test_a_run_names_every_machine_that_trained_it(tmp_path, monkeypatch):
    """Its CPU seconds mean little without the CPU: summary.json lists each machine once, in the
    order they trained it, the one that resumed it last."""
    import rswa_core.run.trainer as trainer_module

    run = tmp_path / "run"
    first = {"cpu": "AMD EPYC (family 23, model 1)", "vector_extensions": ["avx2"], "cores": 2}
    second = {"cpu": "AMD EPYC (family 25, model 1)", "vector_extensions": ["avx2"], "cores": 2}
    monkeypatch.setattr(trainer_module, "this_machine", lambda: dict(first))
    run_local(quiet_start(small(1000), run, checkpoint_every=400), until=400, log=lambda _: None)
    assert read_summary(run)["machines"] == [first]
    monkeypatch.setattr(trainer_module, "this_machine", lambda: dict(second))
    run_local(Trainer.resume(run, "local", log=lambda _: None), until=800, log=lambda _: None)
    assert read_summary(run)["machines"] == [first, second]
    monkeypatch.setattr(trainer_module, "this_machine", lambda: dict(first))
    summary = run_local(Trainer.resume(run, "local", log=lambda _: None), log=lambda _: None)
    assert summary["finished"] and summary["machines"] == [second, first]


def test_the_final_policy_is_always_evaluated(tmp_path):
    trainer = quiet_start(small(700, eval_every=350), tmp_path / "run")
    run_local(trainer, log=lambda _: None)
    evaluations = read_jsonl(tmp_path / "run" / EVALUATIONS)
    assert [e["env_steps"] for e in evaluations] == [350, 700]
    assert evaluations[-1]["update_step"] == trainer.learner.update_step == 400
    # An evaluation at the last env step, made before the last updates (a distributed learner whose
    # updates lag its data), is not the final policy's: finish evaluates again.
    trainer.learner.update_step += 1
    trainer.finish()
    assert read_jsonl(tmp_path / "run" / EVALUATIONS)[-1]["update_step"] == 401


def test_a_finished_runs_clock_has_stopped(tmp_path, monkeypatch):
    trainer = quiet_start(small(600), tmp_path / "run")
    summary = run_local(trainer, log=lambda _: None)
    assert summary["finished"] and read_summary(tmp_path / "run") == summary
    real_monotonic = time.monotonic
    monkeypatch.setattr(time, "monotonic", lambda: real_monotonic() + 3600.0)
    assert trainer.reporter.summary()["wall_s"] == summary["wall_s"]


def test_stop_at_return_ends_the_run_at_the_first_evaluation_that_meets_it(tmp_path):
    # Any return is >= -1: the first evaluation (at 400 env steps) meets it.
    trainer = quiet_start(small(5000, stop_at_return=-1.0), tmp_path / "run")
    summary = run_local(trainer, log=lambda _: None)
    (evaluation,) = read_jsonl(tmp_path / "run" / EVALUATIONS)
    assert evaluation["env_steps"] == 400 and 0 < evaluation["wall_s"] <= summary["wall_s"]
    assert summary["finished"] and summary["env_steps"] == 400 and summary["update_step"] == 400 - WARMUP
    assert summary["stop_at_return_met"] == {"stop_at_return": -1.0, "return": evaluation["return"], "env_steps": 400,
                                            "update_step": 400 - WARMUP, "wall_s": evaluation["wall_s"]}
    assert read_summary(tmp_path / "run") == summary
    # A threshold never met: the whole budget, and the summary says no target was met.
    summary = run_local(quiet_start(small(800, stop_at_return=1e9), tmp_path / "never"), log=lambda _: None)
    assert summary["finished"] and summary["env_steps"] == 800 and summary["stop_at_return_met"] is None


def test_stop_at_return_holds_across_a_resume(tmp_path):
    run = tmp_path / "run"
    first = run_local(quiet_start(small(5000, stop_at_return=-1.0), run, checkpoint_every=200), until=200,
                      log=lambda _: None)
    assert not first["finished"] and first["stop_at_return_met"] is None
    resumed = Trainer.resume(run, "local", log=lambda _: None)
    assert resumed.clock.before[0] == pytest.approx(first["wall_s"], abs=0.05)
    summary = run_local(resumed, log=lambda _: None)
    target = summary["stop_at_return_met"]
    assert summary["finished"] and target["env_steps"] == summary["env_steps"] == 400
    assert target["wall_s"] > first["wall_s"], "wall time counts every process of the run"
    # A run that met its target stays stopped: resuming it trains and evaluates no more.
    again = run_local(Trainer.resume(run, "local", log=lambda _: None), log=lambda _: None)
    assert (again["env_steps"], again["update_step"], again["stop_at_return_met"]) == (400, 400 - WARMUP, target)
    assert len(read_jsonl(run / EVALUATIONS)) == 1


def test_an_evaluation_is_dated_at_its_start_while_data_keeps_coming(tmp_path):
    """A distributed learner's intake thread adds transitions while the update thread evaluates: the
    record, the last evaluation and the target all carry the env steps at which the evaluation began."""
    trainer = quiet_start(small(5000, stop_at_return=-1.0), tmp_path / "run")
    trainer.add(random_transitions(400), "a")
    value_estimate = trainer.learner.value_estimate

    def value_while_a_batch_arrives(obs):
        trainer.add(random_transitions(64, 1), "b")  # what the intake thread may do at any point
        return value_estimate(obs)

    trainer.learner.value_estimate = value_while_a_batch_arrives
    trainer.evaluate_if_due()
    assert trainer.env_steps == 464
    (record,) = read_jsonl(tmp_path / "run" / EVALUATIONS)
    assert record["env_steps"] == trainer.evaluator.last[0] == trainer.evaluator.stop_at_return_met["env_steps"] == 400
    assert trainer.evaluator.next_at == 800, "the next evaluation is due from the data this one saw"


def test_the_progress_line_gives_the_time_left_and_the_best_evaluation():
    from rswa_core.progress import Progress, RecentRate, progress_line

    rate = RecentRate(window=30.0)
    assert np.isnan(rate.add(1000, now=0.0))
    assert rate.add(1500, now=10.0) == 50.0
    assert rate.add(4500, now=50.0) == pytest.approx(3000 / 40), "only the last 30 s count"
    line = progress_line(Progress(4000, 10000, 3000, 50.0, 48.0, 312.5, 640.0, 3000, None))
    assert "2m00s left" in line and "eval 312.5 (best 640.0 at 3000)" in line and "40.0%" in line
    line = progress_line(Progress(4000, 10000, 3000, 50.0, 48.0, 312.5, 640.0, 3000, 950.0))
    assert "<= 2m00s left" in line and "target 950" in line
    assert "eval -" in progress_line(Progress(0, 10000, 0, float("nan"), 0.0, float("nan"), float("nan"), 0, None))


def records(run) -> dict:
    """What a reader of the run directory sees: files, and the fields of each kind of record."""
    files = sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file()
                   and p.parts[len(run.parts)] not in (BAG, LOGS, TENSORBOARD))
    state = json.loads((run / CHECKPOINT / STATE_FILE).read_text())
    fields = {name: sorted({k for r in read_jsonl(run / name) for k in r})
              for name in (EVALUATIONS, EPISODES, STATS)}
    fields[PROGRESS] = sorted(json.loads((run / PROGRESS).read_text()))
    fields[SUMMARY] = sorted(read_summary(run))
    fields["checkpoint"] = sorted(k for k, _ in state["state"]["__dict__"])
    fields["checkpoint meta"] = sorted(state["meta"])
    return {"files": files, **fields}


@pytest.mark.process
def test_both_transports_write_the_same_run_directory(ros_env, tmp_path):
    local = tmp_path / "local"
    run_local(quiet_start(small(900), local), log=lambda _: None)
    distributed = tmp_path / "distributed"
    finish(rswa_train(ros_env, distributed, steps=900, actors=1, extra=["eval_every=400"], save_replay=True))
    a, b = records(local), records(distributed)
    assert a["files"] == sorted([str(CHECKPOINT / STATE_FILE), str(CHECKPOINT / TENSORS_FILE), CONFIG, EPISODES,
                                 EVALUATIONS, PROGRESS, RUNNER_LOG, STATS, SUMMARY])
    assert b["files"] == a["files"]
    for kind in a:
        if kind not in ("files", STATS):
            assert a[kind] == b[kind], kind
    node_only = set(NODE_STATS) - {"updates_per_s", "env_steps_per_s"} | {"rejected", "refused"}  # local has rates
    assert set(b[STATS]) == set(a[STATS]) | node_only, "one stats schema, and the node's transport"
    assert {"critic_weights", "critic_td_errors", "td_error_mean", "q_mean"} <= set(a[STATS])
    for run in (local, distributed):
        summary = read_summary(run)
        assert summary["finished"] and summary["update_step"] == summary["env_steps"] - WARMUP


@pytest.mark.process
def test_a_local_run_continues_distributed(ros_env, tmp_path, listener):
    """Counters, policy and evaluations carry over: the resumed learner's first broadcast is the
    local checkpoint's policy, at its update step. The nodes are `rswa train --resume`'s own
    commands, the actors started once this test holds that broadcast, as actors on another machine
    may start. Started together, they could make versions 2-9 before this reader matched the latched
    (depth 1) topic, and it would never see version 1 (seen in CI)."""
    from helpers import spin_until, stop
    from rswa_core.run.run_dir import read_config
    from rswa_msgs.msg import PolicyWeights
    from rswa_ros import topics
    from rswa_ros.convert import msg_to_weights
    from rswa_runner.distributed import node_commands
    from rswa_runner.supervise import spawn

    run = tmp_path / "run"
    run_local(quiet_start(small(1200), run, checkpoint_every=600), until=600, log=lambda _: None)
    state, _ = load_checkpoint(run / CHECKPOINT)
    node, executor = listener
    policies = []
    node.create_subscription(PolicyWeights, topics.POLICY, policies.append, topics.LATCHED_QOS)
    commands = dict(node_commands(run, 2, read_config(run), record=False, bag=run / BAG,
                                  save_replay=False, foxglove=None, checkpoint_every=5000))
    learner_log = tmp_path / "learner.log"
    learner, actors = spawn(commands["learner"], learner_log, env=ros_env, own_session=True), []
    try:
        spin_until(executor, lambda: policies or learner.poll() is not None, 120, "the resumed learner's policy")
        assert policies, learner_log.read_text()[-3000:]
        actors = [spawn(commands[f"actor-{i}"], tmp_path / f"actor-{i}.log", env=ros_env, own_session=True)
                  for i in range(2)]
        learner.wait(timeout=240)  # it stops itself when the run is done
    finally:
        stop(learner, *actors)
    assert learner.returncode == 0, learner_log.read_text()[-3000:]
    first = policies[0]
    assert first.version == 1 and first.update_step == 300
    for name, tensor in msg_to_weights(first).items():
        assert torch.equal(tensor, state["learner"]["actor"][name]), name
    summary = read_summary(run)
    assert summary["finished"] and summary["runner"] == "distributed"
    assert 1200 <= summary["env_steps"] < 1202 and summary["update_step"] == summary["env_steps"] - WARMUP
    runs = [line.split(" ", 1)[1] for line in (run / RUNNER_LOG).read_text().splitlines()]
    assert runs[0] == "started (local)" and runs[1].startswith("resumed at env step 600 (update 300,")
    assert runs[1].endswith("(distributed)") and runs[-1].startswith("finished at env step 12")
    evaluations = read_jsonl(run / EVALUATIONS)
    steps = [e["env_steps"] for e in evaluations]
    assert steps[0] == 400 and steps == sorted(steps) and steps[-1] >= 1200, steps
    # The local part may write records before its last (at update 300); after it, none goes back.
    updates = [r["update_step"] for r in stats_records(run)]
    assert 300 in updates and updates == sorted(updates), f"a counter went back: {updates}"
    # Episodes of both parts; which actor ends one in 600 steps depends on which started first.
    streams = {e["actor_id"] for e in read_jsonl(run / EPISODES)}
    assert "local" in streams and streams - {"local"} and streams <= {"local", "actor-0", "actor-1"}, streams


@pytest.mark.process
def test_a_distributed_run_stops_at_its_target_also_after_a_resume(ros_env, tmp_path):
    """stop_at_return -1 is met by the first evaluation. The learner evaluates at its first update
    after 400 env steps, then stops the run: checkpoint, summary, and `rswa train` says so."""
    run = tmp_path / "run"
    output = finish(rswa_train(ros_env, run, steps=1_000_000, actors=2, extra=["eval_every=400", "stop_at_return=-1"]))
    summary = read_summary(run)
    target = summary["stop_at_return_met"]
    assert summary["finished"] and target["stop_at_return"] == -1.0 and 400 <= target["env_steps"] < 400 + 4 * 64 * 2
    assert summary["update_step"] == target["update_step"] and summary["eval_env_steps"] == target["env_steps"]
    assert summary["env_steps"] < 2000, "the actors were stopped at the target, not at the budget"
    assert "rswa train: reached stop_at_return -1" in output, output[-2000:]
    assert [e["env_steps"] for e in read_jsonl(run / EVALUATIONS)] == [target["env_steps"]]
    # Started local, continued distributed: the target is met after the resume, on both clocks.
    run = tmp_path / "resumed"
    first = run_local(quiet_start(small(1_000_000, stop_at_return=-1.0, eval_every=600), run, checkpoint_every=400),
                      until=400, log=lambda _: None)
    finish(rswa_train(ros_env, run, steps=0, actors=1, resume=True))
    summary = read_summary(run)
    target = summary["stop_at_return_met"]
    assert summary["finished"] and summary["runner"] == "distributed" and 600 <= target["env_steps"] < 1000
    assert target["wall_s"] > first["wall_s"]


@pytest.mark.process
def test_a_distributed_run_continues_local(ros_env, tmp_path):
    run = tmp_path / "run"
    proc = rswa_train(ros_env, run, steps=1500, actors=1, extra=["eval_every=400"], save_replay=True)
    wait_for(lambda: any(r["update_step"] >= 300 for r in stats_records(run)), 120, "300 updates", proc)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the learner checkpoints on its way out
    proc.communicate(timeout=90)
    stopped = read_summary(run)
    assert not stopped["finished"] and stopped["update_step"] >= 300
    state, _ = load_checkpoint(run / CHECKPOINT)
    assert len(state["replay"]["arrays"]["reward"]) == stopped["env_steps"]

    local = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "train", "--local", "--resume", str(run)],
                           env=ros_env, capture_output=True, text=True, timeout=300)
    assert local.returncode == 0, local.stdout[-2000:] + local.stderr[-2000:]
    assert f"resumed at env step {stopped['env_steps']} (update {stopped['update_step']}," in local.stdout
    summary = read_summary(run)
    assert summary["finished"] and summary["runner"] == "local" and summary["env_steps"] == 1500
    assert summary["update_step"] == 1500 - WARMUP and summary["policy_version"] == stopped["policy_version"]
    evaluations = read_jsonl(run / EVALUATIONS)
    steps = [e["env_steps"] for e in evaluations]
    assert steps == sorted(steps) and steps[-1] == 1500 and any(s <= stopped["env_steps"] for s in steps)
    assert all(e["update_step"] >= stopped["update_step"] for e in evaluations if e["env_steps"] > stopped["env_steps"])


@pytest.mark.process
@pytest.mark.parametrize("flags, message", [
    (["--local", "--seed-from", "/nonexistent/bag"], "--seed-from /nonexistent/bag: no such bag"),
    (["--local", "--seed-from", "GARBAGE"], "not an MCAP file"),
    (["--local", "--env", "Nope-v0"], "cannot make Gymnasium env 'Nope-v0'"),
    (["--env", "Nope-v0"], "cannot make Gymnasium env 'Nope-v0'"),
    (["--local", "--actors", "3"], "--actors apply to distributed runs only"),
    (["--local", "--set", "ensemble.k=0"], "ensemble.k must be >= 1"),
    (["--local", "--stop-at-return", "nan"], "stop_at_return must be a finite number"),
    (["--stop-at-return", "900", "--set", "eval_episodes=0"], "stop_at_return needs evaluations"),
    (["--robots", "robot0,robot1"], "--robots drives ros: envs, not InvertedPendulum-v5"),
    (["--robots", "robot0,,robot1"], "--robots takes distinct namespaces"),
    (["--robots", "robot0,robot1", "--actors", "3"], "one actor runs per robot (2)"),
    (["--local", "--robots", "robot0"], "--robots apply to distributed runs only"),
    (["--env", "ros:/nonexistent/robot.yaml", "--set", "eval_episodes=0", "--set", "stop_at_return=null"],
     "ros:/nonexistent/robot.yaml: cannot read the topic env config"),
    (["--env", "ros:PENDULUM"], "set eval_episodes=0"),
    pytest.param(["--local", "--device", "cuda"], "device cuda: torch sees no CUDA device",
                 marks=pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")),
])
def test_both_transports_refuse_bad_input_with_one_line(ros_env, tmp_path, flags, message):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a bag")
    pendulum = f"ros:{ROOT / 'src' / 'rswa_sim' / 'config' / 'inverted_pendulum.yaml'}"
    flags = [str(garbage) if f == "GARBAGE" else pendulum if f == "ros:PENDULUM" else f for f in flags]
    result = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "train", "--steps", "50",
                             "--out", str(tmp_path / "run"), *flags],
                            env=ros_env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr + result.stdout, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_json_written_from_two_threads_at_once_stays_whole(tmp_path):
    """The learner's stats timer and its update thread (finishing the run) both write progress.json:
    one writer's rename must not take the other's file (a CI run's learner died of that)."""
    import threading

    from rswa_core.run.run_dir import write_json_atomic

    path, errors = tmp_path / PROGRESS, []

    def write(i):
        try:
            for n in range(300):
                write_json_atomic(path, {"writer": i, "n": n})
        except OSError as e:
            errors.append(e)

    threads = [threading.Thread(target=write, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and json.loads(path.read_text())["n"] == 299
    assert [p.name for p in tmp_path.iterdir()] == [PROGRESS]
