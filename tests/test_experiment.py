"""`rswa experiment` and `rswa report`: a real tiny grid (real MuJoCo, real training processes), a
kill in the middle of a cell, the resume, and the report's numbers against the run directories."""

import itertools
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import ROOT, wait_for

from rswa_analysis.records import area_under_curve
from rswa_analysis.report import write_report
from rswa_analysis.statistics import improvement_interval, iqm_interval
from rswa_core.config import ConfigError
from rswa_core.run.run_dir import (CHECKPOINT, CONFIG, EPISODES, EVALUATIONS, EXPERIMENT_SPEC, PROGRESS, REPORT,
                                   REPORT_JSON, REPORT_MD, REPORT_RUNS, RUNNER_LOG, SUMMARY, new_run_dir, read_jsonl,
                                   read_summary)
from rswa_runner.experiment import cell_config, cells, load_spec, run_experiment

STEPS, CHECKPOINT_EVERY = 1000, 200
SPEC = {
    "name": "tiny",
    "config": "default",
    "set": {"stop_at_return": None, "total_env_steps": STEPS, "warmup_steps": 200, "eval_every": 200,
            "eval_episodes": 2, "network.hidden": [32, 32], "ensemble.k": 3, "td3.batch_size": 64, "threads": 1},
    # 2 cells (TD3+RSWA, TD3+Averaged on one env) x 2 seeds
    "grid": {"env": ["InvertedPendulum-v5"], "algo": ["td3"], "weighting": ["rswa", "averaged"], "seed": [0, 1]},
    "parallel": 1,
    "checkpoint_every": CHECKPOINT_EVERY,
}
RUNS = [f"InvertedPendulum-v5/td3-{w}/seed{s}" for w in ("rswa", "averaged") for s in (0, 1)]


