"""`rswa train`: one learner and N actor processes on this machine, with a progress line from the
learner's stats topic, and a clean shutdown of all of them on completion or Ctrl-C."""

from __future__ import annotations

import math
import secrets
import sys
import time
from pathlib import Path

from rswa_core.config import TrainConfig
from rswa_core.seeds import actor_seed
from rswa_core.progress import Progress, RecentRate, progress_line, summary_line
from rswa_core.run_dir import BAG, CHECKPOINT, LOGS, SUMMARY, node_log, read_config, read_summary, resumed_bag
from rswa_tools.supervise import spawn, stop_in_order


def node_commands(run_dir: Path, actors: int, cfg: TrainConfig, record: bool, bag: Path, seed_from: str | None,
                  save_replay: bool, foxglove: bool, checkpoint_every: int, key_file: str | None = None,
                  run_id: str = "", robots: list[str] = ()) -> list[tuple[str, list[str]]]:
    """The nodes of a run on this machine, in start order. The learner continues run_dir, which holds
    the run's config (a new run) or its checkpoint too (--resume). key_file: learner and actors sign
    and check what they send and act on, for run_id. robots: actor i steps the robot under robots[i]."""
    py = sys.executable
    signing = ["-p", f"key_file:={Path(key_file).resolve()}", "-p", f"run_id:={run_id}"] if key_file else []
    learner = [py, "-m", "rswa_learner.learner_node", "--ros-args", "-p", f"resume:={run_dir}",
               "-p", f"checkpoint_every:={checkpoint_every}"]
    if seed_from:
        learner += ["-p", f"seed_from:={seed_from}"]
    if save_replay:
        learner += ["-p", "save_replay:=true"]
    learner += signing
    cmds = []
    if record:  # first, so that it is subscribed before any transition is sent
        cmds.append(("recorder", [py, "-m", "rswa_recorder.recorder_node", "--ros-args", "-p", f"bag:={bag}"]))
    cmds.append(("learner", learner))
    if foxglove:
        cmds.append(("foxglove", [py, "-m", "rswa_tools.cli", "foxglove"]))
    for i in range(actors):
        cmds.append((f"actor-{i}", [py, "-m", "rswa_actor.actor_node", "--ros-args", "-p", f"env:={cfg.env}",
                                    "-p", f"seed:={actor_seed(cfg.seed, i)}", "-p", f"actor_id:=actor-{i}",
                                    "-p", f"min_subscribers:={2 if record else 1}", *signing,
                                    *(["-p", f"robot_namespace:={robots[i]}"] if robots else [])]))
    return cmds


def train(run_dir: Path, actors: int, record: bool = True, seed_from: str | None = None,
          save_replay: bool = False, foxglove: bool = False, checkpoint_every: int = 5000,
          key_file: str | None = None, robots: list[str] = ()) -> int:
    """Runs the nodes of the run in run_dir (see node_commands) until the learner is done or Ctrl-C."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rswa_msgs.msg import LearnerStats
    from rswa_ros import topics
    from rswa_core.signals import stop_on_signals

    cfg = read_config(run_dir)
    resumed = (run_dir / CHECKPOINT).exists()
    bag = resumed_bag(run_dir) if resumed else run_dir / BAG
    logs = run_dir / LOGS
    logs.mkdir(parents=True, exist_ok=True)
    run_id = f"{run_dir.name}-{secrets.token_hex(4)}"  # new per start: a resumed run refuses the old one's messages
    print(f"rswa train: {cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, "
          f"{actors} actors, {cfg.total_env_steps} env steps -> {run_dir}"
          + (f"; signed, run id {run_id}" if key_file else ""), flush=True)
    procs = {name: spawn(cmd, node_log(run_dir, name), own_session=True)
             for name, cmd in node_commands(run_dir, actors, cfg, record, bag, seed_from, save_replay, foxglove,
                                                 checkpoint_every, key_file, run_id, robots)}

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("rswa_train_monitor")
    last: list[LearnerStats] = []
    node.create_subscription(LearnerStats, topics.STATS, lambda m: last.append(m), topics.TELEMETRY_QOS)
    interrupted = stop_on_signals()
    printed, rate = 0.0, RecentRate()
    try:
        while not interrupted.is_set() and procs["learner"].poll() is None:
            rclpy.spin_once(node, timeout_sec=0.2)
            if last and time.monotonic() - printed > 5.0:
                printed = time.monotonic()
                print(progress_line(stats_progress(last[-1], cfg.total_env_steps, rate.add(last[-1].env_steps))),
                      flush=True)
                del last[:-1]
            dead = [n for n, p in procs.items() if n.startswith("actor") and p.poll() is not None]
            if dead and len(dead) == actors:
                print(f"rswa train: all actors exited (see {logs}); stopping", file=sys.stderr)
                break
    finally:
        # Learner first (it checkpoints and writes the summary), then the actors, the recorder last.
        order = ["learner", *[n for n in procs if n.startswith("actor")], "foxglove", "recorder"]
        stop_in_order([procs[name] for name in order if name in procs], timeout=60)
        node.destroy_node()
        rclpy.try_shutdown()
    if (run_dir / SUMMARY).exists():
        print(f"rswa train: {summary_line(read_summary(run_dir))}; run dir {run_dir}", flush=True)
    code = procs["learner"].returncode
    if code not in (0, None) and not interrupted.is_set():
        print(f"rswa train: the learner exited with {code}; its log: {node_log(run_dir, 'learner')}", file=sys.stderr)
        return 1
    return 130 if interrupted.is_set() else 0


def stats_progress(s, total: int, env_steps_per_s: float) -> Progress:
    """The progress line's view of a LearnerStats message."""
    target = None if math.isnan(s.stop_at_return) else s.stop_at_return
    return Progress(s.env_steps, total, s.update_step, env_steps_per_s, s.updates_per_s, s.eval_return,
                    s.eval_best_return, s.eval_best_env_steps, target,
                    extra=f"ratio {s.update_to_data_ratio:4.2f}  actors {s.num_actors}  policy v{s.policy_version}")
