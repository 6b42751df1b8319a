"""`rswa bench tax`: the distribution tax. The same config trained `--local` (one process) and
distributed (learner, actors and recorder over DDS, as `make run` does), interleaved `repeats`
times so the VM's drift hits both; each run's own summary.json gives its updates/s and CPU seconds
per update (Trainer.update_timing), and the distributed run's bag how its transitions travelled."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rswa_core.run_dir import BAG, read_summary
from rswa_recorder.bag_io import batch_lengths
from rswa_ros.convert import BATCH_SIZE


def train(config: str, steps: int | None, out: Path, local: bool, sets: list[str], log) -> dict:
    cmd = [sys.executable, "-m", "rswa_tools.cli", "train", "--config", config, "--out", str(out)]
    cmd += ["--local"] if local else []
    cmd += ["--steps", str(steps)] if steps else []
    for s in sets:
        cmd += ["--set", s]
    kind = "local" if local else "distributed"
    log(f"{kind}: {' '.join(cmd[3:])}")
    start = time.monotonic()
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.monotonic() - start
    if done.returncode != 0:
        raise RuntimeError(f"{kind} run failed ({done.returncode}): {done.stdout.strip().splitlines()[-1:]}")
    summary = read_summary(out)
    timing = summary["update_timing"]
    run = {"wall_s": round(wall, 1), "updates": summary["update_step"], "eval_return": summary["eval_return"],
           "updates_per_s": timing["updates_per_s"], "cpu_s_per_update": timing["cpu_s_per_update"]}
    if not local:
        sizes = batch_lengths(out / BAG)
        full = BATCH_SIZE
        bag_bytes = sum(f.stat().st_size for f in (out / "bag").iterdir())
        run.update(messages=len(sizes), transitions=sum(sizes),
                   transitions_in_full_batches=round(sum(n for n in sizes if n >= full) / max(sum(sizes), 1), 4),
                   bag_bytes_per_transition=round(bag_bytes / max(sum(sizes), 1), 1))
    log(f"  {kind}: {run['wall_s']:.0f} s wall, {run['updates_per_s']:.1f} updates/s, "
        f"{1e3 * run['cpu_s_per_update']:.1f} ms CPU per update"
        + (f", {run['transitions_in_full_batches']:.0%} of transitions in full batches" if not local else ""))
    return run


def main(config: str, steps: int | None, repeats: int, sets: list[str], log) -> dict:
    runs: dict[str, list[dict]] = {"local": [], "distributed": []}
    with tempfile.TemporaryDirectory(prefix="rswa-bench-tax-") as tmp:
        for i in range(repeats):
            for kind in ("local", "distributed"):
                runs[kind].append(train(config, steps, Path(tmp) / f"{kind}-{i}", kind == "local", sets, log))

    def median(kind, key):
        return statistics.median(r[key] for r in runs[kind])

    result = {"config": config, "steps": steps, "sets": sets, "repeats": repeats, "cpus": os.cpu_count(), "runs": runs,
              "distributed_vs_local_updates_per_s": round(median("distributed", "updates_per_s") /
                                                          median("local", "updates_per_s"), 3),
              "distributed_vs_local_cpu_s_per_update": round(median("distributed", "cpu_s_per_update") /
                                                             median("local", "cpu_s_per_update"), 3),
              "distributed_vs_local_wall_s": round(median("distributed", "wall_s") / median("local", "wall_s"), 3)}
    log(f"distributed / local: updates/s x{result['distributed_vs_local_updates_per_s']}, "
        f"CPU per update x{result['distributed_vs_local_cpu_s_per_update']}, whole run's wall "
        f"x{result['distributed_vs_local_wall_s']}")
    return result