def experiment(spec_path, out):
    return subprocess.Popen([sys.executable, "-m", "rswa_tools.cli", "experiment", str(spec_path), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


@pytest.mark.process  # a grid of real training processes
def test_tiny_grid_resumes_after_a_killed_cell_and_reports_its_numbers(tmp_path):
    spec_path, out = tmp_path / "tiny.yaml", tmp_path / "exp"
    spec_path.write_text(yaml.safe_dump(SPEC))
    order = [str(cell.path) for cell in cells(load_spec(str(spec_path)))]  # the order the cells run in
    assert sorted(order) == sorted(RUNS)
    first, second = out / order[0], out / order[1]

    proc = experiment(spec_path, out)
    try:
        # Kill the whole experiment while its second run is between two checkpoints.
        wait_for(lambda: (second / CHECKPOINT).exists(), 300, "the second run's first checkpoint")
        summary = second / SUMMARY  # written with each checkpoint, finished at the end
        assert not (summary.exists() and json.loads(summary.read_text())["finished"]), \
            "the second run finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    # Its cell process dies with it (PR_SET_PDEATHSIG), not only the experiment.
    wait_for(lambda: str(second) not in subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout,
             10, "the killed cell's process to go")
    first_summary = (first / SUMMARY).stat().st_mtime_ns
    killed_at = json.loads((second / PROGRESS).read_text())["env_steps"]
    assert 0 < killed_at < STEPS

    proc = experiment(spec_path, out)
    output, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, output
    assert "4 cells (1 already finished, 1 to continue from a checkpoint)" in output
    assert (first / SUMMARY).stat().st_mtime_ns == first_summary, "a finished cell was rerun"
    assert [line.split(" ", 1)[1] for line in (first / RUNNER_LOG).read_text().splitlines()] == [
        "started (local)", f"finished at env step {STEPS} (local)"]
    log = [line.split(" ", 1)[1] for line in (second / RUNNER_LOG).read_text().splitlines()]
    assert log[0] == "started (local)" and log[1].startswith("resumed at env step ")
    assert log[-1] == f"finished at env step {STEPS} (local)"
    resumed_at = int(log[1].split()[4])
    assert 0 < resumed_at <= killed_at and resumed_at % CHECKPOINT_EVERY == 0
    for run in RUNS:
        summary = read_summary(out / run)
        assert summary["finished"] and summary["env_steps"] == STEPS
        steps = [e["env_steps"] for e in map(json.loads, (out / run / EVALUATIONS).read_text().splitlines())]
        assert steps == list(range(200, STEPS + 1, 200)), f"{run}: evaluations lost or repeated across the kill"

    results = write_report(out)
    assert {Path(p).name for p in results["written"]} == {REPORT_MD, REPORT_JSON, REPORT_RUNS, "curves.png",
                                                          "curves.svg", "values.png", "values.svg"}
    table = (out / REPORT / REPORT_MD).read_text()
    reported = {(c["weighting"]): c for c in json.loads((out / REPORT / REPORT_JSON).read_text())["cells"]}
    assert set(reported) == {"rswa", "averaged"}
    for weighting, cell in reported.items():
        finals, aucs = [], []
        for seed in (0, 1):  # recomputed here from the raw files, independently of the report code
            evals = read_jsonl(out / f"InvertedPendulum-v5/td3-{weighting}/seed{seed}" / EVALUATIONS)
            x, y = np.array([e["env_steps"] for e in evals], float), np.array([e["return"] for e in evals])
            finals.append(y[-1])
            aucs.append(np.trapezoid(y, x) / (x[-1] - x[0]))
        assert cell["seeds"] == [0, 1]
        assert cell["final_mean"] == pytest.approx(np.mean(finals))
        assert cell["final_std"] == pytest.approx(np.std(finals, ddof=1))
        assert cell["auc_mean"] == pytest.approx(np.mean(aucs))
        assert cell["auc_std"] == pytest.approx(np.std(aucs, ddof=1))
        assert cell["final_iqm"] == pytest.approx(np.mean(finals)), "the IQM of 2 seeds is their mean"
        assert f"| {cell['label']} | 0, 1 | {np.mean(finals):.1f} ± {np.std(finals, ddof=1):.1f} | " in table
        assert f"| {np.mean(aucs):.1f} ± {np.std(aucs, ddof=1):.1f} | " in table
    (pair,) = json.loads((out / REPORT / REPORT_JSON).read_text())["comparisons"]
    a, b = reported["rswa"]["final"], reported["averaged"]["final"]
    wins = sum((x > y) + 0.5 * (x == y) for x in a for y in b) / (len(a) * len(b))
    assert pair["final"]["p_improvement"] == pytest.approx(wins)
    assert "Each method has 2 seeds here" in table and "2,000 resamples" in table


def test_rliable_intervals_cover_what_they_estimate():
    rng = np.random.default_rng(0)
    # The IQM of normal scores is their mean; its 95% interval holds the true mean most of the time
    # (a percentile bootstrap of 10 seeds under-covers a little).
    covered = sum(lo < 5.0 < hi for lo, hi in (iqm_interval(rng.normal(5.0, 1.0, 10), resamples=300, seed=i)[1:]
                                                for i in range(60)))
    assert covered >= 48  # every draw is seeded: the count is the same on every run
    p, lo, hi = improvement_interval(rng.normal(5.0, 1.0, 10), rng.normal(2.0, 1.0, 10), resamples=500)
    assert p > 0.9 and lo > 0.5
    p, lo, hi = improvement_interval([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], resamples=500)
    assert p == 0.5 and lo < 0.5 < hi
    assert improvement_interval([1.0, 2.0, 3.0], [2.0, 3.0, 4.0], resamples=500)[0] == pytest.approx(2 / 9)


def test_rliable_intervals_repeat_exactly_and_leave_numpys_generator_alone():
    scores = [110.0, 93.0, 140.0, 105.0, 100.0]
    np.random.seed(123)
    expected_next = np.random.random()
    np.random.seed(123)
    first = [iqm_interval(scores, resamples=200), improvement_interval(scores, scores[::-1], resamples=200)]
    assert np.random.random() == expected_next
    for _ in range(5):
        assert [iqm_interval(scores, resamples=200), improvement_interval(scores, scores[::-1], resamples=200)] == first


def test_area_under_curve_is_the_trapezoidal_mean():
    assert area_under_curve([0, 10, 20], [0.0, 10.0, 10.0]) == pytest.approx(7.5)
    assert area_under_curve([5], [3.0]) == 3.0


@pytest.mark.parametrize("change, message", [
    ({"grid": {"env": ["Hopper-v5"], "algo": ["td3"], "weighting": ["magic"], "seed": [0]}}, "weighting"),
    ({"grid": {"env": ["Hopper-v5"], "algo": ["td3"], "weighting": ["rswa"]}}, "grid needs seed"),
    ({"sett": {}}, "unknown keys"),
    ({"set": {"total_env_steps": -5}}, "total_env_steps"),
])
@pytest.mark.process  # the CLI in its own process
def test_bad_spec_is_refused_before_anything_runs(tmp_path, change, message):
    spec_path = tmp_path / "bad.yaml"
    spec_path.write_text(yaml.safe_dump({**SPEC, **change}))
    with pytest.raises(ConfigError, match=message):
        load_spec(str(spec_path))
    run = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "experiment", str(spec_path), "--out",
                          str(tmp_path / "exp")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and message in run.stderr and not (tmp_path / "exp").exists()


def test_shipped_specs_load():
    from rswa_runner.experiment import SPEC_DIR

    names = sorted(p.stem for p in SPEC_DIR.glob("*.yaml"))
    assert {"paper-fig1-td3", "small-td3-mujoco"} <= set(names)
    for name in names:
        assert cells(load_spec(name))


def synthetic_run(path: Path, curve: list[tuple[int, float, float]], stopped: bool = False, **settings) -> Path:
    """A finished run directory with the given evaluations (env steps, return, CPU s), as a run writes it;
    its wall seconds are three times its CPU seconds, as on a machine it shared."""
    from rswa_core.config import load_config
    from rswa_core.run.run_dir import new_run_dir

    over = {"algo": "td3", "total_env_steps": 10_000}
    for key, value in settings.items():
        node = over
        *parents, leaf = key.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    new_run_dir(path, load_config("default", over))
    (path / EVALUATIONS).write_text("".join(
        json.dumps({"env_steps": s, "return": r, "episodes": 5, "update_step": s, "wall_s": 3 * c, "cpu_s": c})
        + "\n" for s, r, c in curve))
    target = {"threshold": 900.0, "return": curve[-1][1], "env_steps": curve[-1][0], "update_step": curve[-1][0],
              "wall_s": 3 * curve[-1][2]} if stopped else None
    (path / SUMMARY).write_text(json.dumps({"finished": True, "stopped_at_target": target}))
    return path


def test_the_report_times_every_seed_to_the_threshold_and_counts_those_that_never_reached(tmp_path):
    exp = tmp_path / "exp"
    (exp / EXPERIMENT_SPEC).parent.mkdir(parents=True)
    (exp / EXPERIMENT_SPEC).write_text(yaml.safe_dump({"name": "timed", "threshold": 900, "reference": "rswa"}))
    # TD3+RSWA reaches 900 at 3k and 5k env steps and never in its third seed; TD3 at 2k, 2k, 4k.
    rswa = [[(1000, 10.0, 4.0), (3000, 950.0, 12.0)], [(1000, 10.0, 4.0), (3000, 500.0, 12.0), (5000, 920.0, 20.0)],
            [(1000, 10.0, 4.0), (5000, 300.0, 20.0), (10000, 800.0, 40.0)]]
    plain = [[(1000, 10.0, 2.0), (2000, 1000.0, 4.0)], [(1000, 10.0, 2.0), (2000, 990.0, 4.5)],
             [(2000, 100.0, 5.0), (4000, 905.0, 9.0)]]
    for seed, curve in enumerate(rswa):
        synthetic_run(exp / f"rswa{seed}", curve, stopped=curve[-1][1] >= 900, seed=seed)
    for seed, curve in enumerate(plain):
        synthetic_run(exp / f"plain{seed}", curve, stopped=True, seed=seed, ensemble__weighting="none", ensemble__k=1)
    synthetic_run(exp / "extra", plain[0], stopped=True, seed=3, ensemble__weighting="none", ensemble__k=1)

    results = write_report(exp, resamples=500)
    cells = {c["label"]: c for c in results["cells"]}
    assert set(cells) == {"TD3+RSWA", "TD3"}
    timed = cells["TD3+RSWA"]["time_to_threshold"]
    assert (timed["reached"], timed["seeds"], timed["env_steps"]) == (2, 3, [3000, 5000, None])
    assert timed["median_env_steps"] == 5000 and timed["median_cpu_s"] == 20.0
    assert timed["cpu_s"] == [12.0, 20.0, None], "the time is CPU seconds, not the shared machine's wall"
    assert cells["TD3"]["time_to_threshold"]["env_steps"] == [2000, 2000, 4000, 2000]
    (pair,) = results["comparisons"]
    # TD3+RSWA is sooner only in its 3k seed against TD3's 4k one: 1 of 12 pairs.
    assert pair["sooner"]["p_improvement"] == pytest.approx(1 / 12)
    table = (exp / REPORT / REPORT_MD).read_text()
    assert "| TD3+RSWA | 2/3 | 5k | 3k, 5k, never | 20 | 12, 20, never |" in table
    assert "| TD3 | 4/4 | 2k | 2k, 2k, 4k, 2k |" in table
    assert "Each method has 3 to 4 seeds here" in table and "500 resamples" in table
    assert "6 runs stopped at their stop_at_return" in table
    assert (exp / REPORT / "time_to_threshold.png").exists()


@pytest.mark.process
def test_a_cell_process_refuses_what_is_not_a_run_directory_in_one_line(tmp_path):
    from rswa_runner import local

    done = subprocess.run(local.command(tmp_path / "missing", 1000), capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [f"python -m rswa_runner.local: {tmp_path / 'missing'} is not a "
                                                f"run directory (no {CONFIG})"]


@pytest.mark.process
def test_a_report_and_its_curves_need_no_ros(tmp_path):
    """rswa_analysis reads run directories only: with rclpy, the messages and rswa_ros unimportable,
    a report of two methods and its figure are still written."""
    exp = tmp_path / "exp"
    for seed in (0, 1):
        synthetic_run(exp / f"rswa{seed}", [(1000, 10.0, 4.0), (2000, 500.0 + seed, 8.0)], seed=seed)
        synthetic_run(exp / f"plain{seed}", [(1000, 20.0, 2.0), (2000, 400.0 + seed, 4.0)], seed=seed,
                      ensemble__weighting="none", ensemble__k=1)
    code = ("import sys\n"
            "for name in ('rclpy', 'rswa_msgs', 'rswa_ros', 'rswa_recorder', 'rswa_tools'):\n"
            "    sys.modules[name] = None  # any import of it fails\n"
            "from pathlib import Path\n"
            "from rswa_analysis.report import write_report\n"
            "results = write_report(Path(sys.argv[1]), resamples=100)\n"
            "print(sorted(c['label'] for c in results['cells']))\n")
    done = subprocess.run([sys.executable, "-c", code, str(exp)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "['TD3', 'TD3+RSWA']"
    assert (exp / REPORT / "curves.png").read_bytes()[:4] == b"\x89PNG"


def test_labels_name_what_differs_between_runs():
    from rswa_core.config import load_config, to_dict
    from rswa_analysis.labels import run_labels

    def config(**over):
        return to_dict(load_config("default", {"algo": "td3", **over}))

    sweep = [config(), config(network={"hidden": [128, 128]}), config(td3={"batch_size": 128}), config(algo="sac"),
             config(ensemble={"weighting": "none", "k": 1}), config(ensemble={"k": 10})]
    assert run_labels(sweep) == ["TD3+RSWA", "TD3+RSWA hidden=128x128", "TD3+RSWA batch_size=128", "SAC+RSWA", "TD3",
                                 "TD3+RSWA K=10"]
    grid = [config(network={"hidden": h}, td3={"batch_size": b}) for h in ([64, 64], [128, 128]) for b in (64, 128)]
    assert run_labels(grid) == ["TD3+RSWA hidden=64x64 batch_size=64", "TD3+RSWA hidden=64x64 batch_size=128",
                                "TD3+RSWA hidden=128x128 batch_size=64", "TD3+RSWA hidden=128x128 batch_size=128"]
    assert run_labels([config(seed=0), config(seed=1)]) == ["TD3+RSWA", "TD3+RSWA"], "seeds are not methods"


def test_a_spec_crosses_and_varies_any_config_key(tmp_path):
    from rswa_runner.experiment import cell_config

    spec_path = tmp_path / "sweep.yaml"
    spec_path.write_text(yaml.safe_dump({
        "name": "sweep", "config": "default", "set": {"algo": "td3", "total_env_steps": 2000, "td3.batch_size": 256},
        "grid": {"seed": [0, 1], "network.hidden": [[64, 64]]},
        "vary": {"td3.batch_size": [128], "learning rates": [{"td3.actor_lr": 1e-3, "td3.critic_lr": 1e-3}],
                 "weighting": ["none"]},
        "threshold": {"InvertedPendulum-v5": 950}}))
    spec = load_spec(str(spec_path))
    grid = cells(spec)
    assert len(grid) == 2 * 4 and spec.threshold_for("InvertedPendulum-v5") == 950
    paths = sorted(str(c.path) for c in grid if c.seed == 0)
    assert paths == ["InvertedPendulum-v5/td3-none/network.hidden=64x64/seed0",
                     "InvertedPendulum-v5/td3-rswa/network.hidden=64x64,td3.actor_lr=0.001,td3.critic_lr=0.001/seed0",
                     "InvertedPendulum-v5/td3-rswa/network.hidden=64x64,td3.batch_size=128/seed0",
                     "InvertedPendulum-v5/td3-rswa/network.hidden=64x64/seed0"]
    configs = {str(c.path): cell_config(spec, c) for c in grid if c.seed == 1}
    lr = configs["InvertedPendulum-v5/td3-rswa/network.hidden=64x64,td3.actor_lr=0.001,td3.critic_lr=0.001/seed1"]
    assert (lr.td3.actor_lr, lr.td3.critic_lr, lr.td3.batch_size) == (1e-3, 1e-3, 256)
    assert (lr.network.hidden, lr.seed) == ([64, 64], 1)
    plain = configs["InvertedPendulum-v5/td3-none/network.hidden=64x64/seed1"]
    assert (plain.ensemble.weighting, plain.ensemble.k) == ("none", 1)


@pytest.mark.parametrize("change, message", [
    ({"vary": {"network.hidden": [[64, 64]]}, "grid": {"seed": [0], "network.hidden": [[32, 32]]}},
     "network.hidden is in both grid and vary"),
    ({"vary": {"td3.nonsense": [1]}}, "unknown config key td3.nonsense"),
    ({"vary": {"ensemble.k": [5]}}, "are the same run"),  # the default config's K
    ({"threshold": "high"}, "threshold must be a number"),
    ({"grid": {"env": ["Hopper-v5"]}}, "grid needs seed"),
])
def test_a_bad_sweep_is_refused_with_one_line(tmp_path, change, message):
    spec_path = tmp_path / "bad.yaml"
    spec_path.write_text(yaml.safe_dump({"name": "bad", "config": "default", "set": {"algo": "td3"},
                                         "grid": {"seed": [0]}, **change}))
    with pytest.raises(ConfigError, match=message):
        load_spec(str(spec_path))


def test_critic_diagnostics_read_the_k_critics_of_stats_records():
    from rswa_analysis.records import critic_diagnostics

    # Critic 2 always has the largest |TD error| and gets weight 0.4; the errors spread by 10%.
    records = [{"critic_td_errors": [1.0, 0.9, 1.1 + 0.01 * i, 1.0, 0.9], "critic_weights": [0.1, 0.2, 0.4, 0.2, 0.1]}
               for i in range(10)] + [{"update_step": 5}]  # a record before any update has no critics
    d = critic_diagnostics(records, from_fraction=0.0)
    assert (d["records"], d["k"], d["same_worst_critic"], d["weight_of_worst_critic"]) == (10, 5, 1.0, 0.4)
    errors = np.array([r["critic_td_errors"] for r in records[:10]])
    assert d["td_error_spread"] == pytest.approx(np.mean(errors.std(1) / errors.mean(1)))
    assert critic_diagnostics([{"critic_td_errors": [1.0], "critic_weights": [1.0]}] * 5) is None, "K=1: no ensemble"


def test_the_paper_scale_ppo_spec_pairs_each_seed_on_the_recipe():
    """paper-ppo-1m: 20 cells, each seed's plain and RSWA cells side by side (a stopped grid leaves
    paired seeds), Walker2d before Hopper, RSWA with the paper's K=100, each cell 1M env steps on one
    thread with CleanRL's recipe."""
    from rswa_core.config import load_config
    from rswa_runner.experiment import cell_config

    spec = load_spec("paper-ppo-1m")
    grid = cells(spec)
    assert len(grid) == 20 and [c.weighting for c in grid] == ["none", "rswa"] * 10
    assert [c.env for c in grid] == ["Walker2d-v5"] * 10 + ["Hopper-v5"] * 10
    assert [c.seed for c in grid[:4]] == [0, 0, 1, 1]
    for cell in grid:
        cfg = cell_config(spec, cell)
        assert cfg.total_env_steps == 1_000_000 and cfg.threads == 1 and cfg.network.hidden == [64, 64]
        assert cfg.ensemble.k == (100 if cell.weighting == "rswa" else 1)
        assert cfg.ppo.normalize_obs and cfg.ppo.normalize_rewards and cfg.ppo.anneal_lr
    assert spec.checkpoint_every % load_config("ppo-none").ppo.rollout_steps == 0  # checkpoints fall between rollouts


def test_recorded_runs_keep_their_keys_when_a_config_field_is_added():
    """paper-ppo-1m's cells predate ppo.value_targets. A record without the field, read today, takes
    the field's default, and its key is what it was; a departure from the default is a new key. So the
    own-target grid finds its plain PPO cells among those records, and runs only its new ones."""
    from rswa_analysis.records import config_key, read_records
    from rswa_core.config import TrainConfig, from_dict, merge, to_dict

    recorded = ROOT / "docs/results/paper-ppo-1m"
    raw = json.loads((recorded / REPORT_RUNS).read_text())["runs"][0]["config"]
    raw["ppo"].pop("value_targets", None)  # as the cells were recorded, before the field existed
    today = to_dict(from_dict(TrainConfig, raw))
    assert today["ppo"]["value_targets"] == "shared" and config_key(today) == config_key(raw)
    assert config_key(merge(today, {"ppo": {"value_targets": "own"}})) != config_key(raw)

    spec = load_spec("paper-ppo-1m-own-targets")
    keys = {config_key(r.config) for r in read_records(recorded, yaml.safe_load(
        (ROOT / "src/rswa_runner/rswa_runner/experiments/paper-ppo-1m-own-targets.yaml").read_text()))}
    found = [c for c in cells(spec) if config_key(to_dict(cell_config(spec, c))) in keys]
    assert [(c.env, c.weighting, c.seed) for c in found] == [("Walker2d-v5", "none", s) for s in range(5)]
    own = [cell_config(spec, c) for c in cells(spec) if c.weighting == "rswa"]
    assert len(own) == 10 and all(cfg.ppo.value_targets == "own" and cfg.ensemble.k == 100 for cfg in own)


def test_stop_at_return_keeps_its_name_and_records_written_before_read_the_same(tmp_path):
    """The evaluation that met stop_at_return is `stop_at_return_met` in the summary, the checkpoint
    and a report's runs.json. Summaries (stopped_at_target), checkpoints (reached_target) and
    runs.json records written under the older names, with a threshold, read as today's; a run that
    met none holds null, never NaN."""
    from rswa_analysis.records import from_record, run_record
    from rswa_core.run.run_dir import stop_at_return_met, summary_line

    met = {"stop_at_return": 900.0, "return": 950.5, "env_steps": 4000, "update_step": 3000, "wall_s": 12.0}
    old = {"threshold": 900.0, **{k: v for k, v in met.items() if k != "stop_at_return"}}
    for record in ({"stop_at_return_met": met}, {"stopped_at_target": old}, {"reached_target": old}):
        assert stop_at_return_met(record) == met and list(stop_at_return_met(record)) == list(met)
    assert stop_at_return_met({"stopped_at_target": None}) is None and stop_at_return_met({}) is None
    line = summary_line({"stopped_at_target": old, "env_steps": 4000, "update_step": 3000, "wall_s": 12.0,
                         "eval_return": 950.5, "finished": True})
    assert line.startswith("reached stop_at_return 900 (eval return 950.5)"), line
    recorded = json.loads((ROOT / "docs/results/ip-td3-weightings" / REPORT_RUNS).read_text())["runs"]
    old_records = [r for r in recorded if "stopped_at_target" in r]
    assert old_records, "a runs.json written under the older name"
    for raw in old_records:
        run = from_record(raw, tmp_path)
        assert run.stop_at_return_met == stop_at_return_met(raw)
        again = run_record(run)
        assert "stopped_at_target" not in again and again["stop_at_return_met"] == run.stop_at_return_met
    assert any(r["stopped_at_target"] for r in old_records), "one of them met its target"


def test_a_report_takes_only_the_recorded_runs_its_spec_plans(tmp_path):
    """The own-target grid's report over paper-ppo-1m's records: its 5 plain Walker2d runs join,
    the shared-target RSWA and Hopper runs (not this spec's) stay out, and the verdict waits for the
    RSWA cells it plans."""
    from rswa_runner.experiment import planned_runs

    exp = tmp_path / "exp"
    exp.mkdir()
    spec_text = (ROOT / "src/rswa_runner/rswa_runner/experiments/paper-ppo-1m-own-targets.yaml").read_text()
    (exp / EXPERIMENT_SPEC).write_text(spec_text)
    results = write_report(exp, figure=False, resamples=100, recorded=ROOT / "docs/results/paper-ppo-1m",
                           planned=planned_runs(exp))
    assert [(c["env"], c["weighting"], c["seeds"]) for c in results["cells"]] == [("Walker2d-v5", "none",
                                                                                   [0, 1, 2, 3, 4])]
    assert results["recorded"] == 5 and results["not_started"] == 15
    assert [(v["env"], v["verdict"], v["reference_seeds"], v["baseline_seeds"]) for v in results["verdicts"]] == [
        ("Ant-v5", "not yet measured", {"finished": 0, "all": 5}, {"finished": 0, "all": 5}),
        ("Walker2d-v5", "not yet measured", {"finished": 0, "all": 5}, {"finished": 5, "all": 5})]


def test_the_verdict_table_says_supported_not_supported_or_not_yet_measured(tmp_path):
    """Synthetic run directories: RSWA far above plain TD3 on one env (supported), level with it on
    another (not supported), a plain seed unfinished on a third (not yet measured); the cost per
    1M env steps from summary.json; plain TD3's training return held to a published table."""
    out = tmp_path / "exp"
    finals = {"InvertedPendulum-v5": ({"rswa": 900, "none": 100}, False),
              "Hopper-v5": ({"rswa": 500, "none": 500}, False), "Walker2d-v5": ({"rswa": 900, "none": 100}, True)}
    for env, (levels, one_unfinished) in finals.items():
        for weighting, level in levels.items():
            for seed in range(3):
                run = synthetic_run(out / env / weighting / f"seed{seed}",
                                    [(5000, level / 2, 1.0), (10_000, level + seed, 2.0)], env=env, seed=seed,
                                    ensemble__weighting=weighting, ensemble__k=1 if weighting == "none" else 3)
                finished = not (one_unfinished and weighting == "none" and seed == 2)
                (run / SUMMARY).write_text(json.dumps({"finished": finished, "stopped_at_target": None,
                                                       "cpu_s": 100.0 * (2 if weighting == "rswa" else 1),
                                                       "update_step": 5000, "env_steps": 10_000}))
                (run / EPISODES).write_text("".join(
                    json.dumps({"env_steps": i, "return": 0.0 if i < 50 else 400.0 + seed}) + "\n"
                    for i in range(150)))
    (out / EXPERIMENT_SPEC).write_text(yaml.safe_dump({
        "name": "synthetic", "reference": "rswa",
        "published": {"source": "a table", "method": "none", "scores": {"Hopper-v5": [450.0, 100.0],
                                                                        "Walker2d-v5": [100.0, 1.0]}}}))
    results = write_report(out, resamples=200)
    assert {"profile.png", "curves.png"} <= {Path(p).name for p in results["written"]}
    verdicts = {v["env"]: v for v in results["verdicts"]}
    assert verdicts["InvertedPendulum-v5"]["verdict"] == "supported"
    assert verdicts["Hopper-v5"]["verdict"] == "not supported"
    walker = verdicts["Walker2d-v5"]
    assert walker["verdict"] == "not yet measured"
    assert walker["baseline_seeds"] == {"finished": 2, "all": 3} and walker["reference_seeds"]["finished"] == 3
    cost = verdicts["Hopper-v5"]["reference_cell"]["cost"]
    assert cost == {"cpu_s_per_1m_env_steps": pytest.approx(20_000), "updates_per_cpu_s": pytest.approx(25.0)}
    assert verdicts["Hopper-v5"]["baseline_cell"]["cost"]["cpu_s_per_1m_env_steps"] == pytest.approx(10_000)
    parity = {p["env"]: p for p in results["parity"]}
    # the last 100 of 150 training episodes: 400 + seed, so 401 over seeds 0-2
    assert parity["Hopper-v5"]["training_return"][0] == pytest.approx(401.0)
    assert parity["Hopper-v5"]["versus"] == "within"
    assert parity["Walker2d-v5"]["seeds"] == 2 and parity["Walker2d-v5"]["versus"] == "above"
    text = (out / REPORT / REPORT_MD).read_text()
    assert "| Walker2d-v5 | rswa vs none | **not yet measured** | 3/3 vs 2/3 |" in text
    assert "| 20000 vs 10000 | 25.0 vs 50.0 |" in text
    assert "| Hopper-v5 | none | 3 | 401.0 ± 1.0 |" in text


def test_a_verdict_waits_for_every_run_its_spec_plans_also_those_not_started(tmp_path):
    """A grid of 3 seeds of which only seeds 0 and 1 have run directories (a grid cut short, or
    continued elsewhere): the seeds its spec plans count, so the verdict waits, where the run
    directories alone would have decided it on 2 seeds."""
    from rswa_runner.experiment import planned_runs

    exp = tmp_path / "exp"
    exp.mkdir()
    spec = {**SPEC, "grid": {**SPEC["grid"], "seed": [0, 1, 2]}}
    (exp / EXPERIMENT_SPEC).write_text(yaml.safe_dump(spec))
    loaded = load_spec(str(exp / EXPERIMENT_SPEC))
    for cell in cells(loaded):
        if cell.seed < 2:
            run = exp / cell.path
            new_run_dir(run, cell_config(loaded, cell))
            level = 900.0 if cell.weighting == "rswa" else 100.0
            (run / EVALUATIONS).write_text("".join(json.dumps({"env_steps": s, "return": level + cell.seed,
                                                               "episodes": 2, "update_step": s, "wall_s": 1.0}) + "\n"
                                                   for s in (500, 1000)))
            (run / SUMMARY).write_text(json.dumps({"finished": True, "stopped_at_target": None}))
    planned = planned_runs(exp)
    assert len(planned) == 6
    decided = write_report(exp, tmp_path / "without", figure=False, resamples=200)
    assert decided["verdicts"][0]["verdict"] == "supported", "2 seeds each, all finished, far apart"
    waiting = write_report(exp, tmp_path / "with", figure=False, resamples=200, planned=planned)
    (verdict,) = waiting["verdicts"]
    assert verdict["verdict"] == "not yet measured"
    assert verdict["reference_seeds"] == verdict["baseline_seeds"] == {"finished": 2, "all": 3}
    assert waiting["not_started"] == 2 and len(waiting["unfinished"]) == 2
    waiting_text = (tmp_path / "with" / REPORT_MD).read_text()
    assert "Left out, not finished: 2 runs, 2 of them not started." in waiting_text
    # P(final higher) is 1.00 [1.00, 1.00] on the 2 seeds of each: every pair goes one way, so every
    # resample agrees, and the interval says nothing. No star until every planned seed has finished.
    row = next(line for line in waiting_text.splitlines() if line.startswith("| InvertedPendulum-v5 | TD3+RSWA vs"))
    assert "1.00 [1.00, 1.00]" in row and "*" not in row
    decided_text = (tmp_path / "without" / REPORT_MD).read_text()
    assert "1.00 [1.00, 1.00] *" in decided_text  # without the spec's plan, the 2 seeds are all there are


def test_the_smallest_callable_p_is_the_least_that_clears_half_over_every_order_of_the_seeds():
    """3 seeds against 3: P = 7/9 cannot clear 0.5 whatever the order, 8/9 can; 2 against 2 only a
    clean sweep, whose interval is a point. (5 against 5, at the report's 2,000 resamples: 0.84
    [0.52, 1.00].)"""
    from rswa_analysis.statistics import improvement_interval, smallest_callable_p

    p, lo, hi = smallest_callable_p(3, 3, 200)
    assert p == pytest.approx(8 / 9) and lo > 0.5
    sevens = [(x, [v for v in range(6) if v not in x]) for x in itertools.combinations(range(6), 3)
              if sum(a > b for a in x for b in range(6) if b not in x) == 7]
    assert sevens and all(improvement_interval(x, y, 200)[1] <= 0.5 for x, y in sevens)
    assert smallest_callable_p(2, 2, 200) == [1.0, 1.0, 1.0]


def test_runs_json_keeps_each_runs_source_within_its_experiment(tmp_path):
    from rswa_analysis.records import source_within

    exp = tmp_path / "exp"
    synthetic_run(exp / "InvertedPendulum-v5" / "td3-rswa" / "seed0", [(1000, 10.0, 1.0)])
    write_report(exp, figure=False, resamples=100)
    (record,) = json.loads((exp / REPORT / REPORT_RUNS).read_text())["runs"]
    assert record["source"] == "InvertedPendulum-v5/td3-rswa/seed0"
    # A record from another machine's experiment directory keeps the cell's path within it.
    old = Path("/work/ppo-grid/runs/paper-ppo-1m/Walker2d-v5/ppo-none/seed0")
    assert source_within(old, Path("runs/paper-ppo-1m")) == Path("Walker2d-v5/ppo-none/seed0")


def test_a_spec_holds_a_method_to_several_published_tables_of_evaluations(tmp_path):
    """Two published tables of evaluation returns (learning curves' points at the budget): the
    final evaluation's mean over seeds is held to each, in a table per source."""
    out = tmp_path / "exp"
    for seed in range(3):
        synthetic_run(out / f"seed{seed}", [(5000, 100.0, 1.0), (10_000, 300.0 + 10 * seed, 2.0)], seed=seed,
                      ensemble__weighting="none", ensemble__k=1)
    tables = [{"source": "low", "method": "none", "metric": "evaluation", "scores": {"InvertedPendulum-v5": [200, 50]}},
              {"source": "high", "method": "none", "metric": "evaluation",
               "scores": {"InvertedPendulum-v5": [320, 20]}}]
    (out / EXPERIMENT_SPEC).write_text(yaml.safe_dump({"name": "synthetic", "published": tables}))
    results = write_report(out, figure=False, resamples=100)
    assert [(p["source"], p["versus"]) for p in results["parity"]] == [("low", "above"), ("high", "within")]
    text = (out / REPORT / REPORT_MD).read_text()
    assert text.count("## Against the published table") == 2
    assert "| InvertedPendulum-v5 | none | 3 | - | 310.0 ± 10.0 | 200.0 ± 50.0 | above |" in text
    with pytest.raises(ConfigError, match="published must be"):
        load_spec(str(_spec_file(tmp_path, {**SPEC, "published": [{**tables[0], "metric": "best"}]})))


def _spec_file(tmp_path: Path, spec: dict) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_the_verdict_sets_the_clip_rates_of_both_arms_side_by_side(tmp_path):
    """PPO's stats records carry grad_clip_rate: the report takes their second half's mean per run,
    its cells the mean over seeds, and the verdict row marks rates more than 2x apart."""
    out = tmp_path / "exp"
    for weighting, rate, level in (("rswa", 0.6, 900), ("none", 0.2, 100)):
        for seed in range(2):
            run = synthetic_run(out / weighting / f"seed{seed}", [(5000, level, 1.0), (10_000, level + seed, 2.0)],
                                seed=seed, algo="ppo", ensemble__weighting=weighting,
                                ensemble__k=1 if weighting == "none" else 3)
            (run / "stats.jsonl").write_text("".join(json.dumps(
                {"grad_clip_rate": 1.0 if i < 2 else rate, "value_diversity": 0.0 if weighting == "none" else 0.1})
                + "\n" for i in range(4)))  # the first half (1.0) is left out
    results = write_report(out, figure=False, resamples=100)
    by_label = {c["weighting"]: c for c in results["cells"]}
    assert by_label["rswa"]["updates"] == {"grad_clip_rate": pytest.approx(0.6), "value_diversity": pytest.approx(0.1),
                                           "seeds": 2}
    text = (out / REPORT / REPORT_MD).read_text()
    assert "| 0.60 vs 0.20 (differ) |" in text
    assert "| PPO+RSWA | 2 | 0.600 | 0.1000 |" in text


def test_the_report_names_the_machines_its_runs_trained_on(tmp_path):
    """CPU seconds compare only on one machine: the report counts the runs of each machine that
    trained them (a resumed run for each of its machines) and those from before runs named theirs,
    and runs.json keeps them."""
    exp = tmp_path / "exp"
    old = {"cpu": "AMD EPYC (family 23, model 1)", "vector_extensions": ["avx", "avx2", "fma"], "cores": 2}
    new = {"cpu": "AMD EPYC (family 25, model 1)", "vector_extensions": ["avx", "avx2", "fma"], "cores": 2}
    for seed, machines in enumerate([[new], [old, new], None]):
        run = synthetic_run(exp / f"run{seed}", [(1000, 10.0, 1.0), (2000, 20.0 + seed, 2.0)], seed=seed)
        summary = {"finished": True, "stopped_at_target": None, **({"machines": machines} if machines else {})}
        (run / SUMMARY).write_text(json.dumps(summary))
    results = write_report(exp, figure=False, resamples=100)
    assert results["machines"] == [
        {"machine": "AMD EPYC (family 23, model 1) (avx, avx2, fma, 2 cores)", "runs": 1},
        {"machine": "AMD EPYC (family 25, model 1) (avx, avx2, fma, 2 cores)", "runs": 2},
        {"machine": None, "runs": 1}]
    text = (exp / REPORT / REPORT_MD).read_text()
    assert "AMD EPYC (family 25, model 1) (avx, avx2, fma, 2 cores): 2 runs; not recorded" in text
    kept = json.loads((exp / REPORT / REPORT_RUNS).read_text())["runs"]
    assert [r["machines"] for r in kept] == [[new], [old, new], []]


def test_a_sweep_gets_a_verdict_per_cell_against_its_base_and_waits_for_every_run(tmp_path):
    """The shape of halfcheetah-td3-100k: plain TD3, RSWA (the base) and RSWA with 2x128 critics
    (a varied cell), 3 seeds each. Each other cell gets its own row against the base; while one run
    has not finished, every row of the env is not yet measured."""
    out = tmp_path / "exp"
    methods = {"td3-none": (100, {"ensemble__weighting": "none", "ensemble__k": 1}),
               "td3-rswa": (900, {"ensemble__weighting": "rswa", "ensemble__k": 5}),
               "td3-rswa-small": (500, {"ensemble__weighting": "rswa", "ensemble__k": 5,
                                        "network__hidden": [128, 128]})}
    for name, (level, settings) in methods.items():
        for seed in range(3):
            synthetic_run(out / "HalfCheetah-v5" / name / f"seed{seed}",
                          [(5000, level / 2, 1.0), (10_000, level + seed, 2.0)], env="HalfCheetah-v5", seed=seed,
                          **settings)
    (out / EXPERIMENT_SPEC).write_text(yaml.safe_dump({"name": "sweep", "reference": "rswa"}))
    rows = {v["baseline"]: v for v in write_report(out, resamples=200, figure=False)["verdicts"]}
    assert set(rows) == {"TD3", "TD3+RSWA hidden=128x128"} and {v["reference"] for v in rows.values()} == {"TD3+RSWA"}
    assert rows["TD3"]["verdict"] == "supported" and rows["TD3+RSWA hidden=128x128"]["verdict"] == "supported"
    assert rows["TD3"]["baseline_seeds"] == {"finished": 3, "all": 3}
    summary = out / "HalfCheetah-v5" / "td3-none" / "seed2" / SUMMARY
    summary.write_text(json.dumps({"finished": False, "stopped_at_target": None}))
    rows = write_report(out, resamples=200, figure=False)["verdicts"]
    assert {v["verdict"] for v in rows} == {"not yet measured"} and rows[0]["pending_runs"] == 1
    rows = {v["baseline"]: v for v in rows}  # each side counts its own cell's seeds
    assert rows["TD3"]["baseline_seeds"] == {"finished": 2, "all": 3}
    assert rows["TD3"]["reference_seeds"] == rows["TD3+RSWA hidden=128x128"]["baseline_seeds"] == {"finished": 3,
                                                                                                  "all": 3}


def test_a_run_that_stops_at_its_target_gets_the_auc_of_one_that_holds_it_to_the_budget(tmp_path):
    """The same climb to 900 at 4k env steps; one run stops there, the other runs on at 900 to its
    10k budget. Both get the same AUC, and a run that solves sooner gets the higher one."""
    from rswa_analysis.records import load_runs

    climb = [(1000, 100.0, 1.0), (2000, 300.0, 2.0), (3000, 600.0, 3.0), (4000, 900.0, 4.0)]
    synthetic_run(tmp_path / "stopped", climb, stopped=True)
    synthetic_run(tmp_path / "ran-on", climb + [(s, 900.0, s / 1000) for s in range(5000, 10_001, 1000)])
    synthetic_run(tmp_path / "sooner", [(1000, 100.0, 1.0), (2000, 900.0, 2.0)], stopped=True)
    runs = {r.path.name: r for r in load_runs(tmp_path)}
    assert runs["stopped"].auc == pytest.approx(runs["ran-on"].auc)
    assert runs["sooner"].auc > runs["stopped"].auc
    assert area_under_curve([0, 10], [0.0, 10.0], horizon=20) == pytest.approx(7.5)


def test_a_report_keeps_its_runs_so_a_grid_goes_on_where_their_directories_are_gone(tmp_path):
    """The report's runs.json stands for finished runs: a later report over a new experiment
    directory reports them again, and `rswa experiment --recorded` does not run them again."""
    spec = {"name": "kept", "config": "default", "set": {"total_env_steps": 10_000, "algo": "td3"},
            "grid": {"env": ["InvertedPendulum-v5"], "weighting": ["rswa", "none"], "seed": [0, 1]}}
    spec_path, report = tmp_path / "kept.yaml", tmp_path / "report"
    spec_path.write_text(yaml.safe_dump(spec))
    loaded = load_spec(str(spec_path))

    def finished_cells(out: Path, weighting: str, seeds, level: float) -> None:
        (out / EXPERIMENT_SPEC).parent.mkdir(parents=True, exist_ok=True)
        (out / EXPERIMENT_SPEC).write_text(spec_path.read_text())
        for cell in cells(loaded):
            if cell.weighting == weighting and cell.seed in seeds:
                run = out / cell.path
                run.mkdir(parents=True)
                new_run_dir(run, cell_config(loaded, cell))
                (run / EVALUATIONS).write_text("".join(json.dumps(
                    {"env_steps": s, "return": level * s / 10_000 + cell.seed, "wall_s": s / 100}) + "\n"
                    for s in (5000, 10_000)))
                (run / SUMMARY).write_text(json.dumps({"finished": True, "stopped_at_target": None, "cpu_s": 50.0,
                                                       "update_step": 9000, "env_steps": 10_000}))

    finished_cells(tmp_path / "first", "rswa", (0, 1), 900.0)
    before = write_report(tmp_path / "first", report, resamples=200, figure=False)
    assert before["recorded"] == 0 and len(json.loads((report / REPORT_RUNS).read_text())["runs"]) == 2
    # The first directory is gone; another machine finished a plain seed.
    for path in sorted((tmp_path / "first").rglob("*"), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()
    finished_cells(tmp_path / "second", "none", (0,), 100.0)
    alone = write_report(tmp_path / "second", tmp_path / "alone", resamples=200, figure=False)
    assert [c["label"] for c in alone["cells"]] == ["TD3"], "records join a report only when asked"
    after = write_report(tmp_path / "second", report, resamples=200, recorded=report)
    by_label = {c["label"]: c for c in after["cells"]}
    assert after["recorded"] == 2 and by_label["TD3+RSWA"]["final"] == before["cells"][0]["final"] == [900.0, 901.0]
    assert by_label["TD3"]["seeds"] == [0] and len(json.loads((report / REPORT_RUNS).read_text())["runs"]) == 3
    assert (report / "curves.png").exists()

    # The grid's RSWA cells, on a third machine: both recorded, so nothing runs and no run directory is made.
    rswa_only = tmp_path / "rswa-only.yaml"
    rswa_only.write_text(yaml.safe_dump({**spec, "grid": {**spec["grid"], "weighting": ["rswa"]}}))
    lines = []
    assert run_experiment(str(rswa_only), tmp_path / "third", log=lines.append, recorded=report) == 0
    assert sum("not run again" in line for line in lines) == 2 and "2/2 cells finished" in lines[-1]
    assert not list((tmp_path / "third").rglob(SUMMARY))
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**spec, "set": {**spec["set"], "total_env_steps": 20_000}}))
    with pytest.raises(ConfigError, match="made with other settings"):
        run_experiment(str(other), tmp_path / "fourth", log=lines.append, recorded=report)
    (report / REPORT_RUNS).write_text("{not json")
    with pytest.raises(ConfigError, match="not a report's runs"):
        run_experiment(str(rswa_only), tmp_path / "third", log=lines.append, recorded=report)


def test_a_cell_is_done_only_when_its_summary_says_finished(tmp_path):
    """A summary cut short by a kill, or one of a run not finished, never marks a cell done."""
    from rswa_runner.experiment import cell_state
    run = tmp_path / "cell"
    run.mkdir()
    assert cell_state(run) == "new" and read_summary(run, missing={}) == {}
    (run / CHECKPOINT).mkdir(parents=True)
    (run / SUMMARY).write_text('{"finished": tr')  # a write cut short
    assert cell_state(run) == "partial"
    with pytest.raises(json.JSONDecodeError):
        read_summary(run)
    (run / SUMMARY).write_text(json.dumps({"finished": False}))
    assert cell_state(run) == "partial"
    (run / SUMMARY).write_text(json.dumps({"finished": True}))
    assert cell_state(run) == "done" and read_summary(run) == {"finished": True}
