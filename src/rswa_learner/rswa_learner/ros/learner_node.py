"""The learner node: transitions in, RSWA updates on their own thread, weights / stats / flow control out.

    ros2 run rswa_learner learner --ros-args -p config:=default -p out:=runs/demo
    rswa-learner --ros-args -p config:=td3-rswa -p overrides:="['env=Hopper-v5','ensemble.k=10']"
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rswa_msgs.msg import ActorStatus, EpisodeReturn, FlowControl, LearnerStats, PolicyWeights, TransitionBatch

from ..core.acting import PolicyActor
from ..core.buffers import ReplayBuffer, RolloutBuffer
from ..core.checkpoint import load_checkpoint, save_checkpoint
from ..core.config import ConfigError, load_config, load_run_config, overrides_from_items, to_dict
from ..core.factory import make_learner
from ..core.loop import evaluate
from ..run_files import EVALUATIONS, append_jsonl, keep_until
from ..core.networks import ActionScale
from ..tensorboard import EventWriter
from . import topics
from .convert import BatchError, weights_to_msg
from .intake import Intake, flow_budget
from .params import declare_parameters

PARAMETERS = {  # name: (default, description)
    "config": ("default", "YAML file or shipped config name"),
    "overrides": ([""], "config overrides as KEY=VALUE, e.g. ensemble.k=10"),
    "out": ("", "run directory (default runs/<algo>-<weighting>-<env>-<time>)"),
    "resume": ("", "run directory to continue from its latest checkpoint"),
    "publish_every": (50, "updates between policy broadcasts"),
    "checkpoint_every": (5000, "updates between checkpoints (also written on shutdown)"),
    "stats_period": (1.0, "seconds between LearnerStats messages"),
    "max_lead_steps": (0, "env steps actors may run ahead of the update-to-data ratio (0: 4 batches per actor)"),
    "heartbeat_timeout": (5.0, "seconds of silence after which an actor counts as gone"),
    "save_replay": (False, "also checkpoint the replay buffer, so --resume continues with it"),
    "seed_from": ("", "bag whose recorded transitions fill the replay buffer before training"),
}


class LearnerNode(Node):
    def __init__(self):
        super().__init__("rswa_learner")
        p = declare_parameters(self, PARAMETERS)
        self.params = p
        resume = p["resume"]
        if resume:
            self.run_dir = Path(resume)
            cfg = load_run_config(self.run_dir)
        else:
            cfg = load_config(p["config"], overrides_from_items(p["overrides"]))
            name = f"{cfg.algo}-{cfg.ensemble.weighting}-{cfg.env.replace(':', '_')}-{time.strftime('%Y%m%d-%H%M%S')}"
            self.run_dir = Path(p["out"] or Path("runs") / name)
        self.cfg = cfg
        from rswa_actor.envs import make_env  # the learner's own evaluation env

        self.eval_env = make_env(cfg.env, cfg.seed + 10_000)
        space = self.eval_env.observation_space, self.eval_env.action_space
        self.obs_dim, self.action_dim = space[0].shape[0], space[1].shape[0]
        self.scale = ActionScale(space[1].low, space[1].high)
        self.learner = make_learner(cfg, self.obs_dim, self.action_dim, space[1].low, space[1].high)
        self.on_policy = cfg.algo == "ppo"
        if self.on_policy:
            self.rollout = RolloutBuffer()
        else:
            masks = cfg.ensemble.k if cfg.ensemble.weighting == "bootstrapped" else 0
            self.replay = ReplayBuffer(cfg.replay_size, self.obs_dim, self.action_dim, cfg.seed + 3, masks,
                                       cfg.ensemble.bootstrap_p)
        self.intake = Intake(cfg.env, self.obs_dim, self.action_dim, p["heartbeat_timeout"])
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.finished = False
        self.policy_version = 0
        self.last_stats: dict = {}
        self.eval_return, self.eval_env_steps = math.nan, 0
        self.next_eval = cfg.eval_every
        self.seeded = 0
        self._stats_clock = (time.monotonic(), 0, 0)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        self.stats_file = open(self.run_dir / "stats.jsonl", "a")
        self.episodes_file = open(self.run_dir / "episodes.jsonl", "a")
        self.tensorboard = EventWriter(self.run_dir / "tensorboard")
        self._logged_eval_steps = 0
        if resume:
            self._load_checkpoint()
        if p["seed_from"]:
            self._seed_from_bag(p["seed_from"])

        self.weights_pub = self.create_publisher(PolicyWeights, topics.POLICY, topics.LATCHED_QOS)
        self.flow_pub = self.create_publisher(FlowControl, topics.FLOW, topics.LATCHED_QOS)
        self.stats_pub = self.create_publisher(LearnerStats, topics.STATS, topics.TELEMETRY_QOS)
        self.create_subscription(TransitionBatch, topics.TRANSITIONS, self.on_batch, topics.TRANSITIONS_QOS)
        self.create_subscription(ActorStatus, topics.ACTOR_STATUS, self.on_status, topics.TELEMETRY_QOS)
        self.create_subscription(EpisodeReturn, topics.EPISODES, self.on_episode, topics.TELEMETRY_QOS)
        self.create_timer(p["stats_period"], self.publish_stats)
        self.create_timer(0.05, self.publish_flow)
        self.publish_weights()
        self.update_thread = threading.Thread(target=self._update_loop, name="rswa-updates", daemon=True)
        self.update_thread.start()
        self.get_logger().info(
            f"{cfg.algo} + {cfg.ensemble.weighting} (K={cfg.ensemble.k}) on {cfg.env}: obs {self.obs_dim}, "
            f"action {self.action_dim}, {cfg.total_env_steps} env steps; run dir {self.run_dir}")

    # --- intake (executor thread) ---
    def on_batch(self, msg: TransitionBatch) -> None:
        try:
            t = self.intake.accept(msg, self.policy_version, self.on_policy)
        except BatchError as e:
            self.get_logger().warning(f"rejected batch {msg.sequence} from {msg.actor_id!r}: {e}",
                                      throttle_duration_sec=2.0)
            return
        action = self.scale.to_norm(t.action)
        with self.lock:
            if self.on_policy:
                self.rollout.add(msg.actor_id, t.obs, action, t.reward, t.next_obs, t.terminated, t.truncated,
                                 t.log_prob)
            else:
                self.replay.add(t.obs, action, t.reward, t.next_obs, t.terminated.astype(np.float32))

    def on_status(self, msg: ActorStatus) -> None:
        if msg.state != ActorStatus.STATE_STOPPING:
            self.intake.heard_from(msg.actor_id)

    def on_episode(self, msg: EpisodeReturn) -> None:
        self.episodes_file.write(json.dumps({"actor_id": msg.actor_id, "episode_id": msg.episode_id,
                                             "return": msg.episode_return, "length": msg.length,
                                             "policy_version": msg.policy_version,
                                             "learner_env_steps": self.intake.accepted_steps}) + "\n")
        self.episodes_file.flush()

    # --- flow control: keep updates / (env steps - warm-up) at cfg.updates_per_step ---
    def allowed_env_steps(self) -> int:
        cfg = self.cfg
        lead = self.params["max_lead_steps"] or 4 * 64 * max(len(self.intake.live_actors()), 1)
        if self.on_policy:
            return self.intake.accepted_steps + max(cfg.ppo.rollout_steps - len(self.rollout), 0)
        allowed = cfg.warmup_steps + int(self.learner.update_step / cfg.updates_per_step) + lead
        if len(self.replay) == 0:
            # Resumed without the replay buffer: updates wait for data, so data must not wait for
            # updates (a run stopped with `lead` steps not yet learned from deadlocked here).
            allowed = max(allowed, self.intake.accepted_steps + lead)
        return min(allowed, cfg.total_env_steps)

    def publish_flow(self) -> None:
        msg = FlowControl()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.update_step, msg.env_steps = self.learner.update_step, self.intake.accepted_steps
        msg.env_steps_allowed = self.allowed_env_steps()
        msg.warmup_steps = 0 if self.on_policy else self.cfg.warmup_steps
        msg.total_env_steps = self.cfg.total_env_steps
        budget = flow_budget(self.intake, msg.env_steps_allowed)
        msg.actor_ids = list(budget)
        msg.actor_last_sequence = [seq for seq, _ in budget.values()]
        msg.actor_steps_granted = [granted for _, granted in budget.values()]
        self.flow_pub.publish(msg)

    # --- updates (own thread, so intake never waits behind a 100 ms K=100 update) ---
    def _update_loop(self) -> None:
        try:
            while not self.stop_event.is_set():
                if not self._try_update():
                    if self._done():
                        self._finish()
                        return
                    time.sleep(0.001)
        except Exception as e:  # surface it: a dead update thread must not leave a silent learner
            self.get_logger().fatal(f"update thread failed: {type(e).__name__}: {e}")
            self.stop_event.set()
            raise

    def _target_updates(self) -> int:
        cfg = self.cfg
        return int(max(self.intake.accepted_steps - cfg.warmup_steps, 0) * cfg.updates_per_step)

    def _try_update(self) -> bool:
        cfg = self.cfg
        if self.on_policy:
            with self.lock:
                if len(self.rollout) < cfg.ppo.rollout_steps:
                    return False
                data = self.rollout.concatenated()
                self.rollout.clear()
            self.last_stats = self.learner.update(data)
            self.publish_weights()  # a new policy version after every PPO iteration
        else:
            if self.learner.update_step >= self._target_updates() or len(self.replay) == 0:
                return False
            with self.lock:
                batch = self.replay.sample(cfg.algo_params().batch_size, self.learner.device)
            self.last_stats = self.learner.update(batch)
            if self.learner.update_step % self.params["publish_every"] == 0:
                self.publish_weights()
        if self.learner.update_step % self.params["checkpoint_every"] == 0:
            self.save_checkpoint()
        if cfg.eval_episodes and self.intake.accepted_steps >= self.next_eval:
            self._evaluate()
        return True

    def _done(self) -> bool:
        if self.intake.accepted_steps < self.cfg.total_env_steps:
            return False
        return self.on_policy or self.learner.update_step >= self._target_updates()

    def _evaluate(self) -> None:
        actor = PolicyActor(self.learner.spec, seed=self.cfg.seed)
        actor.load_weights(self.learner.policy_state())
        self.eval_env_steps = self.intake.accepted_steps
        self.eval_return = evaluate(actor, self.eval_env, self.cfg.eval_episodes, self.cfg.seed + 10_000)
        append_jsonl(self.run_dir / EVALUATIONS, {"env_steps": self.eval_env_steps, "return": self.eval_return,
                                                  "episodes": self.cfg.eval_episodes,
                                                  "update_step": self.learner.update_step})
        while self.next_eval <= self.intake.accepted_steps:
            self.next_eval += self.cfg.eval_every
        self.get_logger().info(f"eval at {self.eval_env_steps} env steps: return {self.eval_return:.1f}")

    def _finish(self) -> None:
        self.publish_weights()
        if self.cfg.eval_episodes:
            self._evaluate()
        self.save_checkpoint()
        self.write_summary()
        self.finished = True
        self.get_logger().info(f"done: {self.learner.update_step} updates, {self.intake.accepted_steps} env steps")
        self.stop_event.set()

    # --- outputs ---
    def publish_weights(self) -> None:
        self.policy_version += 1
        msg = weights_to_msg(self.learner.policy_state(), self.policy_version, self.learner.update_step,
                             self.cfg.algo, self.cfg.ensemble.weighting, self.learner.spec.to_json(),
                             self.get_clock().now().to_msg())
        self.weights_pub.publish(msg)

    def publish_stats(self) -> None:
        now, steps, updates = time.monotonic(), self.intake.accepted_steps, self.learner.update_step
        t0, s0, u0 = self._stats_clock
        self._stats_clock = (now, steps, updates)
        s, msg = self.last_stats, LearnerStats()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm, msg.weighting, msg.ensemble_size = self.cfg.algo, self.cfg.ensemble.weighting, self.cfg.ensemble.k
        msg.update_step, msg.env_steps, msg.policy_version = updates, steps, self.policy_version
        msg.updates_per_s = (updates - u0) / max(now - t0, 1e-9)
        msg.env_steps_per_s = (steps - s0) / max(now - t0, 1e-9)
        learning_steps = steps - (0 if self.on_policy else self.cfg.warmup_steps)
        msg.update_to_data_ratio = updates / learning_steps if learning_steps > 0 and not self.on_policy else math.nan
        msg.replay_size = len(self.rollout) if self.on_policy else len(self.replay)
        for key in ("critic_loss", "actor_loss", "alpha", "q_mean", "td_error_mean", "td_error_std",
                    "td_error_min", "td_error_max"):
            setattr(msg, key, float(s.get(key, math.nan)))
        if "weights" in s:
            msg.critic_weights = s["weights"].float().numpy().tolist()
            msg.critic_td_errors = s["td_errors"].float().numpy().tolist()
        msg.version_lag_mean = self.intake.take_version_lag()
        msg.num_actors = len(self.intake.live_actors())
        msg.batches_accepted = self.intake.accepted_batches
        msg.batches_rejected = sum(self.intake.rejected.values())
        msg.sequence_gaps = self.intake.sequence_gaps
        msg.eval_return, msg.eval_env_steps = self.eval_return, self.eval_env_steps
        self.stats_pub.publish(msg)
        record = {k: getattr(msg, k) for k in ("update_step", "env_steps", "policy_version", "updates_per_s",
                                               "env_steps_per_s", "update_to_data_ratio", "replay_size",
                                               "critic_loss", "actor_loss", "alpha", "td_error_mean",
                                               "num_actors", "batches_accepted", "batches_rejected",
                                               "sequence_gaps", "eval_return", "eval_env_steps")}
        record["time"] = time.time()
        record["rejected"] = dict(self.intake.rejected)
        self.stats_file.write(json.dumps(record) + "\n")
        self.stats_file.flush()
        self.tensorboard.scalars(steps, {
            "train/updates_per_s": msg.updates_per_s, "train/env_steps_per_s": msg.env_steps_per_s,
            "train/update_to_data_ratio": msg.update_to_data_ratio, "loss/critic": msg.critic_loss,
            "loss/actor": msg.actor_loss, "sac/alpha": msg.alpha, "critics/q_mean": msg.q_mean,
            "critics/td_error_mean": msg.td_error_mean, "critics/td_error_std": msg.td_error_std,
            "critics/weight_max": max(msg.critic_weights) if len(msg.critic_weights) else math.nan,
            "data/version_lag": msg.version_lag_mean, "data/batches_rejected": msg.batches_rejected})
        if self.eval_env_steps != self._logged_eval_steps:  # each evaluation once, at its own env step
            self._logged_eval_steps = self.eval_env_steps
            self.tensorboard.scalars(self.eval_env_steps, {"eval/return": self.eval_return})

    def save_checkpoint(self) -> None:
        state = {"learner": self.learner.state(), "policy_version": self.policy_version,
                 "env_steps": self.intake.accepted_steps, "next_eval": self.next_eval}
        if self.params["save_replay"] and not self.on_policy:
            with self.lock:
                state["replay"] = self.replay.state()
        save_checkpoint(self.run_dir / "checkpoints" / "latest", state,
                        {"update_step": self.learner.update_step, "env_steps": self.intake.accepted_steps,
                         "algo": self.cfg.algo, "env": self.cfg.env})

    def _load_checkpoint(self) -> None:
        state, meta = load_checkpoint(self.run_dir / "checkpoints" / "latest")
        self.learner.load_state(state["learner"])
        self.policy_version = int(state["policy_version"])
        self.intake.accepted_steps = int(state["env_steps"])
        self.next_eval = int(state["next_eval"])
        keep_until(self.run_dir / EVALUATIONS, self.intake.accepted_steps)
        if "replay" in state and not self.on_policy:
            self.replay.load_state(state["replay"])
        self.get_logger().info(f"resumed from {self.run_dir}: update {self.learner.update_step}, "
                               f"{self.intake.accepted_steps} env steps, policy version {self.policy_version}")

    def _seed_from_bag(self, bag: str) -> None:
        """Offline data into the replay buffer. It counts as data already seen for the warm-up, not
        for total_env_steps or the update-to-data ratio."""
        from ..bag import BagError
        from .bag_io import LoadReport, transitions_from_bag

        if self.on_policy:
            raise ConfigError("seed_from needs an off-policy algorithm: PPO learns from its own policy only")
        report = LoadReport()
        try:
            for _, t in transitions_from_bag(bag, self.cfg.env, self.obs_dim, self.action_dim, report):
                self.replay.add(t.obs, self.scale.to_norm(t.action), t.reward, t.next_obs,
                                t.terminated.astype(np.float32))
        except BagError as e:
            raise ConfigError(f"seed_from {bag}: {e}") from None
        if report.transitions == 0:
            raise ConfigError(f"seed_from {bag}: no transitions for {self.cfg.env} (obs {self.obs_dim}, action "
                              f"{self.action_dim}); skipped {dict(report.skipped)}")
        self.seeded = report.transitions
        self.get_logger().info(f"seeded the replay buffer from {bag}: {report.transitions} transitions in "
                               f"{report.batches} batches; skipped {dict(report.skipped) or 'none'}"
                               + (f"; truncated: {report.read.truncated}" if report.read.truncated else ""))

    def write_summary(self) -> None:
        summary = {"algo": self.cfg.algo, "weighting": self.cfg.ensemble.weighting, "k": self.cfg.ensemble.k,
                   "env": self.cfg.env, "seed": self.cfg.seed, "update_step": self.learner.update_step,
                   "env_steps": self.intake.accepted_steps, "policy_version": self.policy_version,
                   "finished": self.finished or self._done(), "eval_return": self.eval_return,
                   "eval_env_steps": self.eval_env_steps, "batches_accepted": self.intake.accepted_batches,
                   "batches_rejected": dict(self.intake.rejected), "sequence_gaps": self.intake.sequence_gaps,
                   "actors": {a: r.accepted_steps for a, r in self.intake.actors.items()},
                   "seeded_transitions": self.seeded}
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))

    def shutdown(self) -> None:
        """Clean stop (Ctrl-C, SIGTERM, or done): stop updates, checkpoint, summary."""
        self.stop_event.set()
        self.update_thread.join(timeout=30)
        if not self.finished:
            self.save_checkpoint()
            self.write_summary()
        self.stats_file.close()
        self.episodes_file.close()
        self.tensorboard.close()


def spin_until(node: LearnerNode) -> None:
    from rclpy.experimental import EventsExecutor  # measured here: ~8x the single-threaded executor's intake

    executor = EventsExecutor()
    executor.add_node(node)
    while rclpy.ok() and not node.stop_event.is_set():
        executor.spin_once(timeout_sec=0.1)


def main(args=None) -> int:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    node = None

    def on_signal(signum, frame):
        stop.set()
        if node is not None:
            node.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = LearnerNode()
    except (ConfigError, ValueError, FileNotFoundError) as e:
        print(f"rswa-learner: {e}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        spin_until(node)
    except ExternalShutdownException:
        pass
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
