"""`rswa bench learner`: critic-update speed of the vectorised ensemble against a per-critic loop and
plain TD3, next to this machine's sgemm peak measured in the same run. Prints JSON last."""

from __future__ import annotations

import json
import statistics
import sys
import time

import torch

from rswa_core.config import load_config
from rswa_core.critics import WeightedCriticEnsemble
from rswa_core.reference import LoopCriticUpdate, LoopMLPs

OBS_DIM, ACTION_DIM, BATCH = 17, 6, 256  # HalfCheetah-v5 sizes, the paper's batch


def timed(fn, seconds: float, warmup: int = 3, min_reps: int = 3) -> float:
    """Median seconds per call over at least `min_reps` calls and `seconds` of wall time."""
    for _ in range(warmup):
        fn()
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < min_reps or time.perf_counter() - start < seconds:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def sgemm_gflops(seconds: float) -> float:
    best = 0.0
    for n in (1024, 2048):
        a, b = torch.randn(n, n), torch.randn(n, n)
        best = max(best, 2 * n**3 / timed(lambda: a @ b, seconds / 2) / 1e9)
    return best


def critic_update_flops(members: int, hidden: list[int], target_td: bool) -> float:
    """Exact matmul FLOPs of one WeightedCriticEnsemble.update: online forward + backward (weight
    grads for all layers, input grads for all but the first), target forward on s', and on (s, a)
    when |TD| comes from the target critics (eq. 1)."""
    sizes = [OBS_DIM + ACTION_DIM, *hidden, 1]
    per_layer = [2 * BATCH * a * b for a, b in zip(sizes[:-1], sizes[1:])]
    forward = sum(per_layer)
    backward = forward + sum(per_layer[1:])
    return members * (forward + backward + forward * (2 if target_td else 1))


def random_batch():
    g = torch.Generator().manual_seed(0)
    return ({"obs": torch.randn(BATCH, OBS_DIM, generator=g), "action": torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1,
             "reward": torch.randn(BATCH, generator=g), "next_obs": torch.randn(BATCH, OBS_DIM, generator=g),
             "terminated": torch.zeros(BATCH)}, torch.rand(BATCH, ACTION_DIM, generator=g) * 2 - 1)


def critics_for(weighting: str, k: int) -> WeightedCriticEnsemble:
    cfg = load_config("td3-rswa", {"ensemble": {"weighting": weighting, "k": k}})
    torch.manual_seed(0)
    return WeightedCriticEnsemble(cfg.ensemble, OBS_DIM, ACTION_DIM, cfg.network.hidden, 3e-4, "cpu")


def run(ks: list[int], seconds: float, log) -> dict:
    batch, next_action = random_batch()
    gen = torch.Generator().manual_seed(0)
    peak = sgemm_gflops(seconds)
    log(f"sgemm peak: {peak:.0f} GFLOP/s ({torch.get_num_threads()} threads)")
    result: dict = {"threads": torch.get_num_threads(), "sgemm_gflops": round(peak, 1), "batch": BATCH,
                    "hidden": [256, 256], "double_q": True}

    plain = critics_for("none", 1)
    td3_s = timed(lambda: plain.update(batch, next_action, 0.0, 0.99, gen), seconds)
    result["td3_critic_update_ms"] = round(td3_s * 1e3, 3)
    log(f"plain TD3 (twin critics): {td3_s * 1e3:.2f} ms per critic update")

    for k in ks:
        vec = critics_for("rswa", k)
        members = vec.groups * k
        vec_s = timed(lambda: vec.update(batch, next_action, 0.0, 0.99, gen), seconds)
        loop = LoopCriticUpdate(LoopMLPs(vec.online.net), LoopMLPs(vec.target.net), vec.groups, k, 3e-4)
        loop_s = timed(lambda: loop.update(batch, next_action, 0.99, gen), seconds, warmup=1)
        flops = critic_update_flops(members, [256, 256], target_td=True)
        gflops = flops / vec_s / 1e9
        result[f"k{k}"] = {"critics": members, "vectorised_ms": round(vec_s * 1e3, 3), "loop_ms": round(loop_s * 1e3, 3),
                           "vectorised_gflops": round(gflops, 1), "gflop_per_update": round(flops / 1e9, 3)}
        result[f"vectorised_vs_loop_speedup_k{k}"] = round(loop_s / vec_s, 3)
        result[f"k{k}_vs_td3_cost_ratio"] = round(vec_s / td3_s, 3)
        result[f"k{k}_fraction_of_sgemm_peak"] = round(gflops / peak, 3)
        log(f"K={k} ({members} critics): vectorised {vec_s * 1e3:.1f} ms, loop {loop_s * 1e3:.1f} ms "
            f"(x{loop_s / vec_s:.2f}), {gflops:.0f} GFLOP/s = {gflops / peak:.0%} of sgemm peak, "
            f"{vec_s / td3_s:.1f}x plain TD3")
        if k == max(ks):
            # The lever that mattered most: Adam over K critics, fused vs the default foreach kernels.
            params = list(vec.online.parameters())
            for p in params:
                p.grad = torch.zeros_like(p)
            for fused in (False, True):
                opt = torch.optim.Adam(params, lr=3e-4, fused=fused)
                ms = timed(opt.step, seconds / 2) * 1e3
                result[f"adam_{'fused' if fused else 'foreach'}_ms_k{k}"] = round(ms, 3)
                log(f"  Adam step over the K={k} ensemble, {'fused' if fused else 'foreach'}: {ms:.2f} ms")
    return result


def main(args) -> int:
    torch.set_num_threads(args.threads)
    ks = [int(k) for k in args.ks.split(",")]
    log = (lambda *_: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    print(json.dumps(run(ks, args.seconds, log)), flush=True)
    return 0
