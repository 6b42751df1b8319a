"""`rswa experiment --ray` and `rswa train --ray` on a real Ray cluster of several nodes on this
machine (ray.cluster_utils.Cluster, each node its own raylet with its own CPUs): a grid and a
training run that lose a node in the middle and finish anyway, Ctrl-C that leaves nothing behind,
and the refusals."""

import os
import re
import signal
import subprocess
import sys
import uuid

import pytest
import yaml
from helpers import wait_for

from rswa_core.run.run_dir import (CHECKPOINT, EPISODES, EVALUATIONS, PROGRESS, RUNNER_LOG, SUMMARY, node_log,
                                   read_jsonl, read_summary)

pytestmark = pytest.mark.process

CELL_STEPS, CELL_CHECKPOINT = 1500, 500
# What a run trains: the default config with small networks, so that the Ray mechanics, not the
# updates, take the time.
LIGHT = ["network.hidden=[32,32]", "ensemble.k=2", "sac.batch_size=64", "warmup_steps=200", "eval_episodes=2",
         "stop_at_return=null"]
GRID = {
    "name": "ray-grid",
    "config": "default",
    "set": {"stop_at_return": None, "total_env_steps": CELL_STEPS, "warmup_steps": 200, "eval_every": 500,
            "eval_episodes": 2, "network.hidden": [32, 32], "ensemble.k": 3, "threads": 1},
    "grid": {"env": ["InvertedPendulum-v5"], "algo": ["td3"], "weighting": ["rswa"], "seed": [0, 1]},
    "resources": {"cpus": 1},
    "checkpoint_every": CELL_CHECKPOINT,
}


@pytest.fixture
def cluster(ros_env, monkeypatch):
    """A Ray cluster whose head has no CPUs, so that every process runs on a node a test adds; its
    raylets inherit the test's DDS settings as `ray start` on a host inherits the host's."""
    from ray.cluster_utils import Cluster

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, ros_env[key])
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    yield c
    c.shutdown()


