"""`rswa bench link`: a distributed run across two hosts, over a clean link and over a lossy one,
side by side. The hosts are network namespaces joined by a veth pair (root and iproute2 needed):
the learner on one, an actor on the other, DDS between them over the veth. The lossy link drops
`loss` of the packets leaving each end at random (iptables' statistic match: this kernel has no
netem) and caps each end at `rate` with a token bucket, which queues and so delays. Each condition
trains for `seconds` from the learner's first accepted batch; its figures are the learner's stats
over that window: updates and env steps per second, the policy's age at the actor (its header stamp
to its arrival: median and max over the stats records) and the mean version lag of the actor's
batches.

Traffic stays on the veth between the namespaces this bench makes, and it removes them on the way
out. The CLI hands in the node commands (rswa_runner's, as `rswa train` starts them)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import statistics
import subprocess
import time
from pathlib import Path
from typing import Callable

from rswa_core.run.run_dir import STATS, node_log, read_jsonl, read_progress

SUBNET = "10.231.9"  # the veth's addresses: inside the namespaces only


def _sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True)


def cannot_make_hosts() -> str | None:
    """Why two namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if not shutil.which("ip") or not shutil.which("iptables") or not shutil.which("tc"):
        return "needs iproute2 (ip, tc) and iptables"
    return None


@contextlib.contextmanager
def two_hosts(prefix: str):
    """Two namespaces, PREFIXa and PREFIXb, joined by the veth PREFIXv1 - PREFIXv2 with multicast
    routed over it (DDS discovery); removed on exit. Yields (host a, dev a, host b, dev b)."""
    a, b, va, vb = f"{prefix}a", f"{prefix}b", f"{prefix}v1", f"{prefix}v2"
    steps = [("ip", "netns", "add", a), ("ip", "netns", "add", b),
             ("ip", "link", "add", va, "type", "veth", "peer", "name", vb),
             ("ip", "link", "set", va, "netns", a), ("ip", "link", "set", vb, "netns", b)]
    for host, dev, addr in ((a, va, f"{SUBNET}.1/24"), (b, vb, f"{SUBNET}.2/24")):
        steps += [("ip", "-n", host, "link", "set", "lo", "up"), ("ip", "-n", host, "addr", "add", addr, "dev", dev),
                  ("ip", "-n", host, "link", "set", dev, "up", "multicast", "on"),
                  ("ip", "-n", host, "route", "add", "224.0.0.0/4", "dev", dev)]
    try:
        for cmd in steps:
            done = _sh(*cmd)
            if done.returncode:
                raise RuntimeError(f"{' '.join(cmd)}: {done.stderr.strip()}")
        yield a, va, b, vb
    finally:
        _sh("ip", "netns", "del", a)
        _sh("ip", "netns", "del", b)


def make_lossy(host: str, dev: str, loss: float, rate: str) -> None:
    """Packets leaving host on dev: each dropped with probability loss, the rest capped at rate."""
    for cmd in (("ip", "netns", "exec", host, "iptables", "-A", "OUTPUT", "-o", dev, "-m", "statistic",
                 "--mode", "random", "--probability", str(loss), "-j", "DROP"),
                ("ip", "netns", "exec", host, "tc", "qdisc", "add", "dev", dev, "root", "tbf", "rate", rate,
                 "burst", "32kbit", "latency", "400ms")):
        done = _sh(*cmd)
        if done.returncode:
            raise RuntimeError(f"{' '.join(cmd)}: {done.stderr.strip()}")


def clear_link(host: str, dev: str) -> None:
    _sh("ip", "netns", "exec", host, "iptables", "-F", "OUTPUT")
    _sh("ip", "netns", "exec", host, "tc", "qdisc", "del", "dev", dev, "root")


def in_host(host: str, argv: list[str], log: Path, env: dict) -> subprocess.Popen:
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        return subprocess.Popen(["ip", "netns", "exec", host, *argv], env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _stop(*procs: subprocess.Popen) -> None:
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def condition(commands: Callable[[Path], dict[str, list[str]]], run_dir: Path, hosts, seconds: float,
              startup_limit: float = 300.0) -> dict:
    """One run across the hosts as they are: the learner on the first, the actor on the second."""
    a, _, b, _ = hosts
    env = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}  # over the veth
    argv = commands(run_dir)
    learner = in_host(a, argv["learner"], node_log(run_dir, "learner"), env)
    actor = in_host(b, argv["actor-0"], node_log(run_dir, "actor-0"), env)
    try:
        deadline = time.monotonic() + startup_limit
        while not (read_progress(run_dir) or {}).get("env_steps"):
            if time.monotonic() > deadline or learner.poll() is not None:
                raise RuntimeError(f"no batch crossed the link within {startup_limit:g} s (see {run_dir})")
            time.sleep(0.5)
        start = time.time()
        time.sleep(seconds)  # the bench's measured window: the run trains meanwhile
    finally:
        _stop(actor, learner)
    window = [r for r in read_jsonl(run_dir / STATS) if start + 5 <= r["time"] <= start + seconds]
    if not window:
        raise RuntimeError(f"no stats record in the window (see {run_dir})")

    def finite(key: str) -> list[float]:
        return [r[key] for r in window if r.get(key) is not None and r[key] == r[key]]

    def rate(key: str) -> float:  # over the window: data comes in bursts of batches
        first, last = window[0], window[-1]
        return round((last[key] - first[key]) / max(last["time"] - first["time"], 1e-9), 2)

    ages, lags = finite("policy_latency_s"), finite("version_lag_mean")
    return {"records": len(window), "updates_per_s": rate("update_step"), "env_steps_per_s": rate("env_steps"),
            "policy_latency_s": {"median": round(statistics.median(ages), 4), "max": round(max(ages), 4)}
            if ages else None,
            "version_lag": round(statistics.mean(lags), 3) if lags else None,
            "batches_rejected": window[-1]["batches_rejected"], "sequence_gaps": window[-1]["sequence_gaps"]}


def main(commands: Callable[[Path, int], dict[str, list[str]]], out: Path, seconds: float, loss: float, rate: str,
         publish_every: list[int], log) -> dict:
    """commands(run_dir, publish_every) -> {learner, actor-0: argv} of a new run in run_dir. Each
    publish_every runs over the clean link and then the lossy one."""
    reason = cannot_make_hosts()
    if reason:
        raise RuntimeError(reason)
    if not 0 <= loss < 1 or seconds <= 10:
        raise ValueError("--loss must be in [0, 1) and --seconds > 10")
    results = []
    with two_hosts(f"rswalink{os.getpid() % 10000}") as hosts:
        a, va, b, vb = hosts
        for every in publish_every:
            for lossy in (False, True):
                clear_link(a, va)
                clear_link(b, vb)
                if lossy:
                    make_lossy(a, va, loss, rate)
                    make_lossy(b, vb, loss, rate)
                name = f"{'lossy' if lossy else 'clean'}-publish-every-{every}"
                log(f"link: {name}, {seconds:g} s from the first batch ...")
                result = condition(lambda run_dir: commands(run_dir, every), out / name, hosts, seconds)
                result.update(link="lossy" if lossy else "clean", publish_every=every)
                log(f"  {result['updates_per_s']} updates/s, {result['env_steps_per_s']} env steps/s, policy age "
                    f"{result['policy_latency_s']} s, version lag {result['version_lag']} (mean)")
                results.append(result)
    return {"bench": "link", "seconds": seconds, "loss": loss, "rate": rate, "conditions": results}
