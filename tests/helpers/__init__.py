"""What the tests share beside their fixtures (conftest.py): paths, the small training config, and
starting, stopping and waiting on real processes: always for a condition, never a fixed sleep."""

from __future__ import annotations

import concurrent.futures
import contextlib
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from rswa_core import config as config_module
from rswa_core.config import load_config
from rswa_core.run.local import run_local
from rswa_core.run.run_dir import STATS, read_jsonl
from rswa_core.run.trainer import Trainer

ROOT = Path(__file__).resolve().parent.parent.parent
HELPERS = Path(__file__).resolve().parent  # the helper scripts beside this module, run as processes


# Domain ids 1..100 (Linux leaves 0..101 usable), split between pytest-xdist's workers so that two
# workers never share one; within its share each worker starts from its pid, so that two suites
# on one machine rarely collide.
XDIST_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))  # 1: no pytest-xdist
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
_SHARE = 100 // XDIST_WORKERS
_domains = (_WORKER * _SHARE + n % _SHARE + 1 for n in itertools.count(os.getpid()))


def ros_environment(log_dir: Path) -> dict:
    """Environment for child processes: a fresh domain id, discovery on localhost only (the ros_env
    fixture's; a module-scoped run that several tests read takes one of its own)."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next(_domains))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["MUJOCO_GL"] = "egl"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_python(script: Path, *args: str, env: dict, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def spawn_python(script_or_module: str, *args: str, env: dict, module: bool = False) -> subprocess.Popen:
    cmd = [sys.executable, "-m", script_or_module] if module else [sys.executable, script_or_module]
    return subprocess.Popen([*cmd, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


# --- real processes: `rswa train`, single nodes, and waiting on what they write or publish ---
# threads=1: at this size two OpenMP threads gain nothing, and on a loaded machine their spin-waits
# stalled the learner for tens of seconds (docs/distributed.md, "Threads and cores").
# TD3, whatever the product's default algorithm, and no early stop: what the tests assert is TD3's schedule.
SMALL = ["algo=td3", "stop_at_return=null", "network.hidden=[64,64]", "ensemble.k=3", "warmup_steps=300",
         "eval_episodes=2", "eval_every=100000", "threads=1"]


def rswa_train(env, out: Path, steps: int, actors: int, extra=(), resume: bool = False, save_replay=False,
               no_record=False, key: Path | None = None, robots: str = ""):
    cmd = [sys.executable, "-m", "rswa_tools.cli", "train", "--actors", str(actors)]
    if robots:
        cmd += ["--robots", robots]
    if key is not None:
        cmd += ["--key", str(key)]
    if no_record:
        cmd.append("--no-record")
    if save_replay:
        cmd.append("--save-replay")
    if resume:
        cmd += ["--resume", str(out)]
    else:
        cmd += ["--out", str(out), "--steps", str(steps)] + [a for kv in [*SMALL, *extra] for a in ("--set", kv)]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stats_records(out: Path) -> list[dict]:
    return read_jsonl(out / STATS)


def wait_for(predicate, timeout: float, what: str, proc=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process exited while waiting for {what}: {proc.stdout.read()[-3000:]}")
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def finish(proc, timeout=240) -> str:
    try:
        output, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        # Ctrl-C first: `rswa train` stops its nodes, which run in sessions of their own and would
        # outlive a SIGKILL of the launcher, feeding later tests on a reused domain id.
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        raise
    assert proc.returncode == 0, output[-4000:]
    return output


def read_until(proc, text: str, timeout: float) -> str:
    """The first line proc prints that holds text, within timeout; proc runs on."""
    def read() -> str:
        for line in proc.stdout:
            if text in line:
                return line
        raise AssertionError(f"exited (code {proc.wait()}) before printing {text!r}")

    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        found = pool.submit(read)
        try:
            return found.result(timeout)
        except concurrent.futures.TimeoutError:
            proc.kill()  # ends the blocked read
            raise AssertionError(f"no line with {text!r} in {timeout} s") from None


def result_line(proc, timeout: float) -> str:
    """The next line a helper prints (its result), within timeout; the helper is then stopped.
    Its exit is not waited on: a helper's DDS teardown after printing can take tens of seconds on a
    loaded machine, and that teardown is not what the tests assert."""
    try:
        return read_until(proc, "", timeout)
    finally:
        stop(proc)


def start_node(module: str, params: list[str], env, log: Path):
    args = [a for p in params for a in ("-p", p)]
    return subprocess.Popen([sys.executable, "-m", module, "--ros-args", *args], env=env,
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


def stop(*procs, timeout: float = 30):
    """Ctrl-C to each process still running, then a SIGKILL to any not gone within timeout s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


@contextlib.contextmanager
def cpu_hog(processes: int | None = None):
    """A busy loop on every core (or `processes` of them) while the block runs: a loaded machine."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            for _ in range(processes or os.cpu_count() or 1)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def spin_until(executor, predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        if predicate():
            return
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def learner_params(out: Path, steps: int = 100000) -> list[str]:
    overrides = "[" + ",".join(f"'{kv}'" for kv in [*SMALL, f"total_env_steps={steps}"]) + "]"
    return [f"out:={out}", f"overrides:={overrides}", "publish_every:=20"]


# --- in process: tiny local runs ---
ENV = "InvertedPendulum-v5"


def small_config(algo, weighting, steps=300, **extra):
    over = {"algo": algo, "env": ENV, "total_env_steps": steps, "warmup_steps": 100, "seed": 0,
            "ensemble": {"weighting": weighting, "k": 1 if weighting == "none" else 3},
            "network": {"hidden": [32, 32]}, "eval_every": 10**9, "eval_episodes": 0,
            "ppo": {"rollout_steps": 128, "minibatch_size": 32, "epochs": 2}}
    return load_config(None, config_module.merge(over, extra))


def train(cfg, run_dir: Path) -> Trainer:
    """A whole local run, quietly: the trainer as it ends."""
    trainer = Trainer.start(cfg, run_dir, "local", log=lambda _: None)
    run_local(trainer, log=lambda _: None)
    return trainer
