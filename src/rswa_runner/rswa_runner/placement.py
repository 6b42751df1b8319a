"""Where the processes of `rswa experiment` (its cells) and `rswa train` (its nodes) run: on this
machine as child processes (Local), or on a Ray cluster (RayCluster), each process then inside a
Ray actor that asks for its resources, is placed where they are free, and is restarted on another
node when its node dies. Both hand back the same Process, so the cell runner and the run launcher
have one loop each, whatever the backend."""

from __future__ import annotations

import glob
import os
import socket
import subprocess
import sys
import sysconfig
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from rswa_core.config import ConfigError
from rswa_runner.supervise import spawn, stop_in_order

# What a child on another node takes from the driver's environment: the run's DDS settings.
FORWARDED_ENV_PREFIXES = ("ROS_", "RMW_", "FASTDDS_", "FASTRTPS_", "MUJOCO_GL")
DISCOVERY_SERVER_PORT = 11811
_DISCOVERY_SERVER = "fast-discovery-server"
_DISCOVERY_SERVER_COMMAND = "42"  # the binary's own index of a plain server (what `fastdds discovery` passes)


@dataclass(frozen=True)
class Resources:
    cpus: float = 1.0
    gpus: float = 0.0

    def __str__(self) -> str:
        return f"{self.cpus:g} CPU" + (f" and {self.gpus:g} GPU" if self.gpus else "")


def resources_from(spec: object, where: str) -> Resources:
    """A spec's `resources: {cpus: 1, gpus: 0}`."""
    if not isinstance(spec, dict) or set(spec) - {"cpus", "gpus"}:
        raise ConfigError(f"{where}: resources is a mapping with cpus and gpus, not {spec!r}")
    try:
        res = Resources(float(spec.get("cpus", 1.0)), float(spec.get("gpus", 0.0)))
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: resources.cpus and resources.gpus are numbers, not {spec!r}") from None
    if res.cpus < 0 or res.gpus < 0:
        raise ConfigError(f"{where}: resources cannot be negative ({res})")
    return res


def node_command(cmd: Sequence[str]) -> tuple[list[str], dict]:
    """cmd as this node runs it, and the environment it adds: a Python command runs this node's
    Python; the discovery server gets the wheels' libraries, which it finds only through
    LD_LIBRARY_PATH (rclpy sets that for itself)."""
    cmd = list(cmd)
    if Path(cmd[0]).name.startswith("python"):
        return [sys.executable, *cmd[1:]], {}
    if cmd[0] == _DISCOVERY_SERVER:
        libs = [os.path.join(sys.prefix, "lib"), *glob.glob(os.path.join(sysconfig.get_paths()["purelib"], "*.libs"))]
        binary = os.path.join(os.path.dirname(sys.executable), _DISCOVERY_SERVER)
        return [binary, *cmd[1:]], {"LD_LIBRARY_PATH": os.pathsep.join(libs)}
    return cmd, {}


def discovery_server_command(ip: str, port: int = DISCOVERY_SERVER_PORT) -> list[str]:
    return [_DISCOVERY_SERVER, _DISCOVERY_SERVER_COMMAND, "-i", "0", "-l", ip, "-p", str(port)]


def stop_together(procs: Sequence, timeout: float) -> None:
    """Stops every Process at once (Ctrl-C first, each its own timeout) and returns when all have
    ended: n processes take the longest one's time, not the sum."""
    stoppers = [threading.Thread(target=proc.stop, args=(timeout,)) for proc in procs]
    for stopper in stoppers:
        stopper.start()
    for stopper in stoppers:
        stopper.join()


class LocalProcess:
    def __init__(self, popen: subprocess.Popen):
        self.popen = popen

    def poll(self) -> int | None:
        return self.popen.poll()

    @property
    def returncode(self) -> int | None:
        return self.popen.returncode

    def stop(self, timeout: float) -> None:
        stop_in_order([self.popen], timeout)

    def where(self) -> str:
        return "local"


class Local:
    """Child processes of this one (supervise.spawn): they die with it."""

    name = "local"

    def start(self, name: str, cmd: Sequence[str], log_path: Path, env: dict | None = None,
              resources: Resources | None = None, near: object = None, spread: bool = False,
              append: bool = False, own_session: bool = False) -> LocalProcess:
        cmd, extra = node_command(cmd)
        env = {**(os.environ if env is None else env), "PYTHONUNBUFFERED": "1", **extra}
        return LocalProcess(spawn(cmd, log_path, env, own_session=own_session, append=append))

    def hosts(self) -> list[str]:
        return [socket.gethostname()]

    def close(self) -> None:
        pass


