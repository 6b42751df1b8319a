"""`rswa train`: one learner and N actor processes on this machine, with a progress line from the
learner's stats topic, and a clean shutdown of all of them on completion or Ctrl-C."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

from .core.config import load_config, load_run_config, overrides_from_items
from .procs import die_with_parent


def _ros_list(items: list[str]) -> str:
    return "[" + ",".join("'" + i.replace("'", "") + "'" for i in items) + "]"


def node_commands(config: str, overrides: list[str], out: Path, actors: int, seed: int, env: str,
                  resume: bool, record: bool, seed_from: str | None, save_replay: bool,
                  foxglove: bool = False) -> list[tuple[str, list[str]]]:
    py = sys.executable
    learner = [py, "-m", "rswa_learner.ros.learner_node", "--ros-args"]
    learner += ["-p", f"resume:={out}"] if resume else ["-p", f"config:={config}", "-p", f"out:={out}",
                                                         "-p", f"overrides:={_ros_list(overrides or [''])}"]
    if seed_from:
        learner += ["-p", f"seed_from:={seed_from}"]
    if save_replay:
        learner += ["-p", "save_replay:=true"]
    cmds = []
    if record:  # first, so that it is subscribed before any transition is sent
        bag = out / "bag"
        if resume:
            bag = out / f"bag-resumed-{time.strftime('%Y%m%d-%H%M%S')}"
        cmds.append(("recorder", [py, "-m", "rswa_learner.ros.recorder_node", "--ros-args", "-p", f"bag:={bag}"]))
    cmds.append(("learner", learner))
    if foxglove:
        cmds.append(("foxglove", [py, "-m", "rswa_learner.cli", "foxglove"]))
    for i in range(actors):
        cmds.append((f"actor-{i}", [py, "-m", "rswa_actor.actor_node", "--ros-args", "-p", f"env:={env}",
                                    "-p", f"seed:={seed + 1000 * (i + 1)}", "-p", f"actor_id:=actor-{i}",
                                    "-p", f"min_subscribers:={2 if record else 1}"]))
    return cmds


def train(config: str, overrides: list[str], out: Path | None, actors: int, resume: str | None = None,
          record: bool = True, seed_from: str | None = None, save_replay: bool = False,
          foxglove: bool = False) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rswa_msgs.msg import LearnerStats

    from .ros import topics

    if resume:
        out = Path(resume)
        cfg = load_run_config(out)
    else:
        cfg = load_config(config, overrides_from_items(overrides))  # fail here, before any process starts
        out = out or Path("runs") / f"{cfg.algo}-{cfg.ensemble.weighting}-{cfg.env.replace(':', '_')}-" \
                                    f"{time.strftime('%Y%m%d-%H%M%S')}"
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    print(f"rswa train: {cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}, "
          f"{actors} actors, {cfg.total_env_steps} env steps -> {out}", flush=True)
    procs: dict[str, subprocess.Popen] = {}
    for name, cmd in node_commands(config, overrides, out, actors, cfg.seed, cfg.env, bool(resume), record,
                                   seed_from, save_replay, foxglove):
        log = open(logs / f"{name}.log", "w")
        # Own session: a terminal's Ctrl-C reaches the launcher only, which stops the nodes in order.
        # die_with_parent: a launcher killed outright takes its nodes with it.
        procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                       preexec_fn=die_with_parent)

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("rswa_train_monitor")
    last: list[LearnerStats] = []
    node.create_subscription(LearnerStats, topics.STATS, lambda m: last.append(m), topics.TELEMETRY_QOS)
    interrupted = False

    def on_sigint(signum, frame):
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGINT, on_sigint)
    signal.signal(signal.SIGTERM, on_sigint)
    printed = 0.0
    try:
        while not interrupted and procs["learner"].poll() is None:
            rclpy.spin_once(node, timeout_sec=0.2)
            if last and time.monotonic() - printed > 5.0:
                printed = time.monotonic()
                print(progress_line(last[-1], cfg.total_env_steps), flush=True)
                del last[:-1]
            dead = [n for n, p in procs.items() if n.startswith("actor") and p.poll() is not None]
            if dead and len(dead) == actors:
                print(f"rswa train: all actors exited (see {logs}); stopping", file=sys.stderr)
                break
    finally:
        # Learner first (it checkpoints and writes the summary), then the actors, the recorder last.
        order = ["learner", *[n for n in procs if n.startswith("actor")], "foxglove", "recorder"]
        for name in order:
            p = procs.get(name)
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
                if name == "learner":
                    try:
                        p.wait(timeout=60)
                    except subprocess.TimeoutExpired:
                        p.kill()
        deadline = time.monotonic() + 60
        for p in procs.values():
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 1))
            except subprocess.TimeoutExpired:
                p.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    summary_path = out / "summary.json"
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        print(f"rswa train: {'finished' if summary['finished'] else 'stopped'} after {summary['env_steps']} env "
              f"steps and {summary['update_step']} updates; eval return {summary['eval_return']:.1f}; "
              f"run dir {out}", flush=True)
    code = procs["learner"].returncode
    if code not in (0, None) and not interrupted:
        print(f"rswa train: the learner exited with {code}; its log: {logs / 'learner.log'}", file=sys.stderr)
        return 1
    return 130 if interrupted else 0


def progress_line(s, total: int) -> str:
    pct = 100.0 * s.env_steps / max(total, 1)
    ev = f"{s.eval_return:8.1f}" if not math.isnan(s.eval_return) else "       -"
    return (f"  {pct:5.1f}%  env steps {s.env_steps:>8}  updates {s.update_step:>8}  "
            f"{s.env_steps_per_s:6.0f} steps/s  {s.updates_per_s:6.0f} upd/s  ratio {s.update_to_data_ratio:5.2f}  "
            f"actors {s.num_actors}  critic loss {s.critic_loss:8.3f}  eval {ev}  policy v{s.policy_version}")
