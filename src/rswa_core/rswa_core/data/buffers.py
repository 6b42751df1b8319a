"""Experience storage: a preallocated ring replay buffer (off-policy) and a GAE rollout buffer (PPO).

Both serve the trainer through one interface: add_transitions(t, action_norm, stream), len(),
next_batch(batch_size, device) (a sampled minibatch, or the whole rollout), and state() /
load_state() for checkpoints (None: nothing worth keeping).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from rswa_core.data.transitions import Transitions

TRANSITION_FIELDS = ("obs", "action", "reward", "next_obs", "terminated")


class ReplayBuffer:
    """Fixed-capacity ring of transitions in numpy arrays: O(1) insert per batch, O(batch) sample.

    Actions are stored normalised to [-1, 1]. With bootstrap_k > 0 every transition also gets a
    Bernoulli(p) mask over the K critics, drawn once at insert (Bootstrapped DQN).
    """

    on_policy = False

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, seed: int = 0,
                 bootstrap_k: int = 0, bootstrap_p: float = 0.5):
        self.capacity, self.obs_dim, self.action_dim = capacity, obs_dim, action_dim
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros((capacity, action_dim), np.float32)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.masks = np.zeros((capacity, bootstrap_k), np.bool_) if bootstrap_k else None
        self.bootstrap_p = bootstrap_p
        self.rng = np.random.default_rng(seed)
        self.size = 0
        self.next_index = 0
        self.total_added = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, reward, next_obs, terminated) -> None:
        """Append n transitions (arrays with a leading axis n); wraps around, overwriting the oldest."""
        n = len(reward)
        self.total_added += n
        if n > self.capacity:  # only the newest `capacity` can be kept
            obs, action, reward, next_obs, terminated = (x[-self.capacity:] for x in
                                                         (obs, action, reward, next_obs, terminated))
            n = self.capacity
        idx = (self.next_index + np.arange(n)) % self.capacity
        self.obs[idx], self.action[idx], self.reward[idx] = obs, action, reward
        self.next_obs[idx], self.terminated[idx] = next_obs, terminated
        if self.masks is not None:
            self.masks[idx] = self.rng.random((n, self.masks.shape[1])) < self.bootstrap_p
        self.next_index = (self.next_index + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def add_transitions(self, t: Transitions, action_norm: np.ndarray, stream: str = "") -> None:
        self.add(t.obs, action_norm, t.reward, t.next_obs, t.terminated.astype(np.float32))

    def end_stream(self, stream: str) -> None:
        """Nothing: replayed transitions stand alone."""

    def next_batch(self, batch_size: int, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        return self.sample(batch_size, device)

    def sample(self, batch_size: int, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        if self.size == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, batch_size)
        batch = {name: torch.from_numpy(getattr(self, name)[idx]).to(device) for name in TRANSITION_FIELDS}
        if self.masks is not None:
            batch["masks"] = torch.from_numpy(self.masks[idx].T.astype(np.float32)).to(device)  # [K, B]
        return batch

    def state(self) -> dict:
        n = self.size
        arrays = {name: getattr(self, name)[:n].copy() for name in TRANSITION_FIELDS}
        if self.masks is not None:
            arrays["masks"] = self.masks[:n].copy()
        return {"arrays": arrays, "next_index": self.next_index, "total_added": self.total_added,
                "rng": self.rng.bit_generator.state}

    def load_state(self, state: dict) -> None:
        arrays = state["arrays"]
        n = len(arrays["reward"])
        for name, value in arrays.items():
            getattr(self, name)[:n] = value
        self.size, self.next_index, self.total_added = n, state["next_index"], state["total_added"]
        self.rng.bit_generator.state = state["rng"]


class OfflineBuffer(ReplayBuffer):
    """Prior data (RLPD's offline buffer): grows to hold every seeded transition, and is never
    evicted. `mixed_batch` draws a fixed share of each minibatch from it."""

    def __init__(self, obs_dim: int, action_dim: int, seed: int = 0, bootstrap_k: int = 0, bootstrap_p: float = 0.5):
        super().__init__(1024, obs_dim, action_dim, seed, bootstrap_k, bootstrap_p)

    def _hold(self, n: int) -> None:
        """Room for n transitions in all, the ones held kept (a ring never full never wraps)."""
        if n <= self.capacity:
            return
        capacity = max(n, 2 * self.capacity)
        for name in (*TRANSITION_FIELDS, "masks"):
            old = getattr(self, name)
            if old is not None:
                grown = np.zeros((capacity, *old.shape[1:]), old.dtype)
                grown[:self.size] = old[:self.size]
                setattr(self, name, grown)
        self.capacity = capacity

    def add(self, obs, action, reward, next_obs, terminated) -> None:
        self._hold(self.size + len(reward))
        super().add(obs, action, reward, next_obs, terminated)

    def load_state(self, state: dict) -> None:
        self._hold(len(state["arrays"]["reward"]))
        super().load_state(state)


def mixed_batch(online: ReplayBuffer, offline: OfflineBuffer, batch_size: int, offline_ratio: float,
                device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """round(offline_ratio * batch_size) rows from the offline buffer, the rest from the online one
    (RLPD's symmetric sampling at 0.5)."""
    n_offline = round(offline_ratio * batch_size)
    parts = [b.sample(n, device) for b, n in ((offline, n_offline), (online, batch_size - n_offline)) if n]
    # masks are [K, B]: joined along the batch axis
    return {k: torch.cat([p[k] for p in parts], dim=1 if k == "masks" else 0) for k in parts[0]}


class BatchSource:
    """The minibatches an update learns from: the buffer's, or, where the run holds its seed_from data
    apart (offline_ratio > 0), both mixed (mixed_batch)."""

    def __init__(self, buffer, offline: OfflineBuffer | None, batch_size: int, offline_ratio: float):
        self.buffer, self.offline, self.batch_size, self.offline_ratio = buffer, offline, batch_size, offline_ratio

    @property
    def seed_buffer(self) -> ReplayBuffer:
        """Where seed_from data goes: the offline buffer where there is one, else the replay buffer."""
        return self.buffer if self.offline is None else self.offline

    def next(self, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        if self.offline is None:
            return self.buffer.next_batch(self.batch_size, device)
        return mixed_batch(self.buffer, self.offline, self.batch_size, self.offline_ratio, device)


class RolloutBuffer:
    """On-policy transitions of one policy version, kept per actor stream so GAE runs over contiguous steps."""

    on_policy = True

    def __init__(self):
        self.streams: dict[str, list[dict[str, np.ndarray]]] = {}
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, stream: str, obs, action, reward, next_obs, terminated, truncated, log_prob, episode_id) -> None:
        self.streams.setdefault(stream, []).append(dict(
            obs=np.asarray(obs, np.float32), action=np.asarray(action, np.float32),
            reward=np.asarray(reward, np.float32), next_obs=np.asarray(next_obs, np.float32),
            terminated=np.asarray(terminated, np.float32), truncated=np.asarray(truncated, np.float32),
            log_prob=np.asarray(log_prob, np.float32), episode_id=np.asarray(episode_id, np.uint64)))
        self.size += len(reward)

    def add_transitions(self, t: Transitions, action_norm: np.ndarray, stream: str) -> None:
        self.add(stream, t.obs, action_norm, t.reward, t.next_obs, t.terminated, t.truncated, t.log_prob, t.episode_id)

    def end_stream(self, stream: str) -> None:
        """The stream stops where it is (its actor restarted): what it sends next is a new trajectory,
        and GAE bootstraps at this one's last step."""
        if stream in self.streams:
            self.streams[f"{stream}#ended{len(self.streams)}"] = self.streams.pop(stream)

    def next_batch(self, batch_size: int = 0, device=None) -> dict[str, np.ndarray]:
        """The whole rollout, which then starts afresh (batch_size and device: the replay buffer's)."""
        batch = self.concatenated()
        self.clear()
        return batch

    def state(self) -> None:
        """Nothing: a partial rollout is on-policy data of a policy a resumed run may not reproduce."""
        return None

    def load_state(self, state) -> None:
        pass

    def clear(self) -> None:
        self.streams.clear()
        self.size = 0

    def concatenated(self) -> dict[str, np.ndarray]:
        """All streams joined; `segment_end` is 1 where the next row does not continue the same trajectory."""
        parts = []
        for chunks in self.streams.values():
            stream = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
            end = np.maximum(stream["terminated"], stream["truncated"])
            episode = stream.pop("episode_id")
            end[:-1][episode[1:] != episode[:-1]] = 1.0  # an episode the actor ended without a step (a robot lost)
            end[-1] = 1.0  # the stream stops here: bootstrap from V(next_obs), no advantage carried over
            stream["segment_end"] = end
            parts.append(stream)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def bootstrap_masks(cfg) -> int:
    """The masks each stored transition carries: K for a Bootstrapped ensemble, else none."""
    return cfg.ensemble.k if cfg.ensemble.weighting == "bootstrapped" else 0


def make_buffer(cfg, obs_dim: int, action_dim: int, seed: int, capacity: int = 0) -> ReplayBuffer | RolloutBuffer:
    """The buffer a run of cfg learns from: PPO's rollout, or a replay buffer of cfg.replay_size."""
    if cfg.algo == "ppo":
        return RolloutBuffer()
    return ReplayBuffer(capacity or cfg.replay_size, obs_dim, action_dim, seed, bootstrap_masks(cfg),
                        cfg.ensemble.bootstrap_p)


def synthetic_update_inputs(cfg, obs_dim: int, action_dim: int, device=None, seed: int = 0, size: int = 4096):
    """Random transitions through the buffer a run of cfg learns from, for benchmarks and tests: a
    function returning a replay minibatch per call, or (PPO) one whole rollout, the same each call."""
    on_policy = cfg.algo == "ppo"
    t = Transitions.random(cfg.ppo.rollout_steps if on_policy else size, obs_dim, action_dim, seed)
    buffer = make_buffer(cfg, obs_dim, action_dim, seed, capacity=size)
    if on_policy:
        t = dataclasses.replace(t, log_prob=np.full(len(t), -1.0, np.float32))
        buffer.add_transitions(t, t.action, "synthetic")
        rollout = buffer.next_batch()
        return lambda: rollout
    buffer.add_transitions(t, t.action)
    batch_size = cfg.algo_params().batch_size
    return lambda: buffer.sample(batch_size, device or "cpu")


def generalized_advantages(reward: np.ndarray, value: np.ndarray, next_value: np.ndarray,
                           terminated: np.ndarray, segment_end: np.ndarray, gamma: float,
                           lam: float) -> np.ndarray:
    """GAE over rows in time order. Terminated: no bootstrap; truncated or stream end: bootstrap from
    V(next_obs) but carry no advantage across the boundary. reward, terminated, segment_end [T];
    value, next_value [T], or [K, T] for K value functions at once -> advantages of value's shape."""
    delta = reward + gamma * (1.0 - terminated) * next_value - value  # [T] or [K, T]
    carry = gamma * lam * (1.0 - segment_end)  # [T]
    advantages = np.zeros_like(delta)
    running = 0.0 if delta.ndim == 1 else np.zeros(delta.shape[:-1], delta.dtype)  # [] or [K]
    for t in range(delta.shape[-1] - 1, -1, -1):
        running = delta[..., t] + carry[t] * running
        advantages[..., t] = running
    return advantages
