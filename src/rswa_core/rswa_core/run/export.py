"""A trained policy as one file for deployment: the actor network's tensors in safetensors, with its
PolicySpec and provenance in the file's metadata. Never pickle: loading parses tensors and JSON only.

    rswa export RUN_DIR -o policy.safetensors
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from rswa_core.acting.policy import PolicyActor
from rswa_core.run.checkpoint import load_checkpoint
from rswa_core.agents.networks import PolicySpec
from rswa_core.run.run_dir import CHECKPOINT, read_config

FORMAT = "rswa-policy-1"


class PolicyFileError(ValueError):
    pass


def export_policy(run_dir: str | Path, path: str | Path) -> dict:
    """Write the policy of run_dir's latest checkpoint to path; returns the file's metadata."""
    from rswa_core.acting.envs import make_env
    from rswa_core.agents.factory import make_learner

    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    if not (run_dir / CHECKPOINT).exists():
        raise PolicyFileError(f"{run_dir} has no checkpoint ({CHECKPOINT}) to export")
    state, _ = load_checkpoint(run_dir / CHECKPOINT)
    env = make_env(cfg.env)
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high
    env.close()
    learner = make_learner(dataclasses.replace(cfg, device="cpu"), obs_dim, action_dim, low, high)
    learner.load_state(state["learner"])
    return save_policy(path, learner.spec, learner.policy_state(), {
        "env": cfg.env, "run_dir": str(run_dir.resolve()), "update_step": str(learner.update_step),
        "env_steps": str(state["env_steps"]), "policy_version": str(state["policy_version"])})


def save_policy(path: str | Path, spec: PolicySpec, tensors: dict, provenance: dict[str, str]) -> dict:
    """The policy file itself: tensors, and the spec and provenance as metadata (strings only)."""
    from safetensors.torch import save_file

    meta = {"format": FORMAT, "spec": spec.to_json(), **provenance}
    save_file(tensors, str(path), metadata=meta)
    return meta


def load_policy(path: str | Path, obs_dim: int | None = None, action_dim: int | None = None
                ) -> tuple[PolicyActor, dict]:
    """The exported policy, ready to act; refused (PolicyFileError) if it is not an rswa policy file
    or its sizes differ from the expected ones."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    try:
        with safe_open(str(path), "pt") as f:
            meta = f.metadata() or {}
        tensors = load_file(str(path))
    except FileNotFoundError:
        raise PolicyFileError(f"no policy file {path}") from None
    except Exception as e:  # safetensors raises its own types for a file that is not its format
        raise PolicyFileError(f"{path} is not a safetensors file: {e}") from None
    if meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is not an rswa policy file (format {meta.get('format')!r}; "
                              f"`rswa export RUN_DIR -o FILE` writes one)")
    try:
        spec = PolicySpec.from_json(meta["spec"])
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise PolicyFileError(f"{path}: bad policy spec: {e}") from None
    if (obs_dim is not None and spec.obs_dim != obs_dim) or (action_dim is not None and spec.action_dim != action_dim):
        raise PolicyFileError(f"{path} is a policy for obs {spec.obs_dim} / action {spec.action_dim}, not obs "
                              f"{obs_dim or spec.obs_dim} / action {action_dim or spec.action_dim}")
    policy = PolicyActor(spec)
    try:
        policy.load_weights(tensors)
    except ValueError as e:
        raise PolicyFileError(f"{path}: {e}") from None
    return policy, meta
