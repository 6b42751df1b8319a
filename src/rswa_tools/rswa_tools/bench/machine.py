"""What every bench's JSON says of the machine it ran on: machines of one kind differ by 5x (an
AMX Intel against an AVX2-only AMD), so a number means little without the CPU, its vector
extensions and the sgemm peak measured in the same run."""

from __future__ import annotations

import os
import platform
import statistics
import time

import torch

VECTOR_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile", "amx_bf16", "amx_int8")


def cpu_model_and_flags(cpuinfo: str | None = None) -> tuple[str, list[str]]:
    """The first processor's model name and which of VECTOR_FLAGS it has (Linux /proc/cpuinfo)."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return platform.processor() or "unknown", []
    model, flags = "unknown", set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model == "unknown":
            model = value.strip()
        elif key == "flags" and not flags:
            flags = set(value.split())
    return model, [f for f in VECTOR_FLAGS if f in flags]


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
    model, flags = cpu_model_and_flags()
    threads, measured = torch.get_num_threads(), measured or {}
    out = {"cpu": model, "vector_extensions": flags, "cores": os.cpu_count(), "torch_threads": threads,
           "torch": torch.__version__}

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
