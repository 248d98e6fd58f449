"""Fusion of the semantic weights w with the gate's p, and of expert actions into a_ref.

The paper's skill-transfer layer (§3.3): w̃ = α·w + (1−α)·p, then a_ref = Σ_i w̃_i π_i(s). Both are
torch and differentiable, so the gate can be trained through them (`gate.gate_loss`); they take
any leading batch shape. `precision_fusion` is the alternative for Gaussian experts: the product
of the experts' Gaussians each raised to its weight, so a confident expert pulls harder.
`fuse_actions` is the numpy path for acting in an env, where no gradient is needed.

Expert order is the caller's (the agent uses the library cards' order) and must be the same in
w, p and the expert actions.
"""

from __future__ import annotations

import math

import numpy as np
import torch

ALPHA = 0.7
"""The paper's fusion coefficient (§4.1): 0.7 of the weight from the plan, 0.3 from the gate."""

DISTRIBUTION_TOLERANCE = 1e-4
"""How far a weight row may sum from 1 (float32 softmax outputs are off by ~1e-7 per expert)."""

ArrayLike = torch.Tensor | np.ndarray


def check_alpha(alpha: float) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)):
        raise TypeError(f"alpha must be a number in [0, 1], got {alpha!r}")
    if not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise ValueError(
            f"alpha must lie in [0, 1] (paper: {ALPHA}; 1 disables the gate), got {alpha}"
        )
    return float(alpha)


def _tensor(x: ArrayLike, what: str) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        t = x
    elif isinstance(x, np.ndarray):
        # torch cannot share a read-only array (env observations can be): copy those.
        t = torch.from_numpy(np.ascontiguousarray(x) if x.flags.writeable else x.copy())
    else:
        raise TypeError(f"{what} must be a torch.Tensor or numpy array, got {type(x).__name__}")
    if not t.is_floating_point():
        raise TypeError(f"{what} must hold floats, got dtype {t.dtype}")
    if t.ndim == 0:
        raise ValueError(f"{what} must have at least one dimension (the experts)")
    return t


def _check_batch_dims(w: torch.Tensor, per_expert: torch.Tensor, what: str) -> None:
    """Weights (..., N) must broadcast against per-expert values (..., N, A)."""
    try:
        torch.broadcast_shapes(w.shape[:-1], per_expert.shape[:-2])
    except RuntimeError:
        raise ValueError(
            f"weights {tuple(w.shape)} and {what} {tuple(per_expert.shape)} have "
            "batch dims that do not broadcast"
        ) from None


def _check_finite(t: torch.Tensor, what: str) -> None:
    if not bool(torch.isfinite(t.detach()).all()):
        raise ValueError(f"{what} holds NaN or inf")


def check_distribution_rows(
    weights: torch.Tensor, what: str, tolerance: float = DISTRIBUTION_TOLERANCE
) -> None:
    """Raise unless every row (last dim) of `weights` is finite, >= 0 and sums to 1."""
    with torch.no_grad():
        w = weights.detach()
        _check_finite(w, what)
        if bool((w < -tolerance).any()):
            raise ValueError(f"{what} holds negative weights (min {w.min().item():.3g})")
        error = (w.sum(-1) - 1.0).abs().max().item()
        if error > tolerance:
            raise ValueError(
                f"{what} rows must sum to 1 over the experts (last dim); the worst "
                f"row is off by {error:.3g}"
            )


def fuse_weights(
    w: ArrayLike, p: ArrayLike, alpha: float = ALPHA, *, check: bool = True
) -> torch.Tensor:
    """w̃ = α·w + (1−α)·p over the last dim (experts); w and p broadcast, e.g. w (N,), p (B, N).

    α = 1 returns w exactly (the "no gate" ablation), α = 0 returns p. `check=False` skips the
    distribution checks (each costs a device sync) in hot loops whose inputs are known good.
    """
    alpha = check_alpha(alpha)
    w, p = _tensor(w, "w"), _tensor(p, "p")
    if w.shape[-1] != p.shape[-1]:
        raise ValueError(
            f"w has {w.shape[-1]} experts and p has {p.shape[-1]}; both must list "
            "the same experts in the same order (last dim)"
        )
    try:
        torch.broadcast_shapes(w.shape, p.shape)
    except RuntimeError:
        raise ValueError(f"w {tuple(w.shape)} and p {tuple(p.shape)} do not broadcast") from None
    if check:
        check_distribution_rows(w, "w")
        check_distribution_rows(p, "p")
    dtype = torch.promote_types(w.dtype, p.dtype)
    w, p = w.to(dtype), p.to(dtype)
    if alpha == 1.0:  # exactly w, and no dependence on p at all (not even a zero gradient path)
        return w.expand(torch.broadcast_shapes(w.shape, p.shape))
    return alpha * w + (1.0 - alpha) * p


