"""K networks as one: parameters stacked on a leading member axis, evaluated by batched matmul."""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import torch
from torch import nn


class EnsembleLinear(nn.Module):
    """M independent affine maps, weight [M, in, out], bias [M, 1, out] (CORL's VectorizedLinear)."""

    def __init__(self, members: int, in_features: int, out_features: int):
        super().__init__()
        self.members, self.in_features, self.out_features = members, in_features, out_features
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(members, 1, out_features))
        # Same distribution as each nn.Linear would get: U(-1/sqrt(in), 1/sqrt(in)).
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor, members: slice | None = None) -> torch.Tensor:
        """x [M, B, in], or [B, in] that every member reads -> x @ W + b [M, B, out], for `members` only."""
        weight, bias = self._params(members)
        return torch.baddbmm(bias, _per_member(x, weight), weight)

    def dot(self, x: torch.Tensor, members: slice | None = None) -> torch.Tensor:
        """The same map for one output unit, as a product and a sum over the inputs: [M, B, 1]."""
        weight, bias = self._params(members)
        return (_per_member(x, weight) * weight.transpose(1, 2)).sum(-1, keepdim=True) + bias

    def _params(self, members: slice | None) -> tuple[torch.Tensor, torch.Tensor]:
        # All members: the parameters themselves (a slice's backward would copy their gradients).
        return (self.weight, self.bias) if members is None else (self.weight[members], self.bias[members])


def _per_member(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """An input every member reads, [B, in], as [M, B, in]: a view, not a copy per member."""
    return x.expand(weight.shape[0], *x.shape) if x.dim() == 2 else x


class EnsembleLayerNorm(nn.Module):
    """LayerNorm over the features of each of M members, with a scale and shift per member [M, 1, F]."""

    def __init__(self, members: int, features: int):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(members, 1, features))
        self.shift = nn.Parameter(torch.zeros(members, 1, features))

    def forward(self, x: torch.Tensor, members: slice | None = None) -> torch.Tensor:
        scale, shift = (self.scale, self.shift) if members is None else (self.scale[members], self.shift[members])
        return torch.addcmul(shift, nn.functional.layer_norm(x, x.shape[-1:]), scale)


# Floats of one layer's activations that a chunk of members holds (2 MB): the fastest chunks on a
# 2-core EPYC (family 26) for PPO's K=100 64x64 value nets on a minibatch of 64 (all in one) and on
# a rollout of 2,048 (4 a chunk), and for TD3's 2x256 critics on 256 (8 a chunk).
ACTIVATION_BUDGET = 1 << 19


