"""`rswa bench tax`: the distribution tax, and what signing and Ray add to it. The same config trained
`--local` (one process), distributed (learner, actors and recorder over DDS, as `make run` does),
distributed and signed (`--key`), and distributed with Ray placing the nodes on a local cluster
(`--ray`), interleaved `repeats` times so the machine's drift hits each kind alike; each run's own
summary.json gives its updates/s and CPU seconds per update (rswa_core.run.reporting.UpdatePace), its stats.jsonl
when its trainer's clock started (the start-up: from the command to there), where the learner's
process spent its time per update (summary.json's time_by_phase), and a distributed run's bag how
its transitions travelled."""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from rswa_core.run.run_dir import BAG, STATS, read_jsonl, read_summary
from rswa_recorder.bag_io import batch_lengths
from rswa_ros.convert import BATCH_SIZE


KINDS = ("local", "distributed", "signed", "ray")
COMPARED = {"distributed_vs_local": ("distributed", "local"), "signed_vs_unsigned": ("signed", "distributed"),
            "ray_vs_distributed": ("ray", "distributed")}


def train(command: list[str], config: str, steps: int | None, out: Path, kind: str, sets: list[str], log,
          key: Path) -> dict:
    cmd = [*command, "--config", config, "--out", str(out)]
    cmd += {"local": ["--local"], "distributed": [], "signed": ["--key", str(key)], "ray": ["--ray"]}[kind]
    cmd += ["--steps", str(steps)] if steps else []
    for s in sets:
        cmd += ["--set", s]
    local = kind == "local"
    log(f"{kind}: {' '.join(cmd[len(command) - 1:])}")
    start, started_at = time.monotonic(), time.time()
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.monotonic() - start
    if done.returncode != 0:
        raise RuntimeError(f"{kind} run failed ({done.returncode}): {done.stdout.strip().splitlines()[-1:]}")
    summary = read_summary(out)
    timing = summary["update_timing"]
    if "updates_per_s" not in timing:
        raise RuntimeError(f"the {kind} run timed no updates in {summary['env_steps']} env steps: give --steps "
                           "well past the config's warmup_steps")
    first = read_jsonl(out / STATS)[0]  # its trainer's clock had run wall_s when it was written
    run = {"wall_s": round(wall, 1), "start_s": round(first["time"] - first["wall_s"] - started_at, 1),
           "updates": summary["update_step"], "eval_return": summary["eval_return"],
           "updates_per_s": timing["updates_per_s"], "cpu_s_per_update": timing["cpu_s_per_update"],
           # where the learner's process spent its time, per update (a distributed run's phases overlap: threads)
           "ms_per_update_by_phase": {phase: round(1e3 * s / max(summary["update_step"], 1), 3)
                                      for phase, s in summary["time_by_phase"].items()}}
    if not local:
        sizes = batch_lengths(out / BAG)
        full = BATCH_SIZE
        bag_bytes = sum(f.stat().st_size for f in (out / BAG).iterdir())
        run.update(messages=len(sizes), transitions=sum(sizes),
                   transitions_in_full_batches=round(sum(n for n in sizes if n >= full) / max(sum(sizes), 1), 4),
                   bag_bytes_per_transition=round(bag_bytes / max(sum(sizes), 1), 1))
    log(f"  {kind}: {run['wall_s']:.0f} s wall ({run['start_s']:.1f} s to start), "
        f"{run['updates_per_s']:.1f} updates/s, "
        f"{1e3 * run['cpu_s_per_update']:.1f} ms CPU per update"
        + (f", {run['transitions_in_full_batches']:.0%} of transitions in full batches" if not local else ""))
    return run


def main(command: list[str], config: str, steps: int | None, repeats: int, sets: list[str], log,
         kinds: list[str] = KINDS) -> dict:
    """command: the user's `rswa train`, as the CLI starts it (this package sits below the CLI)."""
    from rswa_ros.signing import write_key

    unknown = sorted(set(kinds) - set(KINDS))
    if unknown or not kinds:
        raise ValueError(f"--kinds takes some of {', '.join(KINDS)}, not {','.join(kinds)}")
    runs: dict[str, list[dict]] = {kind: [] for kind in kinds}
    with tempfile.TemporaryDirectory(prefix="rswa-bench-tax-") as tmp:
        key = write_key(Path(tmp) / "run.key")
        for i in range(repeats):
            for kind in kinds:
                runs[kind].append(train(command, config, steps, Path(tmp) / f"{kind}-{i}", kind, sets, log, key))

    def ratio(kind, base, key):
        return round(statistics.median(r[key] for r in runs[kind]) / statistics.median(r[key] for r in runs[base]), 3)

    result = {"config": config, "steps": steps, "sets": sets, "repeats": repeats, "cpus": os.cpu_count(), "runs": runs}
    for name, (kind, base) in COMPARED.items():
        if kind not in runs or base not in runs:
            continue
        for key in ("updates_per_s", "cpu_s_per_update", "wall_s", "start_s"):
            result[f"{name}_{key}"] = ratio(kind, base, key)
        log(f"{kind} / {base}: updates/s x{result[f'{name}_updates_per_s']}, CPU per update "
            f"x{result[f'{name}_cpu_s_per_update']}, start-up x{result[f'{name}_start_s']}, "
            f"whole run's wall x{result[f'{name}_wall_s']}")
    return result
