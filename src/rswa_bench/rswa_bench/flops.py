"""`rswa bench flops --spec NAME`: the FLOPs of one gradient update of each method in an experiment
spec, counted by torch's FlopCounterMode (matmuls, forward and backward, as executed), and the
time of one, on this machine. An equal-compute comparison states these numbers."""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from rswa_core.data.buffers import synthetic_update_inputs
from rswa_core.acting.envs import make_env
from rswa_core.agents.factory import make_learner
from rswa_bench.machine import timed


def per_update(cfg, repeats: int = 2) -> dict:
    """FLOPs and seconds per gradient update (the learner's update_step), over whole cycles of the
    update schedule (TD3: policy_delay updates, one of which also updates the actor and targets)."""
    env = make_env(cfg.env)
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    learner = make_learner(cfg, obs_dim, action_dim, [-1.0] * action_dim, [1.0] * action_dim)
    data = synthetic_update_inputs(cfg, obs_dim, action_dim, learner.device)
    cycle = cfg.td3.policy_delay if cfg.algo == "td3" else 1
    for _ in range(cycle):  # optimiser state exists before counting
        learner.update(data())
    start_step = learner.update_step
    with FlopCounterMode(display=False) as counter:
        for _ in range(cycle):
            learner.update(data())
    flops = counter.get_total_flops() / (learner.update_step - start_step)

    def one_cycle():
        for _ in range(cycle):
            learner.update(data())
    seconds = timed(one_cycle, seconds=0.0, warmup=0, min_reps=repeats) / cycle
    return {"gflop_per_update": round(flops / 1e9, 4), "ms_per_update": round(seconds * 1e3, 3)}


def main(spec_name: str, methods: list[tuple[str, object]], log, threads: int | None = None) -> dict:
    """methods: (label, config) for each method of the spec (rswa_runner.experiment.method_configs)."""
    if threads:
        torch.set_num_threads(threads)
    rows = []
    for label, cfg in methods:
        row = {"cell": label, "hidden": cfg.network.hidden, "k": cfg.ensemble.k, **per_update(cfg)}
        rows.append(row)
        log(f"{row['cell']}: {row['gflop_per_update']} GFLOP and {row['ms_per_update']} ms per update")
    base = rows[0]["gflop_per_update"]
    for row in rows:
        row["flops_vs_first"] = round(row["gflop_per_update"] / base, 3)
    return {"bench": "flops", "spec": spec_name, "threads": torch.get_num_threads(), "methods": rows}
