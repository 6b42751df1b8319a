"""How the K critics are mixed: RSWA and its baselines behind one interface.

Every weighting returns weights w of shape [K, N]: column n mixes the critics for sample n
(N = 1 when one weight vector serves the whole minibatch, which then broadcasts).
"""

from __future__ import annotations

import torch

from rswa_core.config import WEIGHTINGS


def random_simplex_weights(k: int, n: int, generator: torch.Generator | None, device=None) -> torch.Tensor:
    """w'_k ~ U(0,1), w_bar_k = w'_k / sum_i w'_i  (eq. 3). Returns [K, N]."""
    w_prime = torch.rand(k, n, generator=generator, device=device)
    return w_prime / w_prime.sum(dim=0, keepdim=True)


def allocate_by_td_error(w_bar: torch.Tensor, td_abs: torch.Tensor) -> torch.Tensor:
    """Re-sort w_bar so the critic with the j-th largest |TD error| gets the j-th largest weight (sec. 3.1).

    w_bar [K, N], td_abs [K, N] -> w [K, N].
    """
    sorted_weights = w_bar.sort(dim=0, descending=True).values  # [K, N]
    critic_rank_order = td_abs.argsort(dim=0, descending=True)  # [K, N]: row j = critic with j-th largest error
    return torch.empty_like(w_bar).scatter_(0, critic_rank_order, sorted_weights)


class Weighting:
    """Draws the critic weights of one update.

    name: one of WEIGHTINGS. allocation: "batch" (one weight vector per update, from |TD errors|
    averaged over the minibatch) or "sample" (one vector per transition).
    """

    def __init__(self, name: str, k: int, allocation: str = "batch"):
        if name not in WEIGHTINGS:
            raise ValueError(f"unknown weighting {name!r}; choose one of {', '.join(WEIGHTINGS)}")
        if name == "none" and k != 1:
            raise ValueError("weighting 'none' is the plain algorithm and needs k=1")
        if allocation not in ("batch", "sample"):
            raise ValueError(f"allocation must be 'batch' or 'sample', not {allocation!r}")
        self.name, self.k, self.allocation = name, k, allocation

    @property
    def needs_td_errors(self) -> bool:
        return self.name == "rswa"

    @property
    def uses_masks(self) -> bool:
        return self.name == "bootstrapped"

    def columns(self, batch_size: int) -> int:
        return batch_size if self.allocation == "sample" else 1

    def sample(self, td_abs: torch.Tensor | None, batch_size: int, generator: torch.Generator | None,
               device=None) -> torch.Tensor:
        """td_abs: per-critic |TD error| [K, B] (eq. 1/2), needed by rswa only. Returns w [K, N]."""
        n = self.columns(batch_size)
        if self.name in ("averaged", "bootstrapped", "none"):
            return torch.full((self.k, n), 1.0 / self.k, device=device)
        w_bar = random_simplex_weights(self.k, n, generator, device)
        if self.name == "rswu":
            return w_bar
        assert td_abs is not None and td_abs.shape == (self.k, batch_size), td_abs
        if self.allocation == "batch":
            td_abs = td_abs.mean(dim=1, keepdim=True)  # [K, 1]: eq. 1 averaged over the minibatch
        return allocate_by_td_error(w_bar, td_abs)


def mix(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """sum_k w_k * values_k: values [..., K, B], weights [K, N] with N in {1, B} -> [..., B]."""
    return (values * weights).sum(dim=-2)
