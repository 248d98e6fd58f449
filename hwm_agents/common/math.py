"""Symlog transforms, two-hot discrete regression and a running value scale.

Symlog and two-hot are shared by TD-MPC2 and DreamerV3; the running scale is TD-MPC2's Q scale,
also used by the MetaWorld gate so its entropy weight means the same at any reward scale.

Both regress rewards and values onto a fixed grid of bins in symlog space: the target x becomes a
two-hot vector on the two bins around symlog(x), the prediction is symexp of the softmax-weighted
bin centres, and the loss is the soft cross-entropy. TD-MPC2 uses 101 bins on [-10, 10];
DreamerV3 255 bins on [-20, 20].
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def symlog(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.log1p(x.abs())


def symexp(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.expm1(x.abs())


def soft_ce(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Cross-entropy against a soft target distribution, over the last axis (no reduction)."""
    return -(target * F.log_softmax(logits, dim=-1)).sum(-1)


class TwoHot:
    """Two-hot encoding on `num_bins` evenly spaced bins over [vmin, vmax] in symlog space."""

    def __init__(
        self, num_bins: int, vmin: float, vmax: float, device: torch.device | str = "cpu"
    ) -> None:
        if num_bins < 2 or not vmin < vmax:
            raise ValueError(f"need num_bins >= 2 and vmin < vmax, got {num_bins}, {vmin}, {vmax}")
        self.num_bins, self.vmin, self.vmax = num_bins, float(vmin), float(vmax)
        self.bin_size = (self.vmax - self.vmin) / (num_bins - 1)
        self.bins = torch.linspace(self.vmin, self.vmax, num_bins, device=device)

    def to(self, device: torch.device | str) -> TwoHot:
        self.bins = self.bins.to(device)
        return self

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Targets x of shape (...) → two-hot vectors (..., num_bins); x beyond the range clamps."""
        y = symlog(x).clamp(self.vmin, self.vmax)
        position = (y - self.vmin) / self.bin_size
        low = position.floor().clamp(max=self.num_bins - 2)
        upper_weight = (position - low).unsqueeze(-1)
        low = low.long().unsqueeze(-1)
        out = torch.zeros(*x.shape, self.num_bins, device=x.device, dtype=x.dtype)
        out.scatter_(-1, low, 1.0 - upper_weight)
        out.scatter_add_(-1, low + 1, upper_weight)
        return out

    def decode(self, logits: torch.Tensor) -> torch.Tensor:
        """Logits (..., num_bins) → values (...): symexp of the expected bin under softmax."""
        return symexp(F.softmax(logits.float(), dim=-1) @ self.bins)


class RunningScale:
    """S ← lerp(S, max(P95 − P5, 1), τ) over a batch of values (TD-MPC2: the Q-values at t=0);
    values are then divided by S."""

    def __init__(self, tau: float, device: torch.device) -> None:
        self.tau = tau
        self.value = torch.ones((), device=device)
        self._q = torch.tensor([0.05, 0.95], device=device)

    def update(self, x: torch.Tensor) -> None:
        low, high = torch.quantile(x.detach().float().flatten(), self._q)
        self.value.lerp_((high - low).clamp(min=1.0), self.tau)