class EnsembleMLP(nn.Module):
    """M MLPs with ReLU hidden layers; output [M, B, out].

    Members are evaluated in chunks, each chunk through the whole MLP: every chunk is one batched
    matmul per layer, and its activations stay in cache. All M at once would stream activations of
    M*B*hidden floats (52 MB per layer at M=200, B=256) through memory. A chunk holds as many
    members as fit ACTIVATION_BUDGET, and at least 2 (`chunk` sets the least instead). Every
    member's arithmetic is the same whatever the chunk, but in a chunk of one, which takes another
    matmul kernel: so none is made.

    dot_output: an output layer of one unit as a product and a sum over its inputs, not a batched
    matrix-vector product (which runs at a small fraction of the hidden layers' rate on CPUs). It
    rounds differently, so it is an option: PPO's own-target reading takes it.

    precision "bf16": the matmuls (forward and backward) run in bfloat16 under autocast, on CPU
    (AMX) or CUDA; the parameters, their gradients and the output stay fp32.

    layer_norm: LayerNorm after each hidden affine map, before the ReLU (beyond the paper; RLPD and
    DroQ put it in their critics).
    """

    def __init__(self, members: int, in_features: int, hidden: Sequence[int], out_features: int,
                 chunk: int | None = None, precision: str = "fp32", layer_norm: bool = False,
                 dot_output: bool = False):
        super().__init__()
        sizes = [in_features, *hidden, out_features]
        self.members, self.chunk, self.precision, self.widest = members, chunk, precision, max(sizes)
        self.dot_output = dot_output and out_features == 1
        self.layers = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.norms = nn.ModuleList(EnsembleLayerNorm(members, h) for h in hidden) if layer_norm else None

    def forward(self, x: torch.Tensor, members: slice | None = None) -> torch.Tensor:
        if self.precision == "fp32":
            return self._members(x, members)
        with torch.autocast(x.device.type, dtype=torch.bfloat16):
            return self._members(x, members).float()

    def _members(self, x: torch.Tensor, members: slice | None) -> torch.Tensor:
        first, stop, _ = (members or slice(None)).indices(self.members)
        count = stop - first
        chunk = self.chunk or max(2, ACTIVATION_BUDGET // (x.shape[-2] * self.widest))
        chunks = count // chunk  # chunks of at least `chunk` members each, their sizes 1 apart at most
        if chunks <= 1:
            return self._mlp(x, members)
        xs = x.tensor_split(chunks) if x.dim() == 3 else [x] * chunks
        return torch.cat([self._mlp(xc, slice(first + a, first + b))
                          for (a, b), xc in zip(chunk_bounds(count, chunks), xs)])

    def _mlp(self, x: torch.Tensor, members: slice | None) -> torch.Tensor:
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            if i == last and self.dot_output:
                return layer.dot(x, members)
            x = layer(x, members)
            if self.norms is not None and i < len(self.norms):
                x = self.norms[i](x, members)
            if i < last:
                x = x.relu_()  # in place: baddbmm's (and addcmul's) backward does not need its output
        return x


def chunk_bounds(count: int, chunks: int) -> list[tuple[int, int]]:
    """[start, stop) of each chunk, as tensor_split cuts `count` rows: the first count % chunks get one more."""
    size, extra = divmod(count, chunks)
    stops = [(c + 1) * size + min(c + 1, extra) for c in range(chunks)]
    return list(zip([0, *stops[:-1]], stops))


class EnsembleQ(nn.Module):
    """G groups of K critics Q^k_i(s, a) (G=2: the two ensembles of eq. 5's clipped double Q)."""

    def __init__(self, groups: int, k: int, obs_dim: int, action_dim: int, hidden: Sequence[int],
                 precision: str = "fp32", layer_norm: bool = False):
        super().__init__()
        self.groups, self.k = groups, k
        self.net = EnsembleMLP(groups * k, obs_dim + action_dim, hidden, 1, precision=precision, layer_norm=layer_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor, group: int | None = None) -> torch.Tensor:
        """obs [B, obs_dim], action [B, act_dim] -> Q [G, K, B] (or [1, K, B] for one group)."""
        members = None if group is None else slice(group * self.k, (group + 1) * self.k)
        q = self.net(torch.cat([obs, action], dim=-1), members)  # [G*K, B, 1]
        return q.view(-1, self.k, obs.shape[0])


def orthogonal_members(net: EnsembleMLP, output_gain: float) -> None:
    """Each member's layers orthogonal (gain sqrt(2) hidden, output_gain last) with zero biases, as
    nn.init.orthogonal_ would set each member's own nn.Linear (CleanRL's PPO initialisation)."""
    with torch.no_grad():
        for i, layer in enumerate(net.layers):
            gain = output_gain if i == len(net.layers) - 1 else math.sqrt(2)
            for member in layer.weight:  # [in, out]: the transpose of nn.Linear's [out, in]
                member.copy_(nn.init.orthogonal_(torch.empty(member.shape[::-1]), gain).T)
            layer.bias.zero_()


def polyak_update(target: Iterable[torch.Tensor], online: Iterable[torch.Tensor], tau: float) -> None:
    """target <- (1 - tau) * target + tau * online, for all tensors in one fused call."""
    target, online = list(target), list(online)
    with torch.no_grad():
        torch._foreach_lerp_(target, online, tau)


def set_requires_grad(module: nn.Module, flag: bool) -> None:
    for p in module.parameters():
        p.requires_grad_(flag)
