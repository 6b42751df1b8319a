"""`rswa bench peers`: rswa against Stable-Baselines3 and SBX at the same settings, side by side.

Each case (algorithm, env, seed) runs rswa's `rswa train --local` and one peer at a time at once,
each pinned to a core of its own with one thread, so that the machine's drift hits both alike and
the ratios within a pair compare. Both train the plain algorithm with rswa's settings (2x256 nets,
batch 256, the learning rates, the noise, the warm-up), and evaluate by rswa's protocol.

The peers run in a venv of their own (PEERS_VENV), so that rswa's pins stay as they are; it gets
this venv's torch, numpy, mujoco and gymnasium versions, so that the task is the same.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

from rswa_core import seeds
from rswa_core.config import load_config
from rswa_core.run.run_dir import read_summary

PEERS_VENV = Path(".venv-peers")
PEER_LIBRARIES = {"sb3": ["stable-baselines3==2.9.2"], "sbx": ["sbx-rl==0.28.0", "jax[cpu]==0.10.2"]}
SHARED_PINS = ("torch", "numpy", "mujoco", "gymnasium[mujoco]")  # at this venv's versions
PEER_SCRIPT = Path(__file__).with_name("peer_run.py")


def peers_python(venv: Path, libraries: list[str], log) -> tuple[Path, dict[str, str]]:
    """The peers' venv's python, made or brought up to date first (a stamp per library of what it
    holds), and the libraries that would not install, each with pip's last words."""
    shared = [f"{name}=={version(name.split('[')[0])}" for name in SHARED_PINS]
    python = venv / "bin" / "python"
    if not python.exists():
        log(f"peers: creating the venv {venv}")
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    failed = {}
    for library in libraries:
        requirements = shared + PEER_LIBRARIES[library]
        stamp = venv / f".rswa-peers-{library}"
        if stamp.exists() and stamp.read_text() == "\n".join(requirements):
            continue
        log(f"peers: installing {' '.join(requirements)} into {venv} (first run: a few minutes)")
        done = subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                               *requirements], capture_output=True, text=True)
        if done.returncode == 0:
            stamp.write_text("\n".join(requirements))
        else:
            tail = [line for line in done.stderr.splitlines() if line.strip() and "is ignored" not in line][-2:]
            failed[library] = " / ".join(tail) or f"pip exited {done.returncode}"
            log(f"peers: {library} did not install: {failed[library]}")
    return python, failed


def settings(algo: str, env: str, steps: int, seed: int) -> tuple[list[str], list[str]]:
    """rswa's `train` flags and the peer script's, for one case at the same settings."""
    warmup, eval_every, episodes = min(1000, steps // 2), steps // 2, 10
    rswa = ["--local", "--config", f"{algo}-none", "--env", env, "--steps", str(steps), "--seed", str(seed),
            "--set", f"warmup_steps={warmup}", "--set", f"eval_every={eval_every}",
            "--set", f"eval_episodes={episodes}", "--set", "threads=1", "--set", "stop_at_return=null"]
    cfg = load_config(f"{algo}-none", {"env": env, "warmup_steps": warmup})
    p = cfg.algo_params()
    if p.actor_lr != p.critic_lr:
        raise ValueError(f"{algo}-none has an actor lr of {p.actor_lr} and a critic lr of {p.critic_lr}: the peers "
                         "take one")
    peer = ["--algo", algo, "--env", env, "--seed", str(seed), "--steps", str(steps), "--warmup", str(warmup),
            "--eval-every", str(eval_every), "--eval-episodes", str(episodes),
            "--eval-seed", str(seed + seeds.EVALUATION), "--hidden", *map(str, cfg.network.hidden),
            "--batch-size", str(p.batch_size), "--lr", str(p.actor_lr), "--gamma", str(p.gamma), "--tau", str(p.tau),
            "--policy-delay", str(cfg.td3.policy_delay), "--policy-noise", str(cfg.td3.policy_noise),
            "--noise-clip", str(cfg.td3.noise_clip), "--exploration-noise", str(cfg.td3.exploration_noise),
            "--init-alpha", str(cfg.sac.init_alpha)]
    return rswa, peer


def _start(cmd: list[str], core: int, log_path: Path) -> tuple[subprocess.Popen, float]:
    out = log_path.open("w")
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: os.sched_setaffinity(0, {core}))
    out.close()
    return proc, time.monotonic()


def _wait_all(procs: dict[str, tuple[subprocess.Popen, float]]) -> dict[str, tuple[float, float, int]]:
    """name -> (wall s, CPU s, exit code) of each child, as each ends (whichever ends first)."""
    by_pid = {proc.pid: name for name, (proc, _) in procs.items()}
    out = {}
    while by_pid:
        pid, status, usage = os.wait4(-1, 0)
        if pid not in by_pid:
            continue
        name = by_pid.pop(pid)
        proc, started = procs[name]
        proc.returncode = os.waitstatus_to_exitcode(status)
        out[name] = (time.monotonic() - started, usage.ru_utime + usage.ru_stime, proc.returncode)
    return out


