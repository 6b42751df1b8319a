"""`rswa bench learner`: critic-update speed of the vectorised ensemble, fp32 and bf16, against a
per-critic loop and plain TD3, next to this machine's sgemm peak measured in the same run; and
whole TD3 updates per second at the largest K. On CPU or CUDA. Prints JSON last."""

from __future__ import annotations

import sys

import torch

from rswa_core.data.buffers import synthetic_update_inputs
from rswa_core.config import load_config
from rswa_core.agents.critics import WeightedCriticEnsemble
from rswa_core.agents.factory import make_learner
from rswa_core.agents.learner_base import pick_device
from rswa_core.agents.slow_reference import LoopCriticUpdate, LoopMLPs
from rswa_bench.machine import sgemm_gflops, timed

OBS_DIM, ACTION_DIM, BATCH = 17, 6, 256  # HalfCheetah-v5 sizes, the paper's batch


def critic_update_flops(members: int, hidden: list[int], target_td: bool) -> float:
    """Exact matmul FLOPs of one WeightedCriticEnsemble.update: online forward + backward (weight
    grads for all layers, input grads for all but the first), target forward on s', and on (s, a)
    when |TD| comes from the target critics (eq. 1)."""
    sizes = [OBS_DIM + ACTION_DIM, *hidden, 1]
    per_layer = [2 * BATCH * a * b for a, b in zip(sizes[:-1], sizes[1:])]
    forward = sum(per_layer)
    backward = forward + sum(per_layer[1:])
    return members * (forward + backward + forward * (2 if target_td else 1))


def random_batch(device: str = "cpu"):
    g = torch.Generator().manual_seed(0)
    batch = {"obs": torch.randn(BATCH, OBS_DIM, generator=g),
             "action": torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1,
             "reward": torch.randn(BATCH, generator=g), "next_obs": torch.randn(BATCH, OBS_DIM, generator=g),
             "terminated": torch.zeros(BATCH)}
    next_action = torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1
    return {k: v.to(device) for k, v in batch.items()}, next_action.to(device)


def critics_for(weighting: str, k: int, precision: str = "fp32", device: str = "cpu") -> WeightedCriticEnsemble:
    cfg = load_config("td3-rswa", {"ensemble": {"weighting": weighting, "k": k}})
    torch.manual_seed(0)
    return WeightedCriticEnsemble(cfg.ensemble, OBS_DIM, ACTION_DIM, cfg.network.hidden, 3e-4, device, precision)


def td3_updates_per_s(k: int, precision: str, device: str, seconds: float) -> float:
    """Whole TD3 + RSWA updates (critics, delayed actor, targets) per second, batches sampled on the device."""
    cfg = load_config("td3-rswa", {"ensemble": {"k": k}, "precision": precision, "device": device})
    learner = make_learner(cfg, OBS_DIM, ACTION_DIM, [-1.0] * ACTION_DIM, [1.0] * ACTION_DIM)
    minibatch = synthetic_update_inputs(cfg, OBS_DIM, ACTION_DIM, learner.device, size=10_000)
    delay = cfg.td3.policy_delay  # timed in runs of `delay` updates: one of them updates the actor too

    def updates():
        for _ in range(delay):
            learner.update(minibatch())
    return delay / timed(updates, seconds, device=device)


def run(ks: list[int], seconds: float, log, device: str = "cpu") -> dict:
    batch, next_action = random_batch(device)
    gen = torch.Generator(device=device).manual_seed(0)
    peak = sgemm_gflops(seconds, device)
    where = torch.cuda.get_device_name() if device == "cuda" else f"{torch.get_num_threads()} threads"
    log(f"sgemm peak: {peak:.0f} GFLOP/s ({where})")
    result: dict = {"device": device, "threads": torch.get_num_threads(), "sgemm_gflops": round(peak, 1),
                    "batch": BATCH, "hidden": [256, 256], "double_q": True}
    if device == "cuda":
        result["gpu"] = torch.cuda.get_device_name()

    plain = critics_for("none", 1, device=device)
    td3_s = timed(lambda: plain.update(batch, next_action, 0.0, 0.99, gen), seconds, device=device)
    result["td3_critic_update_ms"] = round(td3_s * 1e3, 3)
    log(f"plain TD3 (twin critics): {td3_s * 1e3:.2f} ms per critic update")

    for k in ks:
        vec = critics_for("rswa", k, device=device)
        members = vec.groups * k
        vec_s = timed(lambda: vec.update(batch, next_action, 0.0, 0.99, gen), seconds, device=device)
        bf16 = critics_for("rswa", k, "bf16", device)
        bf16_s = timed(lambda: bf16.update(batch, next_action, 0.0, 0.99, gen), seconds, device=device)
        loop = LoopCriticUpdate(LoopMLPs(vec.online.net), LoopMLPs(vec.target.net), vec.groups, k, 3e-4)
        loop_s = timed(lambda: loop.update(batch, next_action, 0.99, gen), seconds, warmup=1, device=device)
        flops = critic_update_flops(members, [256, 256], target_td=True)
        gflops = flops / vec_s / 1e9
        result[f"k{k}"] = {"critics": members, "vectorised_ms": round(vec_s * 1e3, 3),
                           "bf16_ms": round(bf16_s * 1e3, 3),
                           "loop_ms": round(loop_s * 1e3, 3), "vectorised_gflops": round(gflops, 1),
                           "bf16_gflops": round(flops / bf16_s / 1e9, 1), "gflop_per_update": round(flops / 1e9, 3)}
        result[f"vectorised_vs_loop_speedup_k{k}"] = round(loop_s / vec_s, 3)
        result[f"bf16_vs_fp32_speedup_k{k}"] = round(vec_s / bf16_s, 3)
        result[f"k{k}_vs_td3_cost_ratio"] = round(vec_s / td3_s, 3)
        result[f"k{k}_fraction_of_sgemm_peak"] = round(gflops / peak, 3)
        log(f"K={k} ({members} critics): vectorised {vec_s * 1e3:.1f} ms, bf16 {bf16_s * 1e3:.1f} ms "
            f"(x{vec_s / bf16_s:.2f}), loop {loop_s * 1e3:.1f} ms (x{loop_s / vec_s:.2f}), {gflops:.0f} GFLOP/s = "
            f"{gflops / peak:.0%} of sgemm peak, {vec_s / td3_s:.1f}x plain TD3")
        if k == max(ks):
            for precision in ("fp32", "bf16"):
                rate = td3_updates_per_s(k, precision, device, seconds)
                result[f"td3_updates_per_s_k{k}_{precision}"] = round(rate, 2)
                log(f"  whole TD3 + RSWA updates at K={k}, {precision}: {rate:.1f} per second")
            # The lever that mattered most: Adam over K critics, fused vs the default foreach kernels.
            params = list(vec.online.parameters())
            for p in params:
                p.grad = torch.zeros_like(p)
            for fused in (False, True):
                opt = torch.optim.Adam(params, lr=3e-4, fused=fused)
                ms = timed(opt.step, seconds / 2, device=device) * 1e3
                result[f"adam_{'fused' if fused else 'foreach'}_ms_k{k}"] = round(ms, 3)
                log(f"  Adam step over the K={k} ensemble, {'fused' if fused else 'foreach'}: {ms:.2f} ms")
    return result


def main(args) -> dict:
    torch.set_num_threads(args.threads)
    ks = [int(k) for k in args.ks.split(",")]
    log = (lambda *_: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    device = str(pick_device(args.device))
    return run(ks, args.seconds, log, device)
