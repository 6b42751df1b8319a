"""Checkpoints as safetensors (all tensors) + JSON (everything else). Never pickle.

A nested state (dicts, lists, tensors, numpy arrays, numbers, strings) is flattened: each tensor
goes to the safetensors file under its path, the JSON keeps the structure with references to it.
Writes are atomic: a new directory is filled, then renamed over the old one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

TENSORS_FILE, STATE_FILE = "tensors.safetensors", "state.json"


def flatten(obj, tensors: dict, path: str = "s"):
    if isinstance(obj, torch.Tensor):
        tensors[path] = obj.detach().cpu().contiguous()
        return {"__tensor__": path}
    if isinstance(obj, np.ndarray):
        tensors[path] = torch.from_numpy(np.ascontiguousarray(obj))
        return {"__ndarray__": path}
    if isinstance(obj, dict):
        return {"__dict__": [[k, flatten(v, tensors, f"{path}/{k}")] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        return [flatten(v, tensors, f"{path}/{i}") for i, v in enumerate(obj)]
    if isinstance(obj, (np.integer, np.floating)):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"cannot checkpoint a {type(obj).__name__} at {path}")


def unflatten(obj, tensors: dict):
    if isinstance(obj, dict):
        if "__tensor__" in obj:
            return tensors[obj["__tensor__"]]
        if "__ndarray__" in obj:
            return tensors[obj["__ndarray__"]].numpy()
        return {k: unflatten(v, tensors) for k, v in obj["__dict__"]}
    if isinstance(obj, list):
        return [unflatten(v, tensors) for v in obj]
    return obj


def save_checkpoint(directory: str | Path, state: dict, meta: dict | None = None) -> Path:
    directory = Path(directory)
    tmp = directory.with_name(directory.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    tensors: dict[str, torch.Tensor] = {}
    structure = flatten(state, tensors)
    save_file(tensors, str(tmp / TENSORS_FILE))
    with open(tmp / STATE_FILE, "w") as f:
        json.dump({"format": "rswa-checkpoint-1", "meta": meta or {}, "state": structure}, f)
        f.flush()
        os.fsync(f.fileno())
    old = directory.with_name(directory.name + ".old")
    if directory.exists():
        shutil.rmtree(old, ignore_errors=True)
        directory.rename(old)
    tmp.rename(directory)
    shutil.rmtree(old, ignore_errors=True)
    return directory


def load_checkpoint(directory: str | Path) -> tuple[dict, dict]:
    """Returns (state, meta). A clear error for a missing or foreign directory."""
    directory = Path(directory)
    try:
        with open(directory / STATE_FILE) as f:
            doc = json.load(f)
        tensors = load_file(str(directory / TENSORS_FILE))
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{directory} is not an rswa checkpoint (missing {Path(e.filename).name})") from None
    except (json.JSONDecodeError, Exception) as e:  # safetensors raises its own error types
        raise ValueError(f"{directory}: corrupt checkpoint: {e}") from None
    if doc.get("format") != "rswa-checkpoint-1":
        raise ValueError(f"{directory}: not an rswa checkpoint (format {doc.get('format')!r})")
    return unflatten(doc["state"], tensors), doc.get("meta", {})
