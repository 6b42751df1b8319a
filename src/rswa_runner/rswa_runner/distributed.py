"""`rswa train`: one learner and N actor processes, on this machine or placed by a Ray cluster, with a
progress line from the learner's stats topic, and a clean shutdown of all of them on completion or
Ctrl-C. DDS carries every message either way; Ray only places and supervises."""

from __future__ import annotations

import os
import secrets
import sys
import time
from pathlib import Path

from rswa_core.config import TrainConfig
from rswa_core.options import default
from rswa_bringup.nodes import train_nodes
from rswa_core.progress import Progress, RecentRate, progress_line
from rswa_core.run.run_dir import (BAG, CHECKPOINT, LOGS, SUMMARY, node_log, read_config, read_summary, resumed_bag,
                                   summary_line)
from rswa_runner.placement import (DISCOVERY_SERVER_PORT, Local, RayCluster, Resources,
                                  discovery_server_command, stop_together)

ACTOR_CPUS = 0.5  # an actor steps one env: half a core leaves the learner its own on a 2-core node


def node_commands(run_dir: Path, actors: int, cfg: TrainConfig, record: bool, bag: Path, save_replay: bool,
                  foxglove: list[str] | None, checkpoint_every: int, key_file: str | None = None,
                  run_id: str = "", robots: list[str] = (), use_sim_time: bool = False) -> list[tuple[str, list[str]]]:
    """The processes of a run on this machine, in start order: the nodes train.launch.py starts
    (rswa_bringup.nodes.train_nodes), the learner continuing run_dir, which holds the run's config
    (a new run) or its checkpoint too (--resume); and foxglove, the command of a Foxglove bridge to
    start beside them (the rswa CLI's), or None."""
    learner = {"resume": str(run_dir), "checkpoint_every": checkpoint_every, "save_replay": save_replay}
    nodes = train_nodes(cfg, actors, learner, record, bag, key_file, run_id, robots, use_sim_time)
    cmds = [(node.role, node.command()) for node in nodes]
    if foxglove:
        cmds.insert(len(cmds) - actors, ("foxglove", foxglove))  # after the learner, before the actors
    return cmds