def reference_action(
    weights: ArrayLike, expert_actions: ArrayLike, *, check: bool = True
) -> torch.Tensor:
    """a_ref = Σ_i w̃_i a_i: weights (..., N), expert actions (..., N, A) → (..., A).

    Leading dims broadcast, so one weight row (N,) can mix a whole batch of expert actions.
    """
    w, a = _tensor(weights, "weights"), _tensor(expert_actions, "expert_actions")
    if a.ndim < 2:
        raise ValueError(f"expert_actions must be (..., N, A), got shape {tuple(a.shape)}")
    if w.shape[-1] != a.shape[-2]:
        raise ValueError(
            f"weights name {w.shape[-1]} experts but expert_actions has "
            f"{a.shape[-2]} (shape {tuple(a.shape)}; expected (..., N, A))"
        )
    _check_batch_dims(w, a, "expert_actions")
    if check:
        check_distribution_rows(w, "weights")
        _check_finite(a, "expert_actions")
    dtype = torch.promote_types(w.dtype, a.dtype)
    return (w.to(dtype).unsqueeze(-1) * a.to(dtype)).sum(-2)


def precision_fusion(
    weights: ArrayLike, means: ArrayLike, stds: ArrayLike, *, check: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """The weighted product of the experts' diagonal Gaussians: (mean, std), each (..., A).

    Raising each expert's N(μ_i, σ_i²) to its weight w_i and multiplying gives, per action dim, a
    Gaussian with precision Σ_i w_i/σ_i² and mean Σ_i (w_i/σ_i²) μ_i / precision. Unlike the
    linear a_ref, an expert that is sure of a joint (small σ_i) dominates that joint while an
    unsure one barely moves it; with equal stds it reduces to a_ref with std σ (since Σ w_i = 1).
    The weights (..., N) must be a distribution; means and stds are (..., N, A), stds > 0.
    """
    w = _tensor(weights, "weights")
    mu, sigma = _tensor(means, "means"), _tensor(stds, "stds")
    if mu.ndim < 2 or mu.shape != sigma.shape:
        raise ValueError(
            f"means and stds must both be (..., N, A) of one shape, got "
            f"{tuple(mu.shape)} and {tuple(sigma.shape)}"
        )
    if w.shape[-1] != mu.shape[-2]:
        raise ValueError(f"weights name {w.shape[-1]} experts but means has {mu.shape[-2]}")
    _check_batch_dims(w, mu, "means")
    if check:
        check_distribution_rows(w, "weights")
        _check_finite(mu, "means")
        if not bool((sigma.detach() > 0).all()) or not bool(torch.isfinite(sigma.detach()).all()):
            raise ValueError(
                "stds must be finite and > 0 (an expert with std 0 has infinite "
                "precision; clamp it to a floor first)"
            )
    dtype = torch.promote_types(torch.promote_types(w.dtype, mu.dtype), sigma.dtype)
    w, mu, sigma = w.to(dtype), mu.to(dtype), sigma.to(dtype)
    scaled = w.unsqueeze(-1) / sigma.square()  # (..., N, A): w_i / σ_i²
    precision = scaled.sum(-2)
    mean = (scaled * mu).sum(-2) / precision
    return mean, precision.rsqrt()


def fused_action(
    weights: torch.Tensor, expert_actions: np.ndarray, stds: np.ndarray | None = None
) -> np.ndarray:
    """One acting step's a_ref from fused weights (N,) and the experts' actions (N, A): linear,
    or precision-weighted when their stds (N, A, > 0) are given; clipped to [-1, 1], float32.
    Unchecked (the acting path; the inputs come from the guide)."""
    actions = torch.from_numpy(np.asarray(expert_actions))
    if stds is None:
        a_ref = reference_action(weights, actions, check=False)
    else:
        a_ref, _ = precision_fusion(
            weights, actions, torch.from_numpy(np.asarray(stds)), check=False
        )
    return a_ref.clamp(-1, 1).numpy().astype(np.float32)


def fuse_actions(
    w: np.ndarray, p: np.ndarray, expert_actions: np.ndarray, alpha: float = ALPHA
) -> np.ndarray:
    """The numpy path for acting: a_ref from w (N,), p (N,) or (B, N) and actions (N, A) or
    (B, N, A); returns float32 (A,) or (B, A). Same checks as the torch functions."""
    with torch.no_grad():
        fused = fuse_weights(np.array(w, np.float64), np.array(p, np.float64), alpha)
        a_ref = reference_action(fused, np.array(expert_actions, np.float64))
    return a_ref.numpy().astype(np.float32)
