"""`rswa train --local`: the trainer fed by one env stepped in this process, without DDS.

The experiment runner's cells use it: on 2 cores it spends its CPU on updates rather than on
transport. It acts with the newest policy at every step, where distributed actors act with the
latest one broadcast.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from rswa_core import seeds
from rswa_core.data.adder import TransitionAdder
from rswa_core.acting.envs import make_env
from rswa_core.acting.environment_loop import EnvironmentLoop
from rswa_core.progress import RecentRate, progress_line
from rswa_core.run.trainer import Trainer

STREAM = "local"  # the actor id of this driver's episodes and rollout stream


def run_local(trainer: Trainer, env=None, until: int | None = None, progress_every: float = 2.0,
              log: Callable[[str], None] = print, stop: threading.Event | None = None,
              print_every: float = 5.0) -> dict:
    """Steps the env into the trainer until `until` env steps (default: the run's total), until an
    evaluation meets stop_at_return, or until stop is set, checkpointing on the trainer's schedule
    and when it stops early. An early stop first completes PPO's rollout and its update, so that a
    resumed run has learned from every env step it counts. Logs the progress line every print_every s. Returns the
    summary; the run is finished when it reached its total or its target."""
    cfg = trainer.cfg
    env = make_env(cfg.env, cfg.seed) if env is None else env
    until = cfg.total_env_steps if until is None else min(until, cfg.total_env_steps)
    actor = trainer.acting_policy(seed=cfg.seed + seeds.LOCAL_ACTING)  # PPO acts with its initial policy from step 1
    if "rng" in trainer.resumed_acting_state:
        actor.rng.bit_generator.state = trainer.resumed_acting_state["rng"]
    # A new run resets with its seed; a resumed one starts a fresh episode, seeded apart from every other stream.
    adder = TransitionAdder(1, trainer.obs_dim, trainer.action_dim,
                            lambda t, version: trainer.add(t, STREAM, version))
    loop = EnvironmentLoop(env, adder, cfg.seed + (seeds.LOCAL_RESUME + trainer.env_steps if trainer.env_steps else 0),
                           episodes=int(trainer.resumed_acting_state.get("episodes", 0)), phases=trainer.phases)
    trainer.attach(transport=lambda: {"kind": "local"},
                   acting_state=lambda: {"rng": actor.rng.bit_generator.state, "episodes": loop.episodes})

    loaded = trainer.actor_changes  # the acting policy's version in `actor`

    def new_policy(updates: int) -> None:
        nonlocal loaded
        if trainer.actor_changes != loaded:  # TD3's critic-only updates leave the actor as it was
            t = trainer.phases.mark()
            actor.load_weights(trainer.policy_state())
            loaded = trainer.actor_changes
            trainer.phases.add("policy reload", t)

    trainer.step(on_updates=new_policy)  # a resumed run's backlog of updates, if its updates lagged its data
    clock = (time.monotonic(), trainer.env_steps)
    step_rate, update_rate, printed = RecentRate(), RecentRate(), clock[0]
    rates = {"updates_per_s": float("nan"), "env_steps_per_s": float("nan")}
    finishing_rollout = False
    while trainer.env_steps < cfg.total_env_steps and not trainer.done():
        if trainer.env_steps >= until or (stop is not None and stop.is_set()):
            rest = trainer.schedule.steps_to_clean_stop()
            if not rest:
                break
            if not finishing_rollout:
                finishing_rollout = True
                log(f"stopping after this rollout's last {rest} env steps and its update, so that the "
                    "checkpoint loses none")
        loop.step(actor, trainer.warming_up(), trainer.policy_version)
        trainer.step(on_updates=new_policy)
        now = time.monotonic()
        if now - clock[0] >= progress_every:
            trainer.reporter.write_progress((trainer.env_steps - clock[1]) / (now - clock[0]))
            clock = (now, trainer.env_steps)
            rates = {"updates_per_s": update_rate.add(trainer.update_step, now),
                     "env_steps_per_s": step_rate.add(trainer.env_steps, now)}
            trainer.reporter.stats(trainer.last_stats, **rates)
            if now - printed >= print_every:
                printed = now
                log(progress_line(trainer.reporter.progress(rates["env_steps_per_s"], rates["updates_per_s"])))
    trainer.reporter.stats(trainer.last_stats, **rates)  # the last updates' stats, however short the run
    if trainer.env_steps >= cfg.total_env_steps or trainer.done():
        return trainer.finish()
    return trainer.checkpoint()
