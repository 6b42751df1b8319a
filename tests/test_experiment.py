"""`rswa experiment` and `rswa report`: a real tiny grid (real MuJoCo, real training processes), a
kill in the middle of a cell, the resume, and the report's numbers against the run directories."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import wait_for

from rswa_core.config import ConfigError
from rswa_tools.experiment import load_spec
from rswa_tools.report import area_under_curve, bootstrap_diff_ci, write_report

STEPS, CHECKPOINT_EVERY = 1000, 200
SPEC = {
    "name": "tiny",
    "config": "default",
    "set": {"total_env_steps": STEPS, "warmup_steps": 200, "eval_every": 200, "eval_episodes": 2,
            "network.hidden": [32, 32], "ensemble.k": 3, "td3.batch_size": 64, "threads": 1},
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
    first, second = out / RUNS[0], out / RUNS[1]

    proc = experiment(spec_path, out)
    try:
        # Kill the whole experiment while its second run is between two checkpoints.
        wait_for(lambda: (second / "checkpoints" / "latest").exists(), 300, "the second run's first checkpoint")
        summary = second / "summary.json"  # written with each checkpoint, finished at the end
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
    first_summary = (first / "summary.json").stat().st_mtime_ns
    killed_at = json.loads((second / "progress.json").read_text())["env_steps"]
    assert 0 < killed_at < STEPS

    proc = experiment(spec_path, out)
    output, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, output
    assert "4 cells (1 already finished, 1 to continue from a checkpoint)" in output
    assert (first / "summary.json").stat().st_mtime_ns == first_summary, "a finished cell was rerun"
    assert [line.split(" ", 1)[1] for line in (first / "runner.log").read_text().splitlines()] == [
        "started (local)", f"finished at env step {STEPS} (local)"]
    log = [line.split(" ", 1)[1] for line in (second / "runner.log").read_text().splitlines()]
    assert log[0] == "started (local)" and log[1].startswith("resumed at env step ")
    assert log[-1] == f"finished at env step {STEPS} (local)"
    resumed_at = int(log[1].split()[4])
    assert 0 < resumed_at <= killed_at and resumed_at % CHECKPOINT_EVERY == 0
    for run in RUNS:
        summary = json.loads((out / run / "summary.json").read_text())
        assert summary["finished"] and summary["env_steps"] == STEPS
        steps = [e["env_steps"] for e in map(json.loads, (out / run / "evaluations.jsonl").read_text().splitlines())]
        assert steps == list(range(200, STEPS + 1, 200)), f"{run}: evaluations lost or repeated across the kill"

    results = write_report(out)
    assert {Path(p).name for p in results["written"]} == {"results.md", "results.json", "curves.png", "curves.svg"}
    table = (out / "report" / "results.md").read_text()
    reported = {(c["weighting"]): c for c in json.loads((out / "report" / "results.json").read_text())["cells"]}
    assert set(reported) == {"rswa", "averaged"}
    for weighting, cell in reported.items():
        finals, aucs = [], []
        for seed in (0, 1):  # recomputed here from the raw files, independently of the report code
            evals = [json.loads(line) for line in
                     (out / f"InvertedPendulum-v5/td3-{weighting}/seed{seed}/evaluations.jsonl").read_text().splitlines()]
            x, y = np.array([e["env_steps"] for e in evals], float), np.array([e["return"] for e in evals])
            finals.append(y[-1])
            aucs.append(np.trapezoid(y, x) / (x[-1] - x[0]))
        assert cell["seeds"] == [0, 1]
        assert cell["final_mean"] == pytest.approx(np.mean(finals)) and cell["final_std"] == pytest.approx(np.std(finals, ddof=1))
        assert cell["auc_mean"] == pytest.approx(np.mean(aucs)) and cell["auc_std"] == pytest.approx(np.std(aucs, ddof=1))
        assert f"| {cell['label']} | {np.mean(finals):.1f} ± {np.std(finals, ddof=1):.1f} | " \
               f"{np.mean(aucs):.1f} ± {np.std(aucs, ddof=1):.1f} | 0, 1 |" in table
    (pair,) = json.loads((out / "report" / "results.json").read_text())["comparisons"]
    assert pair["final"]["diff"] == pytest.approx(reported["rswa"]["final_mean"] - reported["averaged"]["final_mean"])


def test_bootstrap_interval_covers_a_known_difference():
    rng = np.random.default_rng(0)
    diff, lo, hi = bootstrap_diff_ci(rng.normal(5.0, 1.0, 40), rng.normal(2.0, 1.0, 40))
    assert lo < 3.0 < hi and lo > 0 and hi - lo < 1.5
    # Coverage over repeated samples: a 95% interval holds the true difference most of the time
    # (percentile bootstrap under-covers a little at n=20), and an interval for equal means holds 0.
    covered = sum(lo < 3.0 < hi for lo, hi in (bootstrap_diff_ci(rng.normal(5, 1, 20), rng.normal(2, 1, 20),
                                                                  resamples=2000, seed=i)[1:] for i in range(200)))
    assert covered >= 0.88 * 200
    _, lo, hi = bootstrap_diff_ci(rng.normal(0, 1, 30), rng.normal(0, 1, 30) + 1e-9)
    assert lo < 0 < hi


def test_area_under_curve_is_the_trapezoidal_mean():
    assert area_under_curve([0, 10, 20], [0.0, 10.0, 10.0]) == pytest.approx(7.5)
    assert area_under_curve([5], [3.0]) == 3.0


@pytest.mark.parametrize("change, message", [
    ({"grid": {"env": ["Hopper-v5"], "algo": ["td3"], "weighting": ["magic"], "seed": [0]}}, "weighting"),
    ({"grid": {"env": ["Hopper-v5"], "algo": ["td3"], "seed": [0]}}, "grid needs exactly"),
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
    from rswa_tools.experiment import SPEC_DIR, cells

    names = sorted(p.stem for p in SPEC_DIR.glob("*.yaml"))
    assert {"paper-fig1-td3", "small-td3-mujoco"} <= set(names)
    for name in names:
        assert cells(load_spec(name))
