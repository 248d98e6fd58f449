"""The DreamerV3 loss pieces that are pure math: KL with free bits, λ-returns, return scale.

Kept apart from the agent so each can be tested against a hand computation.
"""

from __future__ import annotations

import torch


def categorical_kl(p_logits: torch.Tensor, q_logits: torch.Tensor) -> torch.Tensor:
    """KL[p ‖ q] of categoricals given as log-probs (..., classes, latents), summed over the
    classes and latents → (...)."""
    return (p_logits.exp() * (p_logits - q_logits)).sum((-2, -1))


def kl_losses(
    post: torch.Tensor, prior: torch.Tensor, free_nats: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L_dyn, L_rep, raw KL) per step: L_dyn = max(free, KL[sg(q) ‖ p]) trains the prior,
    L_rep = max(free, KL[q ‖ sg(p)]) the posterior; clipping below at `free_nats` (free bits)
    stops the representation from collapsing once the KL is already small."""
    dyn = categorical_kl(post.detach(), prior)
    rep = categorical_kl(post, prior.detach())
    return dyn.clamp(min=free_nats), rep.clamp(min=free_nats), dyn.detach()


def lambda_return(
    reward: torch.Tensor, value: torch.Tensor, disc: torch.Tensor, lam: float
) -> torch.Tensor:
    """R_t = r_{t+1} + d_{t+1}[(1 − λ) v_{t+1} + λ R_{t+1}], R_H = v_H (V1 `VFunction.score`).

    reward (H, N): r_{t+1}, the reward predicted at the state reached by step t; value (H+1, N)
    at every imagined state; disc (H, N): γ·c_{t+1}. Returns (H, N) for t = 0..H−1.
    """
    if value.shape[0] != reward.shape[0] + 1 or disc.shape != reward.shape:
        raise ValueError(
            f"need reward (H, N), value (H+1, N), disc (H, N); got "
            f"{tuple(reward.shape)}, {tuple(value.shape)}, {tuple(disc.shape)}"
        )
    interm = reward + disc * value[1:] * (1 - lam)
    returns = [value[-1]]
    for t in reversed(range(reward.shape[0])):
        returns.append(interm[t] + disc[t] * lam * returns[-1])
    return torch.stack(returns[:0:-1])


class ReturnNormalizer:
    """S = max(limit, EMA(P_high(R)) − EMA(P_low(R))), percentiles over the whole imagined
    batch (V1 `Moments`, impl perc_ema): advantages are divided by S, so large returns are
    scaled down while small (sparse) ones are not scaled up. The EMAs start at 0 (as V1)."""

    def __init__(
        self,
        decay: float,
        low: float,
        high: float,
        limit: float,
        device: torch.device | str = "cpu",
    ) -> None:
        self.decay, self.limit = decay, limit
        self.low = torch.zeros((), device=device)
        self.high = torch.zeros((), device=device)
        self._q = torch.tensor([low / 100.0, high / 100.0], device=device)

    def update(self, returns: torch.Tensor) -> torch.Tensor:
        """Fold this batch's percentiles into the EMAs; returns the new scale S."""
        low, high = torch.quantile(returns.detach().float().flatten(), self._q.to(returns.device))
        self.low.lerp_(low, 1 - self.decay)
        self.high.lerp_(high, 1 - self.decay)
        return self.scale

    @property
    def scale(self) -> torch.Tensor:
        return (self.high - self.low).clamp(min=self.limit)
