"""The CPU a number was measured on: machines of one kind differ by 5x (an AMX Intel against an
AVX2-only AMD), and two VMs may both call their CPU "AMD EPYC" across generations, so its family
and model go with its name."""

from __future__ import annotations

import os
import platform

VECTOR_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile", "amx_bf16", "amx_int8")


def cpu_model_and_flags(cpuinfo: str | None = None) -> tuple[str, list[str]]:
    """The first processor's name, with its family and model where the name alone leaves them out
    ("AMD EPYC (family 25, model 1)"), and which of VECTOR_FLAGS it has (Linux /proc/cpuinfo)."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return platform.processor() or "unknown", []
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "processor" and fields:
            break  # the first processor's fields only
        fields.setdefault(key, value.strip())
    model = fields.get("model name", "unknown")
    if "cpu family" in fields and "model" in fields and not any(ch.isdigit() for ch in model):
        model = f"{model} (family {fields['cpu family']}, model {fields['model']})"
    flags = set(fields.get("flags", "").split())
    return model, [f for f in VECTOR_FLAGS if f in flags]


def this_machine() -> dict:
    """What a run records of where it ran: the CPU, its vector extensions and its cores."""
    model, flags = cpu_model_and_flags()
    return {"cpu": model, "vector_extensions": flags, "cores": os.cpu_count()}
