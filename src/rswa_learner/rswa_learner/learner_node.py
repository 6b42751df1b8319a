"""The learner node: the trainer (rswa_core.run.trainer) fed by transition batches from DDS.

    ros2 run rswa_learner learner --ros-args -p config:=default -p out:=runs/demo
    rswa-learner --ros-args -p config:=td3-rswa -p overrides:="['env=Hopper-v5','ensemble.k=10']"

What it adds to the trainer is ROS only: batches in (validated by Intake); policy weights, flow
control, stats and the episodes the trainer finds in the batches out; and updates on their own
thread, so intake never waits behind an update.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

from rclpy.node import Node

from rswa_core.config import config_help, load_config, merge, overrides_from_items
from rswa_core.options import RUN_OPTIONS
from rswa_core.run.run_dir import CONFIG, TENSORBOARD, default_run_dir
from rswa_core.run.statistics import EVAL_RETURN_TAG, NODE_STATS, tensorboard_scalars, update_values
from rswa_core.run.tensorboard import ScalarWriter
from rswa_core.run.trainer import Trainer
from rswa_msgs.msg import ActorStatus, EpisodeReturn, FlowControl, LearnerStats, PolicyWeights, TransitionBatch
from rswa_recorder.bag_io import seed_trainer_from_bag
from rswa_ros import topics
from rswa_ros.convert import BatchError, weights_to_msg
from rswa_ros.node import node_main, spin_until
from rswa_ros.params import Param, declare_parameters
from rswa_ros.signing import trust_from_params

from .intake import Intake, flow_budget

LEAD_BATCHES = 4  # the default lead: enough for an actor to step while its last batches are learned from
PARAMETERS = {  # name: (default, description)
    "config": ("default", "YAML file or shipped config name"),
    "overrides": ([""], "config overrides as KEY=VALUE, e.g. ensemble.k=10"),
    "out": ("", "run directory (default runs/<algo>-<weighting>-<env>-<time>)"),
    "resume": ("", "run directory to continue from its latest checkpoint (a local or a distributed run)"),
    **{key: ("", f"{config_help(key)} (default: the config's)") for key in ("precision", "device")},
    "publish_every": Param(50, "updates between policy broadcasts", range=(1, 10**9)),
    "checkpoint_every": RUN_OPTIONS["checkpoint_every"].parameter(),
    "stats_period": Param(1.0, "seconds between LearnerStats messages", range=(0.01, 3600.0)),
    "max_lead_steps": Param(0, f"env steps actors may run ahead of the update-to-data ratio (0: {LEAD_BATCHES} "
                               "batches per live actor)", range=(0, 10**12)),
    "heartbeat_timeout": RUN_OPTIONS["heartbeat_timeout"].parameter(),
    "save_replay": RUN_OPTIONS["save_replay"].parameter(),
    "key_file": ("", "the run's HMAC key (rswa keygen): sign weights and flow control, accept only signed transitions"),
    "run_id": ("", "the run's id, the same on every node; needed with key_file"),
}


class LearnerNode(Node):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_learner")
        p = self.params = declare_parameters(self, PARAMETERS)
        self.signer, self.trust = trust_from_params(p["key_file"], p["run_id"])
        options = dict(runner="distributed", seed_loader=seed_trainer_from_bag, checkpoint_every=p["checkpoint_every"],
                       save_replay=p["save_replay"], log=self.get_logger().info)
        compute = {key: p[key] for key in ("precision", "device") if p[key]}
        if p["resume"]:
            if compute:
                raise ValueError(f"{', '.join(compute)} cannot change a resumed run: it continues with the "
                                 f"config in {Path(p['resume']) / CONFIG}")
            self.trainer = Trainer.resume(p["resume"], **options)
        else:
            cfg = load_config(p["config"], merge(overrides_from_items(p["overrides"]), compute))
            self.trainer = Trainer.start(cfg, p["out"] or default_run_dir(cfg), **options)
        trainer, cfg = self.trainer, self.trainer.cfg
        self.intake = Intake(cfg.env, trainer.obs_dim, trainer.action_dim, p["heartbeat_timeout"])
        trainer.attach(transport=self.transport)
        self.stop = stop
        self._stats_clock = (time.monotonic(), trainer.env_steps, trainer.update_step)
        self.tensorboard = ScalarWriter(trainer.run_dir / TENSORBOARD)
        self._logged_eval = trainer.evaluator.last

        self.weights_pub = self.create_publisher(PolicyWeights, topics.POLICY, topics.LATCHED_QOS)
        self.flow_pub = self.create_publisher(FlowControl, topics.FLOW, topics.LATCHED_QOS)
        self.stats_pub = self.create_publisher(LearnerStats, topics.STATS, topics.TELEMETRY_QOS)
        self.episode_pub = self.create_publisher(EpisodeReturn, topics.EPISODES, topics.TELEMETRY_QOS)
        self.create_subscription(TransitionBatch, topics.TRANSITIONS, self.on_batch, topics.TRANSITIONS_QOS)
        self.create_subscription(ActorStatus, topics.ACTOR_STATUS, self.on_status, topics.TELEMETRY_QOS)
        self.create_timer(p["stats_period"], self.publish_stats)
        self.create_timer(0.05, self.publish_flow)
        self.publish_weights()
        self.update_thread = threading.Thread(target=self._update_loop, name="rswa-updates", daemon=True)
        self.update_thread.start()
        self.get_logger().info(f"up: policy version {trainer.policy_version} published, waiting for actors; "
                               f"run dir {trainer.run_dir}")

    # --- intake (executor thread) ---
    def on_batch(self, msg: TransitionBatch) -> None:
        trainer = self.trainer
        started = trainer.phases.mark()
        if not self.trusted(msg, topics.TRANSITIONS):  # before intake: a forgery must not use up a real grant
            return
        try:
            t = self.intake.accept(msg, trainer.policy_version, trainer.schedule.current_policy_only)
        except BatchError as e:
            self.get_logger().warning(f"rejected batch {msg.sequence} from {msg.actor_id!r}: {e}",
                                      throttle_duration_sec=2.0)
            return
        finally:
            self.end_retired_streams()
        steps_before, actor_steps_before = trainer.env_steps, self.intake.actors[msg.actor_id].accepted_steps - len(t)
        for episode in trainer.add(t, msg.actor_id, msg.policy_version):
            self.publish_episode(episode, actor_steps_before + episode.env_steps - steps_before)
        trainer.phases.add("intake", started)

    def on_status(self, msg: ActorStatus) -> None:
        if not self.trusted(msg, topics.ACTOR_STATUS):  # else a forged heartbeat would draw grants
            return
        if msg.state != ActorStatus.STATE_STOPPING:
            self.intake.heard_from(msg.actor_id, batch_size=msg.batch_size, incarnation=msg.incarnation,
                                   policy_latency_s=msg.policy_latency_s)
            self.end_retired_streams()

    def end_retired_streams(self) -> None:
        """An actor back under its own id: the trajectory and episode its last start left open end."""
        for actor_id in self.intake.take_retired():
            self.trainer.end_stream(actor_id)
            self.get_logger().info(f"{actor_id} restarted: its new start rejoins from sequence 0")

    def trusted(self, msg, topic: str) -> bool:
        return self.trust.accept(msg, topic, self.get_logger().error, "LearnerStats refused_counts")

    # --- flow control: actors may send what keeps the trainer's update-to-data ratio ---
    def publish_flow(self) -> None:
        trainer = self.trainer
        msg = FlowControl()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.update_step, msg.env_steps = trainer.update_step, trainer.env_steps
        lead = self.params["max_lead_steps"] or self.intake.lead_steps(LEAD_BATCHES)
        msg.env_steps_allowed = trainer.env_steps_allowed(lead)
        msg.warmup_steps = trainer.schedule.warmup_steps
        msg.total_env_steps = trainer.cfg.total_env_steps
        # Whole batches, except where a remainder would otherwise never go out: the run's last steps,
        # PPO's rollout, or a learner with nothing to learn from while no actor holds a grant (a
        # max_lead_steps below one batch).
        exact = (trainer.schedule.exact_grants or msg.env_steps_allowed >= trainer.cfg.total_env_steps
                 or not (trainer.update_due() or any(r.granted for r in self.intake.actors.values())))
        budget = flow_budget(self.intake, msg.env_steps_allowed, trainer.env_steps, exact)
        msg.actor_ids = list(budget)
        msg.actor_incarnation = [incarnation for incarnation, _, _ in budget.values()]
        msg.actor_last_sequence = [seq for _, seq, _ in budget.values()]
        msg.actor_steps_granted = [granted for _, _, granted in budget.values()]
        self.flow_pub.publish(self.signed(msg, topics.FLOW))

    # --- updates (own thread: a K=100 update takes 100 ms) ---
    def _update_loop(self) -> None:
        trainer = self.trainer
        try:
            while not self.stop.is_set():
                # One update a turn: publish_due sees every update step, and a stop is seen between updates.
                if trainer.step(max_updates=1, on_updates=self.after_update):
                    continue
                if trainer.done():
                    self.publish_weights()
                    trainer.finish()
                    self.get_logger().info(f"done: {trainer.update_step} updates, "
                                           f"{trainer.env_steps} env steps")
                    self.stop.set()
                else:
                    time.sleep(0.001)
        except Exception as e:  # surface it: a dead update thread must not leave a silent learner
            self.get_logger().fatal(f"update thread failed: {type(e).__name__}: {e}")
            self.stop.set()
            raise

    def after_update(self, updates: int) -> None:
        if self.trainer.schedule.publish_due(self.trainer.update_step, self.params["publish_every"]):
            self.publish_weights()

    # --- outputs ---
    def publish_weights(self) -> None:
        trainer = self.trainer
        started = trainer.phases.mark()
        version = trainer.next_policy_version()
        cfg = trainer.cfg
        msg = weights_to_msg(trainer.policy_state(), version, trainer.update_step,
                             cfg.algo, cfg.ensemble.weighting, trainer.policy_spec.to_json(),
                             self.get_clock().now().to_msg())
        self.weights_pub.publish(self.signed(msg, topics.POLICY))
        trainer.phases.add("publishing", started)

    def signed(self, msg, topic: str):
        return msg if self.signer is None else self.signer.sign(msg, topic)

    def publish_episode(self, episode, actor_env_steps: int) -> None:
        """An actor's episode, as the trainer derived it from its transitions (actors send none)."""
        msg = EpisodeReturn(actor_id=episode.stream, env_id=self.trainer.cfg.env, episode_id=episode.episode_id,
                            policy_version=episode.policy_version, episode_return=episode.episode_return,
                            length=episode.length, actor_env_steps=actor_env_steps,
                            evaluation=False)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.episode_pub.publish(msg)

    def transport(self) -> dict:
        """The summary's view of where the data came from."""
        intake = self.intake
        return {"kind": "dds", "batches_accepted": intake.accepted_batches, "batches_rejected": dict(intake.rejected),
                "refused": dict(self.trust.refused),
                "sequence_gaps": intake.sequence_gaps, "rejoined": intake.rejoined,
                "actors": {a: r.earlier_steps + r.accepted_steps for a, r in intake.actors.items()}}  # all its starts

    def publish_stats(self) -> None:
        trainer, intake = self.trainer, self.intake
        now, steps, updates = time.monotonic(), trainer.env_steps, trainer.update_step
        t0, s0, u0 = self._stats_clock
        self._stats_clock = (now, steps, updates)
        s, msg, cfg = trainer.last_stats, LearnerStats(), trainer.cfg
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm, msg.weighting, msg.ensemble_size = cfg.algo, cfg.ensemble.weighting, cfg.ensemble.k
        msg.update_step, msg.env_steps, msg.policy_version = updates, steps, trainer.policy_version
        msg.updates_per_s = (updates - u0) / max(now - t0, 1e-9)
        msg.env_steps_per_s = (steps - s0) / max(now - t0, 1e-9)
        msg.update_to_data_ratio = trainer.schedule.update_to_data_ratio(steps, updates)
        msg.replay_size = trainer.replay_size
        for name, value in update_values(s).items():
            setattr(msg, name, value)
        msg.version_lag_mean = intake.take_version_lag()
        msg.policy_latency_s = intake.policy_latency()
        msg.num_actors = len(intake.live_actors())
        msg.batches_accepted = intake.accepted_batches
        msg.batches_rejected = sum(intake.rejected.values())
        msg.refused_reasons = sorted(self.trust.refused)
        msg.refused_counts = [self.trust.refused[r] for r in msg.refused_reasons]
        msg.sequence_gaps = intake.sequence_gaps
        msg.eval_env_steps, msg.eval_return = trainer.evaluator.last or (0, math.nan)
        msg.eval_best_env_steps, msg.eval_best_return = trainer.evaluator.best or (0, math.nan)
        msg.stop_at_return = math.nan if cfg.stop_at_return is None else cfg.stop_at_return
        self.stats_pub.publish(msg)
        # The counters as the message has them, read once above: TensorBoard gets the same points.
        trainer.reporter.stats(s, update_step=updates, env_steps=steps, **{k: getattr(msg, k) for k in NODE_STATS},
                             rejected=dict(intake.rejected), refused=dict(self.trust.refused))
        trainer.reporter.write_progress(msg.env_steps_per_s)
        self.tensorboard.scalars(steps, tensorboard_scalars(lambda name: getattr(msg, name)))
        if trainer.evaluator.last != self._logged_eval:  # each evaluation once, at its own env step
            self._logged_eval = trainer.evaluator.last
            self.tensorboard.scalars(trainer.evaluator.last[0], {EVAL_RETURN_TAG: trainer.evaluator.last[1]})

    # --- the node process (rswa_ros.node.node_main) ---
    def run(self) -> None:
        spin_until(self, self.stop)

    def close(self) -> None:
        """Clean stop (Ctrl-C, SIGTERM, or done): stop updates, then checkpoint and summary."""
        self.stop.set()
        self.update_thread.join(timeout=30)
        if not self.trainer.finished:
            self.trainer.checkpoint()
        self.tensorboard.close()


def main(args=None) -> int:
    return node_main("rswa-learner", LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