def train(run_dir: Path, actors: int, record: bool = True, save_replay: bool = default("save_replay"),
          foxglove: list[str] | None = None, checkpoint_every: int = default("checkpoint_every"),
          key_file: str | None = None, robots: list[str] = (),
          hosts: Local | RayCluster | None = None, discovery_server: bool = False,
          actor_cpus: float = ACTOR_CPUS, use_sim_time: bool = False) -> int:
    """Runs the nodes of the run in run_dir (see node_commands) until the learner is done or Ctrl-C.
    hosts: where they run (default this machine). On Ray, discovery_server (always on when the
    cluster spans hosts) starts a Fast DDS discovery server beside the learner for every node."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rswa_msgs.msg import LearnerStats
    from rswa_ros import topics
    from rswa_core.signals import stop_on_signals

    hosts = hosts or Local()
    cfg = read_config(run_dir)
    resumed = (run_dir / CHECKPOINT).exists()
    bag = resumed_bag(run_dir) if resumed else run_dir / BAG
    logs = run_dir / LOGS
    logs.mkdir(parents=True, exist_ok=True)
    run_id = f"{run_dir.name}-{secrets.token_hex(4)}"  # new per start: a resumed run refuses the old one's messages
    print(f"rswa train: {cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, "
          f"{actors} actors, {cfg.total_env_steps} env steps -> {run_dir}"
          + (f"; signed, run id {run_id}" if key_file else ""), flush=True)
    cmds = node_commands(run_dir, actors, cfg, record, bag, save_replay, foxglove, checkpoint_every,
                         key_file, run_id, robots, use_sim_time)
    if isinstance(hosts, RayCluster):
        procs = place_on_ray(hosts, dict(cmds), run_dir, cfg, discovery_server, actor_cpus)
    else:
        procs = {name: hosts.start(name, cmd, node_log(run_dir, name), own_session=True) for name, cmd in cmds}

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("rswa_train_monitor")
    last: list[LearnerStats] = []
    node.create_subscription(LearnerStats, topics.STATS, lambda m: last.append(m), topics.TELEMETRY_QOS)
    interrupted = stop_on_signals()
    printed, rate = 0.0, RecentRate()
    placed: dict[str, str] = {}  # on Ray: the node of each process, printed when it is placed or moves
    try:
        while not interrupted.is_set() and procs["learner"].poll() is None:
            rclpy.spin_once(node, timeout_sec=0.2)
            if isinstance(hosts, RayCluster):
                moved = {n: w for n, w in ((n, p.where()) for n, p in procs.items())
                         if w not in ("queued", placed.get(n))}
                if moved:
                    placed.update(moved)
                    print("rswa train: " + ", ".join(f"{n} on {w}" for n, w in moved.items()), flush=True)
            if last and time.monotonic() - printed > 5.0:
                printed = time.monotonic()
                print(progress_line(stats_progress(last[-1], cfg, rate.add(last[-1].env_steps))),
                      flush=True)
                del last[:-1]
            dead = [n for n, p in procs.items() if n.startswith("actor") and p.poll() is not None]
            if dead and len(dead) == actors:
                print(f"rswa train: all actors exited (see {logs}); stopping", file=sys.stderr)
                break
    finally:
        # Learner first (it checkpoints and writes the summary), then the actors together, the
        # recorder after them (it records what they sent last), the discovery server last.
        order = [["learner"], [n for n in procs if n.startswith("actor")] + ["foxglove"], ["recorder"],
                 ["discovery-server"]]
        for names in order:
            stop_together([procs[name] for name in names if name in procs], timeout=60)
        node.destroy_node()
        rclpy.try_shutdown()
    if (run_dir / SUMMARY).exists():
        print(f"rswa train: {summary_line(read_summary(run_dir))}; run dir {run_dir}", flush=True)
    code = procs["learner"].returncode
    if code not in (0, None) and not interrupted.is_set():
        print(f"rswa train: the learner exited with {code}; its log: {node_log(run_dir, 'learner')}", file=sys.stderr)
        return 1
    return 130 if interrupted.is_set() else 0


def place_on_ray(cluster: RayCluster, cmds: dict[str, list[str]], run_dir: Path, cfg: TrainConfig,
                 discovery_server: bool, actor_cpus: float) -> dict:
    """The learner where its resources are (a GPU for device cuda), the recorder and the discovery
    server beside it, the actors spread over the nodes and restarted elsewhere when theirs dies.
    The learner is placed before any process starts, so that every process can be pointed at the
    discovery server on its node."""
    learner_needs = Resources(1.0, 1.0 if cfg.device == "cuda" else 0.0)
    actor_names = [n for n in cmds if n.startswith("actor")]
    cluster.refuse_unmeetable({"the learner": learner_needs, "each actor": Resources(actor_cpus)})
    cluster.refuse_too_small({"the learner": learner_needs, f"{len(actor_names)} actors":
                              Resources(actor_cpus * len(actor_names))})
    cluster.refuse_unshared(run_dir)
    learner = cluster.place("learner", learner_needs, restarts=0)
    env = dict(os.environ)
    learner_ip = learner.node(timeout=300)[1]
    procs: dict = {}
    if discovery_server or len(cluster.hosts()) > 1:
        port = DISCOVERY_SERVER_PORT + int(os.environ.get("ROS_DOMAIN_ID", "0"))
        procs["discovery-server"] = cluster.place("discovery-server", Resources(0.0), near=learner, restarts=0).run(
            discovery_server_command(learner_ip, port), node_log(run_dir, "discovery-server"))
        env.update(ROS_DISCOVERY_SERVER=f"{learner_ip}:{port}", ROS_AUTOMATIC_DISCOVERY_RANGE=None)
        os.environ["ROS_DISCOVERY_SERVER"] = env["ROS_DISCOVERY_SERVER"]  # this process's monitor too
        os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        print(f"rswa train: Fast DDS discovery server on {learner_ip}:{port}", flush=True)
    procs["learner"] = learner.run(cmds["learner"], node_log(run_dir, "learner"), env)
    if "recorder" in cmds:
        procs["recorder"] = cluster.place("recorder", Resources(0.0), near=learner, restarts=0).run(
            cmds["recorder"], node_log(run_dir, "recorder"), env)
    for name in actor_names:  # restarted, it rejoins under its id as a new incarnation
        procs[name] = cluster.start(name, cmds[name], node_log(run_dir, name), env, Resources(actor_cpus), spread=True)
    return procs


def stats_progress(s, cfg, env_steps_per_s: float) -> Progress:
    """The progress line's view of a LearnerStats message, with the budget and target of the run's
    config (read here already: the message's stop_at_return is for watchers without it)."""
    return Progress(s.env_steps, cfg.total_env_steps, s.update_step, env_steps_per_s, s.updates_per_s, s.eval_return,
                    s.eval_best_return, s.eval_best_env_steps, cfg.stop_at_return,
                    extra=f"ratio {s.update_to_data_ratio:4.2f}  actors {s.num_actors}  policy v{s.policy_version}")
