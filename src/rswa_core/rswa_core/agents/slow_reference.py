"""Slow per-critic references: a Python loop over nn.Linear stacks. Tests check the vectorised
ensemble against them; `rswa bench learner` times them. Not used for training."""

from __future__ import annotations

import torch
from torch import nn

from rswa_core.agents.ensemble import EnsembleMLP


class LoopMLPs(nn.Module):
    """The same M MLPs as an EnsembleMLP, one nn.Sequential per member, evaluated one after another."""

    def __init__(self, ensemble: EnsembleMLP):
        super().__init__()
        members = []
        for m in range(ensemble.members):
            layers: list[nn.Module] = []
            for i, layer in enumerate(ensemble.layers):
                linear = nn.Linear(layer.in_features, layer.out_features)
                with torch.no_grad():
                    linear.weight.copy_(layer.weight[m].T)
                    linear.bias.copy_(layer.bias[m, 0])
                layers.append(linear)
                if i < len(ensemble.layers) - 1:
                    if ensemble.norms is not None:
                        norm = nn.LayerNorm(layer.out_features)
                        with torch.no_grad():
                            norm.weight.copy_(ensemble.norms[i].scale[m, 0])
                            norm.bias.copy_(ensemble.norms[i].shift[m, 0])
                        layers.append(norm)
                    layers.append(nn.ReLU())
            members.append(nn.Sequential(*layers))
        self.members = nn.ModuleList(members)

    def linears(self, member: int) -> list[nn.Linear]:
        return [m for m in self.members[member] if isinstance(m, nn.Linear)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [B, in] -> [M, B, out]."""
        return torch.stack([member(x) for member in self.members])


class LoopCriticUpdate:
    """The RSWA critic step of critics.WeightedCriticEnsemble.update (eq. 1, 3, 4, 5), one critic at a time."""

    def __init__(self, online: LoopMLPs, target: LoopMLPs, groups: int, k: int, lr: float):
        self.online, self.target, self.groups, self.k = online, target, groups, k
        for p in target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(online.parameters(), lr=lr, fused=True)

    def update(self, batch, next_action, gamma, generator):
        from rswa_core.agents.weighting import allocate_by_td_error, random_simplex_weights

        obs, action, reward, next_obs = batch["obs"], batch["action"], batch["reward"], batch["next_obs"]
        sa, next_sa = torch.cat([obs, action], -1), torch.cat([next_obs, next_action], -1)
        q = [member(sa)[:, 0] for member in self.online.members]  # M x [B]
        with torch.no_grad():
            q_next = [member(next_sa)[:, 0] for member in self.target.members]
            q_sa = [member(sa)[:, 0] for member in self.target.members]
            discount = gamma * (1.0 - batch["terminated"])
            td = torch.stack([(reward + discount * qn - qs).abs().mean() for qn, qs in zip(q_next, q_sa)])
            td = td.view(self.groups, self.k).mean(0)[:, None]  # [K, 1]
            w = allocate_by_td_error(random_simplex_weights(self.k, 1, generator), td)[:, 0]
            mixes = [sum(w[k] * q_next[g * self.k + k] for k in range(self.k)) for g in range(self.groups)]
            y = reward + discount * torch.stack(mixes).min(0).values
        loss = sum(w[m % self.k] * (y - q[m]).pow(2).mean() for m in range(len(q)))
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(loss.detach())
