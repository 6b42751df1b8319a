"""scripts/gpu_check.sh, the prepared GPU check, in its CPU dry run; and what every bench JSON says
of the machine it ran on."""

from __future__ import annotations

import json
import subprocess

import pytest
from helpers import ROOT

from rswa_core.run.run_dir import RUNNER_LOG, read_summary
from rswa_core.cpu import cpu_model_and_flags

CPUINFO = """processor\t: 0
model name\t: Intel(R) Xeon(R) Platinum 8480+
flags\t\t: fpu sse2 avx avx2 fma avx512f avx512_bf16 amx_bf16 amx_tile amx_int8
processor\t: 1
model name\t: Intel(R) Xeon(R) Platinum 8480+
flags\t\t: fpu
"""


def test_the_machine_is_named_with_its_vector_extensions():
    model, flags = cpu_model_and_flags(CPUINFO)
    assert model == "Intel(R) Xeon(R) Platinum 8480+"
    assert flags == ["avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16", "amx_int8"]
    assert cpu_model_and_flags("model name : AMD EPYC\nflags : sse2 avx2\n") == ("AMD EPYC", ["avx2"])
    # Two generations of VM both say "AMD EPYC": the family and model tell them apart.
    for family in (23, 25):
        info = f"processor : 0\ncpu family : {family}\nmodel : 1\nmodel name : AMD EPYC\nflags : avx2 fma\n" \
               "processor : 1\ncpu family : 99\nmodel : 9\nmodel name : other\n"
        assert cpu_model_and_flags(info) == (f"AMD EPYC (family {family}, model 1)", ["avx2", "fma"])


@pytest.mark.process  # a distributed run (learner, actors, recorder) and its resume
def test_the_gpu_check_dry_run_runs_every_step_on_the_cpu(tmp_path, ros_env):
    out = tmp_path / "check"
    done = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_check.sh"), "--dry-run", str(out)], env=ros_env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary == {"dry_run": True, "device": "cpu",
                       "exit": {"learner_bench": 0, "learner_run": 0, "cpu_resume": 0}}, summary
    bench = json.loads((out / "learner_bench.out").read_text().strip().splitlines()[-1])
    assert bench["device"] == "cpu" and "k2" in bench and bench["td3_updates_per_s_k2_fp32"] > 0
    machine = bench["machine"]
    assert machine["cpu"] and machine["sgemm_gflops_1_thread"] > 0 and isinstance(machine["vector_extensions"], list)
    run = read_summary(out / "run")
    assert run["finished"] and run["env_steps"] == 800
    log = [line.split(" ", 1)[1] for line in (out / "run" / RUNNER_LOG).read_text().splitlines()]
    assert log[0] == "started (distributed)" and log[2].startswith("resumed at env step 600")
    assert log[-1] == "finished at env step 800 (local)"


def test_bench_flops_counts_each_method_of_a_spec(tmp_path):
    """FlopCounterMode over whole update cycles: 5 critic pairs of 2x256 cost about 5x plain TD3's
    twin critics, and 2x128 critics a quarter of that (the matmuls scale with width squared)."""
    import yaml
    from rswa_bench.flops import main
    from rswa_runner.experiment import load_spec, method_configs

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({
        "name": "flops", "config": "td3-rswa", "set": {"env": "InvertedPendulum-v5", "ensemble.k": 5},
        "grid": {"seed": [0, 1]}, "vary": {"method": [{"weighting": "none", "k": 1}, {"network.hidden": [128, 128]}]}}))
    loaded = load_spec(str(spec))
    result = main(loaded.name, method_configs(loaded), lambda *_: None)
    rswa, plain, narrow = (m["gflop_per_update"] for m in result["methods"])
    assert len(result["methods"]) == 3  # one row per method, not per seed
    assert 4.0 < rswa / plain < 5.5 and 0.2 < narrow / rswa < 0.35