def pair(rswa_train: list[str], python: Path, library: str, algo: str, env: str, steps: int, seed: int,
         work: Path) -> dict:
    """rswa and one peer at once, on cores 0 and 1."""
    rswa_flags, peer_flags = settings(algo, env, steps, seed)
    run_dir = work / f"rswa-{algo}-{env}-{seed}-vs-{library}"
    procs = {"rswa": _start([*rswa_train, *rswa_flags, "--out", str(run_dir)], 0, work / f"{run_dir.name}.log"),
             library: _start([str(python), str(PEER_SCRIPT), "--library", library, *peer_flags], 1,
                             work / f"{library}-{algo}-{env}-{seed}.log")}
    measured = _wait_all(procs)
    result = {}
    for name, (wall, cpu, code) in measured.items():
        log_file = work / (f"{run_dir.name}.log" if name == "rswa" else f"{library}-{algo}-{env}-{seed}.log")
        if code != 0:
            lines = log_file.read_text().strip().splitlines()
            raise RuntimeError(f"{name} {algo} on {env} failed ({code}): {lines[-1] if lines else 'no output'}")
        if name == "rswa":
            summary = read_summary(run_dir)
            evaluations = [json.loads(line) for line in (run_dir / "evaluations.jsonl").read_text().splitlines()]
            updates = summary["update_step"]
            timing = summary["update_timing"]
            extra = {"run_cpu_s_per_update": timing["cpu_s_per_update"],
                     # the update phase of the same run, timed in its own process (the machine's drift alike)
                     "run_update_phase_ms": round(1e3 * summary["time_by_phase"]["update"] / updates, 3)}
        else:
            peer = json.loads(log_file.read_text().strip().splitlines()[-1])
            evaluations, updates, extra = peer["evaluations"], peer["updates"], {"start_s": peer["start_s"]}
        result[name] = {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "updates": updates,
                        "updates_per_s": round(updates / wall, 1),
                        "ms_per_update_all_in": round(1e3 * cpu / updates, 2),
                        "final_return": round(evaluations[-1]["return"], 1),
                        "returns": [round(e["return"], 1) for e in evaluations], **extra}
    result["rswa_speedup"] = round(result[library]["wall_s"] / result["rswa"]["wall_s"], 3)
    result["rswa_cpu_speedup"] = round(result[library]["cpu_s"] / result["rswa"]["cpu_s"], 3)
    return result


def update_only_ms(algo: str, env: str) -> float:
    """rswa's plain update alone (the actor's share included), one thread, on minibatches of random
    transitions: the rate a run's update rate is held to."""
    import torch

    from rswa_core.acting.envs import make_env
    from rswa_core.agents.factory import make_learner
    from rswa_bench.machine import timed

    torch.set_num_threads(1)
    cfg = load_config(f"{algo}-none", {"env": env})
    probe = make_env(env)
    obs_dim, action_dim = probe.observation_space.shape[0], probe.action_space.shape[0]
    low, high = probe.action_space.low, probe.action_space.high
    probe.close()
    learner = make_learner(cfg, obs_dim, action_dim, low, high)
    g, b = torch.Generator().manual_seed(0), cfg.algo_params().batch_size
    batch = {"obs": torch.randn(b, obs_dim, generator=g), "action": torch.rand(b, action_dim, generator=g) * 2 - 1,
             "reward": torch.randn(b, generator=g), "next_obs": torch.randn(b, obs_dim, generator=g),
             "terminated": torch.zeros(b)}
    # an even number of updates per call: TD3's actor and target step every second one
    return 1e3 * timed(lambda: [learner.update(batch) for _ in range(2)], 3.0) / 2


def main(rswa_train: list[str], algos: list[str], envs: list[str], libraries: list[str], steps: int, seed: int,
         log) -> dict:
    """rswa_train: the user's `rswa train`, as the CLI starts it (this package sits below the CLI)."""
    import tempfile

    unknown = sorted(set(libraries) - set(PEER_LIBRARIES))
    if unknown or not libraries:
        raise ValueError(f"--peers takes some of {', '.join(PEER_LIBRARIES)}, not {','.join(libraries)}")
    if len(os.sched_getaffinity(0)) < 2:
        raise RuntimeError("the bench runs two processes at once, a core each: this process may use one core")
    python, failed = peers_python(PEERS_VENV.resolve(), libraries, log)
    libraries = [library for library in libraries if library not in failed]
    cases = []
    with tempfile.TemporaryDirectory(prefix="rswa-bench-peers-") as tmp:
        for algo in algos:
            for env in envs:
                case = {"algo": algo, "env": env, "seed": seed, "steps": steps,
                        "rswa_update_only_ms": round(update_only_ms(algo, env), 2), "pairs": {}}
                for library in libraries:
                    log(f"peers: {algo} on {env}, rswa beside {library} ...")
                    result = pair(rswa_train, python, library, algo, env, steps, seed, Path(tmp))
                    case["pairs"][library] = result
                    run = result["rswa"]["run_cpu_s_per_update"] * 1e3
                    result["rswa_run_vs_update_only"] = round(result["rswa"]["run_cpu_s_per_update"] * 1e3
                                                              / case["rswa_update_only_ms"], 3)
                    result["rswa_run_vs_its_update_phase"] = round(result["rswa"]["run_cpu_s_per_update"] * 1e3
                                                                   / result["rswa"]["run_update_phase_ms"], 3)
                    log(f"  rswa {result['rswa']['wall_s']:.0f} s, {library} {result[library]['wall_s']:.0f} s: "
                        f"{result['rswa_speedup']:.2f}x; finals {result['rswa']['final_return']:.0f} and "
                        f"{result[library]['final_return']:.0f}; rswa's run {run:.2f} ms per update against "
                        f"{case['rswa_update_only_ms']:.2f} alone and {result['rswa']['run_update_phase_ms']:.2f} "
                        "in its update phase")
                cases.append(case)
    return {"bench": "peers", "steps": steps, "seed": seed,
            "versions": {name: version(name) for name in ("torch", "mujoco", "gymnasium")},
            "peer_libraries": PEER_LIBRARIES, "not_installed": failed, "cases": cases}
