"""What every bench's JSON says of the machine it ran on: machines of one kind differ by 5x (an
AMX Intel against an AVX2-only AMD), so a number means little without the CPU, its vector
extensions and the sgemm peak measured in the same run."""

from __future__ import annotations

import statistics
import time

import torch

from rswa_core.cpu import this_machine

def timed(fn, seconds: float, warmup: int = 3, min_reps: int = 3, device: str = "cpu") -> float:
    """Median seconds per call over at least `min_reps` calls and `seconds` of wall time (CUDA:
    each call waited for)."""
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    for _ in range(warmup):
        fn()
    sync()
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < min_reps or time.perf_counter() - start < seconds:
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def sgemm_gflops(seconds: float, device: str = "cpu") -> float:
    """The best fp32 square-matmul rate at torch's current thread count."""
    best = 0.0
    for n in (1024, 2048):
        a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
        best = max(best, 2 * n**3 / timed(lambda: a @ b, seconds / 2, device=device) / 1e9)
    return best


def describe(seconds: float = 1.0, measured: dict[int, float] | None = None) -> dict:
    """The CPU, its vector extensions, its cores, and its CPU sgemm peak on 1 thread and on torch's
    threads; measured: peaks a bench already took in the same run, by thread count (not taken twice)."""
    threads, measured = torch.get_num_threads(), measured or {}
    out = {**this_machine(), "torch_threads": threads, "torch": torch.__version__}

    def peak(n: int) -> float:
        if n in measured:
            return round(measured[n], 1)
        try:
            torch.set_num_threads(n)
            return round(sgemm_gflops(seconds), 1)
        finally:
            torch.set_num_threads(threads)
    out["sgemm_gflops_1_thread"] = peak(1)
    if threads > 1:
        out[f"sgemm_gflops_{threads}_threads"] = peak(threads)
    return out