class RayProcess:
    """A process in a Ray actor, placed first (place) and then run (run). Its `run` call resolves
    when the process exits; Ray retries it on the restarted actor when the node dies, so the
    process starts again elsewhere (a cell or a learner continues from its checkpoint, an actor node
    rejoins the learner)."""

    def __init__(self, name: str, actor):
        self.name, self.actor = name, actor
        self.done = None
        self.returncode: int | None = None
        self._where, self._asked = "queued", None

    def run(self, cmd: Sequence[str], log_path: Path, env: dict | None = None) -> "RayProcess":
        self.done = self.actor.run.remote([str(c) for c in cmd], str(Path(log_path).resolve()), forwarded_env(env))
        return self

    def poll(self) -> int | None:
        import ray

        if self.returncode is None and ray.wait([self.done], timeout=0)[0]:
            try:
                self.returncode = int(ray.get(self.done))
            except ray.exceptions.RayError:  # its node died, and no restart was left
                self.returncode = -9
        return self.returncode

    def where(self) -> str:
        """The node it runs on, refreshed without blocking: 'queued' until Ray has placed it."""
        import ray

        if self._asked is None:
            self._asked = self.actor.where.remote()
        elif ray.wait([self._asked], timeout=0)[0]:
            try:
                self._where = ray.get(self._asked)
            except ray.exceptions.RayError:
                self._where = "lost"
            self._asked = self.actor.where.remote()
        return self._where

    def node(self, timeout: float) -> tuple[str, str]:
        """(node id, IP) once Ray has placed it."""
        import ray

        return tuple(ray.get(self.actor.node.remote(), timeout=timeout))

    def stop(self, timeout: float) -> None:
        import ray

        try:
            if ray.wait([self.actor.where.remote()], timeout=2.0)[0]:  # placed: it may have a process to stop
                ray.get(self.actor.stop.remote(timeout), timeout=timeout + 15)
        except (ray.exceptions.RayError, TimeoutError):
            pass
        ray.kill(self.actor, no_restart=True)
        if self.done is not None:
            self.poll()


class _ProcessHost:
    """The Ray actor that runs one process on its node. Threads: `run` waits for the process while
    `stop` and `where` answer."""

    def __init__(self):
        self.proc: subprocess.Popen | None = None

    def run(self, cmd: list[str], log_path: str, env: dict) -> int:
        cmd, extra = node_command(cmd)
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        env = {k: v for k, v in {**os.environ, **env, **extra}.items() if v is not None}  # None: unset it here
        self.proc = spawn(cmd, Path(log_path), env, append=True)
        return self.proc.wait()

    def stop(self, timeout: float) -> None:
        if self.proc is not None:
            stop_in_order([self.proc], timeout)

    def where(self) -> str:
        import ray

        return f"{ray.util.get_node_ip_address()}:{ray.get_runtime_context().get_node_id()[:6]}"

    def node(self) -> tuple[str, str]:
        import ray

        return ray.get_runtime_context().get_node_id(), ray.util.get_node_ip_address()


def forwarded_env(env: dict | None = None) -> dict:
    """The run's DDS settings from env (default: this process's); a None value unsets the variable."""
    env = os.environ if env is None else env
    return {k: v for k, v in env.items() if k.startswith(FORWARDED_ENV_PREFIXES)} | {"PYTHONUNBUFFERED": "1"}


