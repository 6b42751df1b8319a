"""`rswa bench flops --spec NAME`: the FLOPs of one gradient update of each method in an experiment
spec, counted by torch's FlopCounterMode (matmuls, forward and backward, as executed), and the
time of one, on this machine. An equal-compute comparison states these numbers."""

from __future__ import annotations

import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from rswa_core.buffers import ReplayBuffer
from rswa_core.envs import make_env
from rswa_core.factory import make_learner
from rswa_core.transitions import Transitions

REPLAY = 4096


def _data(learner, cfg, obs_dim: int, action_dim: int):
    """A source of update inputs for the learner: replay minibatches, or a whole rollout for PPO."""
    t = Transitions.random(max(REPLAY, cfg.ppo.rollout_steps), obs_dim, action_dim)
    if cfg.algo == "ppo":
        rollout = {"obs": t.obs, "action": t.action, "reward": t.reward, "next_obs": t.next_obs,
                   "terminated": t.terminated.astype("float32"), "truncated": t.truncated.astype("float32"),
                   "log_prob": np.full(len(t), -1.0, np.float32),
                   "segment_end": (t.terminated | t.truncated).astype("float32")}
        rollout = {k: v[:cfg.ppo.rollout_steps] for k, v in rollout.items()}
        rollout["segment_end"][-1] = 1.0
        return lambda: rollout
    replay = ReplayBuffer(REPLAY, obs_dim, action_dim, seed=0,
                          bootstrap_k=cfg.ensemble.k if cfg.ensemble.weighting == "bootstrapped" else 0)
    replay.add_transitions(t, t.action)
    batch_size = cfg.algo_params().batch_size
    return lambda: replay.sample(batch_size, learner.device)


def per_update(cfg, repeats: int = 2) -> dict:
    """FLOPs and seconds per gradient update (the learner's update_step), over whole cycles of the
    update schedule (TD3: policy_delay updates, one of which also updates the actor and targets)."""
    env = make_env(cfg.env)
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    learner = make_learner(cfg, obs_dim, action_dim, [-1.0] * action_dim, [1.0] * action_dim)
    data = _data(learner, cfg, obs_dim, action_dim)
    cycle = cfg.td3.policy_delay if cfg.algo == "td3" else 1
    for _ in range(cycle):  # optimiser state exists before counting
        learner.update(data())
    start_step = learner.update_step
    with FlopCounterMode(display=False) as counter:
        for _ in range(cycle):
            learner.update(data())
    flops = counter.get_total_flops() / (learner.update_step - start_step)
    start_step, started = learner.update_step, time.perf_counter()
    for _ in range(cycle * repeats):
        learner.update(data())
    seconds = (time.perf_counter() - started) / (learner.update_step - start_step)
    return {"gflop_per_update": round(flops / 1e9, 4), "ms_per_update": round(seconds * 1e3, 3)}


def main(spec_name: str, log) -> dict:
    from rswa_tools.experiment import cell_config, cells, load_spec

    spec = load_spec(spec_name)
    seen, rows = set(), []
    first_seed = min(c.seed for c in cells(spec))
    for cell in cells(spec):
        if cell.seed != first_seed or cell.short() in seen:
            continue
        seen.add(cell.short())
        cfg = cell_config(spec, cell)
        row = {"cell": f"{cell.env} {cell.short()}", "hidden": cfg.network.hidden, "k": cfg.ensemble.k,
               **per_update(cfg)}
        rows.append(row)
        log(f"{row['cell']}: {row['gflop_per_update']} GFLOP and {row['ms_per_update']} ms per update")
    base = rows[0]["gflop_per_update"]
    for row in rows:
        row["flops_vs_first"] = round(row["gflop_per_update"] / base, 3)
    return {"bench": "flops", "spec": spec.name, "threads": torch.get_num_threads(), "methods": rows}
