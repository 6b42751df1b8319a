"""numpy / torch <-> rswa_msgs, with validation. No copies beyond the one into the message arrays."""

from __future__ import annotations

import array
import hashlib

import numpy as np
from builtin_interfaces.msg import Time

from rswa_core.data.transitions import Transitions
from rswa_msgs.msg import PolicyWeights, TransitionBatch


BATCH_SIZE = 64  # transitions per TransitionBatch an actor sends by default (its batch_size parameter)


def _f32(values: np.ndarray) -> array.array:
    return array.array("f", np.ascontiguousarray(values, dtype=np.float32).tobytes())


def _u8(values: np.ndarray) -> array.array:
    return array.array("B", np.ascontiguousarray(values, dtype=np.uint8).tobytes())


def transitions_to_msg(t: Transitions, actor_id: str, sequence: int, policy_version: int, env_id: str,
                       stamp=None, msg: TransitionBatch | None = None, incarnation: int = 0) -> TransitionBatch:
    """msg: overwrite every field of this message instead of making one (a TransitionBatch()
    costs about 17 us, a quarter of what an actor spends per batch). incarnation: the sending
    process's start (an actor's incarnation)."""
    n, obs_dim = t.obs.shape
    msg = TransitionBatch() if msg is None else msg
    msg.header.stamp = stamp if stamp is not None else Time()
    msg.actor_id, msg.sequence, msg.policy_version, msg.env_id = actor_id, sequence, policy_version, env_id
    msg.incarnation = incarnation
    msg.obs_dim, msg.action_dim, msg.num_steps = obs_dim, t.action.shape[1], n
    msg.obs, msg.action, msg.reward, msg.next_obs = _f32(t.obs), _f32(t.action), _f32(t.reward), _f32(t.next_obs)
    msg.terminated, msg.truncated = _u8(t.terminated), _u8(t.truncated)
    msg.log_prob = _f32(t.log_prob)
    msg.episode_id = array.array("Q", np.ascontiguousarray(t.episode_id, dtype=np.uint64).tobytes())
    return msg


class BatchError(ValueError):
    """Why a TransitionBatch was rejected; `reason` is a short counter key."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def msg_to_transitions(msg: TransitionBatch, obs_dim: int | None = None, action_dim: int | None = None,
                       env_id: str | None = None) -> Transitions:
    """Decode and validate: array lengths against num_steps and the dims, the expected dims and env,
    finite values. Raises BatchError; never returns a partial batch."""
    n, od, ad = msg.num_steps, msg.obs_dim, msg.action_dim
    if env_id is not None and msg.env_id != env_id:
        raise BatchError("env_mismatch", f"batch is from env {msg.env_id!r}, the learner trains {env_id!r}")
    if (obs_dim is not None and od != obs_dim) or (action_dim is not None and ad != action_dim):
        raise BatchError("dim_mismatch", f"batch has obs_dim={od}, action_dim={ad}; "
                                         f"expected obs_dim={obs_dim}, action_dim={action_dim}")
    if n == 0:
        raise BatchError("empty", "num_steps is 0")
    expected = {"obs": n * od, "action": n * ad, "reward": n, "next_obs": n * od, "terminated": n,
                "truncated": n, "episode_id": n}
    for name, length in expected.items():
        if len(getattr(msg, name)) != length:
            raise BatchError("bad_length", f"{name} has {len(getattr(msg, name))} values, "
                                           f"num_steps={n} needs {length}")
    if len(msg.log_prob) not in (0, n):
        raise BatchError("bad_length", f"log_prob has {len(msg.log_prob)} values, needs 0 or {n}")
    t = Transitions(
        obs=np.frombuffer(msg.obs, np.float32).reshape(n, od),
        action=np.frombuffer(msg.action, np.float32).reshape(n, ad),
        reward=np.frombuffer(msg.reward, np.float32),
        next_obs=np.frombuffer(msg.next_obs, np.float32).reshape(n, od),
        terminated=np.frombuffer(msg.terminated, np.uint8).astype(bool),
        truncated=np.frombuffer(msg.truncated, np.uint8).astype(bool),
        log_prob=np.frombuffer(msg.log_prob, np.float32),
        episode_id=np.frombuffer(msg.episode_id, np.uint64),
    )
    for name in ("obs", "action", "reward", "next_obs", "log_prob"):
        if not np.isfinite(getattr(t, name)).all():
            raise BatchError("non_finite", f"{name} has NaN or inf values")
    return t


def weights_checksum(payload: bytes) -> str:
    return "sha256:" + hashlib.sha256(payload).hexdigest()


def weights_to_msg(tensors: dict, version: int, update_step: int, algorithm: str, weighting: str,
                   spec_json: str, stamp=None) -> PolicyWeights:
    from safetensors.torch import save

    payload = save(tensors)
    msg = PolicyWeights()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.version, msg.update_step, msg.algorithm, msg.weighting = version, update_step, algorithm, weighting
    msg.network_spec, msg.checksum = spec_json, weights_checksum(payload)
    msg.safetensors = array.array("B", payload)
    return msg


class WeightsError(ValueError):
    pass


def msg_to_weights(msg: PolicyWeights) -> dict:
    """Verify the checksum, then parse safetensors (which cannot execute code). Raises WeightsError."""
    from safetensors.torch import load

    payload = bytes(msg.safetensors)
    if weights_checksum(payload) != msg.checksum:
        raise WeightsError(f"checksum mismatch for weights version {msg.version}")
    try:
        return load(payload)
    except Exception as e:  # safetensors raises SafetensorError on anything that is not its format
        raise WeightsError(f"weights version {msg.version} are not valid safetensors: {e}") from None