class RayCluster:
    """A Ray cluster: the one at address (`ray start --head`, KubeRay, `ray up`, a Slurm job), or
    without one a local cluster of this machine's CPUs, stopped again by close()."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        import logging

        import ray

        if address and address != "auto":
            _refuse_unreachable(address)
        try:
            if address:
                ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False)
            else:
                ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, logging_level=logging.ERROR,
                         log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ConfigError(f"--ray {address or ''}: no Ray cluster to join ({str(e).splitlines()[0]})") from None
        self.address = address or "a local cluster"
        # Only `run` is retried on a restarted actor; a question to a dead one just fails.
        asks = {name: ray.method(max_task_retries=0)(getattr(_ProcessHost, name)) for name in ("stop", "where", "node")}
        self._host = ray.remote(max_concurrency=3)(type("ProcessHost", (_ProcessHost,), asks))

    def nodes(self) -> list[dict]:
        import ray

        return [n for n in ray.nodes() if n["Alive"]]

    def hosts(self) -> list[str]:
        return sorted({n["NodeManagerAddress"] for n in self.nodes()})

    def describe(self) -> str:
        nodes = self.nodes()
        cpus = sum(n["Resources"].get("CPU", 0) for n in nodes)
        gpus = sum(n["Resources"].get("GPU", 0) for n in nodes)
        return f"Ray cluster at {self.address}: {len(nodes)} nodes, {cpus:g} CPUs, {gpus:g} GPUs"

    def refuse_unmeetable(self, requests: dict[str, Resources]) -> None:
        """Each request must fit one live node; otherwise Ray would queue it for ever."""
        nodes = self.nodes()
        for what, res in requests.items():
            if not any(n["Resources"].get("CPU", 0) >= res.cpus and n["Resources"].get("GPU", 0) >= res.gpus
                       for n in nodes):
                have = ", ".join(f"{n['Resources'].get('CPU', 0):g} CPU/{n['Resources'].get('GPU', 0):g} GPU"
                                 for n in nodes)
                raise ConfigError(f"{what} asks for {res}, which no node of the cluster has (its nodes: {have})")

    def refuse_too_small(self, requests: dict[str, Resources]) -> None:
        """Requests that must all run at once (a run's nodes) must fit the cluster together."""
        nodes = self.nodes()
        cpus, gpus = (sum(n["Resources"].get(k, 0) for n in nodes) for k in ("CPU", "GPU"))
        need = Resources(sum(r.cpus for r in requests.values()), sum(r.gpus for r in requests.values()))
        if need.cpus > cpus or need.gpus > gpus:
            asks = ", ".join(f"{what} {res}" for what, res in requests.items())
            raise ConfigError(f"{asks}: {need} together, more than the cluster's {cpus:g} CPU and {gpus:g} GPU")

    def refuse_unshared(self, path: Path) -> None:
        """path must be the same directory on every node (NFS, a mounted bucket): a marker written
        here must be seen by a task on each node."""
        import ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        marker = Path(path).resolve() / f".rswa-shared-{uuid.uuid4().hex[:8]}"
        marker.write_text("")
        try:
            sees = ray.remote(num_cpus=0)(os.path.exists)
            checks = {n["NodeManagerAddress"] + ":" + n["NodeID"][:6]: sees.options(
                scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote(str(marker))
                for n in self.nodes()}
            blind = [node for node, seen in zip(checks, ray.get(list(checks.values()), timeout=120)) if not seen]
        finally:
            marker.unlink()
        if blind:
            raise ConfigError(f"{path} is not on storage every node shares: nodes {', '.join(blind)} do not see it "
                              f"(docs/cluster.md, shared storage)")

    def place(self, name: str, resources: Resources | None = None, near: RayProcess | None = None,
              spread: bool = False, restarts: int = -1) -> RayProcess:
        """An actor for one process, placed where resources are free: near, on that process's node;
        spread, on a node with few others. restarts: how often Ray may restart it elsewhere when
        its node dies (-1: always)."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        res = resources or Resources()
        strategy = "SPREAD" if spread else "DEFAULT"
        if near is not None:
            strategy = NodeAffinitySchedulingStrategy(near.node(timeout=300)[0], soft=False)
        return RayProcess(name, self._host.options(num_cpus=res.cpus, num_gpus=res.gpus, max_restarts=restarts,
                                                   max_task_retries=-1, scheduling_strategy=strategy).remote())

    def start(self, name: str, cmd: Sequence[str], log_path: Path, env: dict | None = None,
              resources: Resources | None = None, near: RayProcess | None = None, spread: bool = False,
              append: bool = True, own_session: bool = False, restarts: int = -1) -> RayProcess:
        """Logs always append (a restarted process continues its log); no terminal reaches a node."""
        return self.place(name, resources, near, spread, restarts).run(cmd, log_path, env)

    def close(self) -> None:
        import ray

        ray.shutdown()


def _refuse_unreachable(address: str, timeout: float = 5.0) -> None:
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--ray {address}: an address is HOST:PORT (the head's GCS, 6379 by default) or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise ConfigError(f"--ray {address}: cannot reach a Ray cluster there ({e.strerror or e})") from None


def connect(address: str | None) -> Local | RayCluster:
    """--ray absent (None): this machine; --ray without an address (''): a local Ray cluster."""
    return Local() if address is None else RayCluster(address or None)