def rswa(args, env, log_path):
    return subprocess.Popen([sys.executable, "-m", "rswa_tools.cli", *args], env=env, stdout=open(log_path, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def finished(proc, log_path, timeout):
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return log_path.read_text()


def node_of(output: str, name: str) -> str | None:
    """The short node id a process was last placed on, from the driver's placement lines."""
    found = re.findall(rf"\b{re.escape(name)} on [\d.]+:(\w+)", output)
    return found[-1] if found else None


def test_a_grid_loses_a_node_and_its_cells_continue_on_another(cluster, ros_env, tmp_path):
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    cluster.wait_for_nodes()
    spec, out, log = tmp_path / "grid.yaml", tmp_path / "exp", tmp_path / "experiment.log"
    spec.write_text(yaml.safe_dump(GRID))
    proc = rswa(["experiment", str(spec), "--out", str(out), "--ray", cluster.address], ros_env, log)
    runs = [out / "InvertedPendulum-v5" / "td3-rswa" / f"seed{s}" for s in (0, 1)]

    def between_checkpoints(run):
        return (run / CHECKPOINT).exists() and not read_summary(run).get("finished")

    # Both nodes are mid-cell: one of the two cells dies with the node.
    wait_for(lambda: sum(between_checkpoints(r) for r in runs) == 2, 300, "a cell on each node past a checkpoint",
             proc)
    cluster.remove_node(nodes[0])
    output = finished(proc, log, 600)
    assert proc.returncode == 0, output
    assert "2/2 cells finished" in output
    resumed = [r for r in runs if any("resumed at env step" in line for line in (r / RUNNER_LOG).read_text()
                                      .splitlines())]
    assert resumed, f"no cell continued from its checkpoint after its node was removed: {output}"
    for run in runs:
        steps = [e["env_steps"] for e in read_jsonl(run / EVALUATIONS)]
        assert steps == list(range(500, CELL_STEPS + 1, 500)), f"{run}: evaluations lost or repeated"
        assert read_summary(run)["env_steps"] == CELL_STEPS


def test_a_run_loses_an_actors_node_and_the_actor_rejoins_from_another(cluster, ros_env, tmp_path):
    """The learner on one node, an actor on each of two others; the node of actor-0 is removed.
    Every node finds the others through the discovery server rswa starts beside the learner."""
    nodes = {node.node_id[:6]: node for node in [cluster.add_node(num_cpus=1) for _ in range(3)]}
    cluster.wait_for_nodes()
    out, log = tmp_path / "run", tmp_path / "train.log"
    proc = rswa(["train", "--ray", cluster.address, "--discovery-server", "--steps", "4000",
                 *[a for kv in LIGHT for a in ("--set", kv)], "--out", str(out)], ros_env, log)

    def episodes_of(actor):  # a restarted actor-0 rejoins under its own id
        if not (out / EPISODES).exists():
            return []
        return [e for e in read_jsonl(out / EPISODES) if e["actor_id"] == actor]

    wait_for(lambda: episodes_of("actor-0") and episodes_of("actor-1"), 300, "episodes from both actors", proc)
    output = log.read_text()
    assert "discovery server on" in output
    learner_node, doomed = node_of(output, "learner"), node_of(output, "actor-0")
    assert doomed in nodes and doomed != learner_node, output
    before = len(episodes_of("actor-0"))
    cluster.remove_node(nodes[doomed])
    wait_for(lambda: node_of(log.read_text(), "actor-0") != doomed, 120, "actor-0 placed on another node", proc)
    wait_for(lambda: len(episodes_of("actor-0")) > before, 300, "an episode from the restarted actor-0", proc)
    print(f"actor-0 back at {(out / PROGRESS).read_text()}")  # the margin the budget left
    output = finished(proc, log, 600)
    assert proc.returncode == 0, output
    summary = read_summary(out)
    assert summary["finished"] and summary["env_steps"] == 4000, summary
    starts = re.findall(r"\]: (\S+) \(incarnation (\d+)\) on InvertedPendulum-v5", node_log(out, "actor-0").read_text())
    assert [a for a, _ in starts] == ["actor-0", "actor-0"] and int(starts[1][1]) > int(starts[0][1]), \
        f"actor-0's log holds both of its starts, under its own id, the second a newer incarnation: {starts}"
    assert summary["transport"]["rejoined"] == 1, summary["transport"]
    assert {e["actor_id"] for e in read_jsonl(out / EPISODES)} == {"actor-0", "actor-1"}


def _marked(mark: str) -> list[str]:
    """Processes whose environment holds mark: what this test's run started, Ray's own included."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                if mark.encode() in f.read():
                    found.append(open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()[:120])
        except OSError:
            pass
    return found


def test_ctrl_c_stops_every_node_and_the_local_cluster_and_the_run_resumes(ros_env, tmp_path):
    mark = f"RSWA_TEST_RUN={uuid.uuid4().hex}"
    env = {**ros_env, mark.split("=")[0]: mark.split("=")[1]}
    out, log = tmp_path / "run", tmp_path / "train.log"
    proc = rswa(["train", "--ray", "--steps", "2000", *[a for kv in LIGHT for a in ("--set", kv)],
                 "--checkpoint-every", "500", "--out", str(out)], env, log)
    try:
        wait_for(lambda: (out / CHECKPOINT).exists(), 300, "the run's first checkpoint", proc)
        os.kill(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends the launcher
        output = finished(proc, log, 120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, output
    left = _marked(mark)
    assert not left, f"left behind after Ctrl-C: {left}"
    assert not read_summary(out)["finished"]
    steps = read_summary(out)["env_steps"]

    proc = rswa(["train", "--ray", "--resume", str(out)], env, log)
    output = finished(proc, log, 600)
    assert proc.returncode == 0, output
    assert read_summary(out)["finished"] and read_summary(out)["env_steps"] == 2000
    evaluations = [e["env_steps"] for e in read_jsonl(out / EVALUATIONS)]
    # in order across the stop (the final policy's evaluation may repeat the last scheduled one's step)
    assert evaluations == sorted(evaluations) and evaluations[-1] == 2000 and steps < 2000
    assert not _marked(mark)


def test_ctrl_c_stops_a_grids_cells_and_the_local_cluster(ros_env, tmp_path):
    mark = f"RSWA_TEST_RUN={uuid.uuid4().hex}"
    env = {**ros_env, mark.split("=")[0]: mark.split("=")[1]}
    spec, out, log = tmp_path / "grid.yaml", tmp_path / "exp", tmp_path / "experiment.log"
    spec.write_text(yaml.safe_dump(GRID))
    proc = rswa(["experiment", str(spec), "--out", str(out), "--ray"], env, log)
    try:
        wait_for(lambda: list(out.glob(f"**/{CHECKPOINT}")), 300, "a cell's first checkpoint", proc)
        os.kill(proc.pid, signal.SIGINT)
        output = finished(proc, log, 120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and "interrupted; run it again to continue" in output, output
    assert not _marked(mark), f"left behind after Ctrl-C: {_marked(mark)}"


@pytest.mark.parametrize("args, message", [
    (["train", "--ray", "127.0.0.1:1"], "--ray 127.0.0.1:1: cannot reach a Ray cluster there"),
    (["train", "--ray", "nonsense"], "an address is HOST:PORT"),
    (["train", "--ray", "--local"], "--ray cannot honour --local"),
    (["train", "--ray", "--robots", "r0"], "--ray cannot honour --robots"),
    (["train", "--discovery-server"], "--discovery-server apply to --ray runs only"),
    (["experiment", "small-td3-mujoco", "--ray", "--parallel", "2"], "--parallel and --ray"),
])
def test_ray_flags_it_cannot_honour_get_one_line(ros_env, tmp_path, args, message):
    done = subprocess.run([sys.executable, "-m", "rswa_tools.cli", *args, *(["--out", str(tmp_path / "o")])],
                          env=ros_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_a_resource_request_no_node_meets_is_refused_naming_it(ros_env, tmp_path):
    spec = tmp_path / "gpu.yaml"
    spec.write_text(yaml.safe_dump({**GRID, "resources": {"cpus": 1, "gpus": 1}}))
    done = subprocess.run([sys.executable, "-m", "rswa_tools.cli", "experiment", str(spec), "--out",
                           str(tmp_path / "exp"), "--ray"], env=ros_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "each cell asks for 1 CPU and 1 GPU, which no node of the cluster has" in done.stderr, done.stderr
    assert not (tmp_path / "exp" / "InvertedPendulum-v5" / "td3-rswa" / "seed0" / SUMMARY).exists()
