"""TD-MPC2's implicit world model: encoder, latent dynamics, reward, termination, policy prior,
and a Q ensemble with target copies (`tdmpc2-reference.md` §1).

The Q ensemble keeps its members' weights stacked, (num_q, in, out), and evaluates any subset
with one batched matmul per layer, so planning and the policy loss only pay for the two members
they use. Parameters can be read detached (the policy loss) or from the Polyak target copy.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable

from hwm_agents.tdmpc2.config import TDMPC2Config


class SimNorm(nn.Module):
    """Softmax within consecutive groups of `dim` latent units (64 simplices for L=512)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        return F.softmax(x.view(*shape[:-1], -1, self.dim), dim=-1).view(shape)


class _MishFunction(torch.autograd.Function):
    """Mish with a hand-derived backward from the forward's saved intermediates.

    PyTorch's CPU `mish` and `mish_backward` kernels took a third of a 1M-model update (they
    cost more than the matmuls around them); these few vectorized passes cost about 40% of that.
    With u = eˣ, s = 1 + u and r = 1 / (s² + 1): tanh(softplus(x)) = 1 − 2r, σ(x) = 1 − 1/s,
    and mish'(x) = tanh(sp) + x·σ(x)·(1 − tanh²(sp)). Overflow is harmless: u → inf gives
    r = 0, σ = 1 (mish = x, slope 1); u → 0 gives r = ½, σ = 0 (mish = 0, slope 0).
    """

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        s = torch.exp(x).add_(1.0)
        t = torch.rsub(s.square().add_(1.0).reciprocal_(), 1.0, alpha=2.0)
        ctx.save_for_backward(x, s, t)
        return x * t

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        x, s, t = ctx.saved_tensors
        sigmoid = torch.rsub(s.reciprocal(), 1.0)
        slope = torch.rsub(t * t, 1.0).mul_(sigmoid).mul_(x).add_(t)
        return grad * slope


def mish(x: torch.Tensor) -> torch.Tensor:
    """Mish, x·tanh(softplus(x)), as x − 2x / (1 + (1 + eˣ)²).

    Without a gradient: one exp and in-place arithmetic (PyTorch's CPU Mish kernel costs as
    much as the matmul before it in planning). With one: `_MishFunction`.
    """
    if torch.is_grad_enabled() and x.requires_grad:
        return _MishFunction.apply(x)
    u = torch.exp(x).add_(1.0)
    return torch.addcmul(x, x, u.square_().add_(1.0).reciprocal_(), value=-2.0)


class Mish(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mish(x)


class NormedLinear(nn.Sequential):
    """Linear → (Dropout) → LayerNorm → activation: every hidden layer of TD-MPC2."""

    def __init__(self, in_dim: int, out_dim: int, act: nn.Module, dropout: float = 0.0) -> None:
        layers: list[nn.Module] = [nn.Linear(in_dim, out_dim)]
        if dropout:
            layers.append(nn.Dropout(dropout))
        layers += [nn.LayerNorm(out_dim), act]
        super().__init__(*layers)


def mlp(
    in_dim: int,
    hidden: list[int],
    out_dim: int,
    last_act: nn.Module | None = None,
    dropout: float = 0.0,
) -> nn.Sequential:
    """Hidden NormedLinear(Mish) layers; dropout only in the first; plain or normed last layer."""
    dims = [in_dim, *hidden]
    layers: list[nn.Module] = [
        NormedLinear(dims[i], dims[i + 1], Mish(), dropout * (i == 0)) for i in range(len(hidden))
    ]
    layers.append(
        NormedLinear(dims[-1], out_dim, last_act)
        if last_act is not None
        else nn.Linear(dims[-1], out_dim)
    )
    return nn.Sequential(*layers)


class QEnsemble(nn.Module):
    """`num_q` Q-functions [z, a] → H (Dropout → LN → Mish) → H (LN → Mish) → bins, stacked."""

    def __init__(self, num_q: int, in_dim: int, hidden: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.num_q, self.dropout = num_q, dropout
        dims = [(in_dim, hidden), (hidden, hidden), (hidden, out_dim)]
        self.weights = nn.ParameterList(nn.Parameter(torch.empty(num_q, i, o)) for i, o in dims)
        self.biases = nn.ParameterList(nn.Parameter(torch.zeros(num_q, 1, o)) for _, o in dims)
        self.ln_weights = nn.ParameterList(
            nn.Parameter(torch.ones(num_q, 1, hidden)) for _ in range(2)
        )
        self.ln_biases = nn.ParameterList(
            nn.Parameter(torch.zeros(num_q, 1, hidden)) for _ in range(2)
        )
        for w in self.weights:
            nn.init.trunc_normal_(w, std=0.02)
        nn.init.zeros_(self.weights[-1])  # initial Q is exactly 0 (symmetric bins)

    def params(self) -> list[torch.Tensor]:
        return [*self.weights, *self.biases, *self.ln_weights, *self.ln_biases]

    def forward(
        self,
        x: torch.Tensor,
        members: torch.Tensor | None = None,
        params: list[torch.Tensor] | None = None,
        dropout: bool = True,
    ) -> torch.Tensor:
        """x (N, in) → logits (k, N, bins) for `members` (indices; default all).

        `params` replaces the module's own tensors (target or detached copies, same order as
        `params()`). Dropout applies in training mode unless `dropout=False` (targets).
        """
        p = params if params is not None else self.params()
        n = len(self.weights)
        ws, bs, lnw, lnb = p[:n], p[n : 2 * n], p[2 * n : 2 * n + 2], p[2 * n + 2 :]
        if members is not None:
            ws, bs = [w[members] for w in ws], [b[members] for b in bs]
            lnw, lnb = [w[members] for w in lnw], [b[members] for b in lnb]
        k = ws[0].shape[0]
        h = x.unsqueeze(0).expand(k, *x.shape)
        for i in range(2):
            h = torch.baddbmm(bs[i], h, ws[i])
            if i == 0 and self.dropout and self.training and dropout:
                h = F.dropout(h, self.dropout, training=True)
            h = mish(torch.addcmul(lnb[i], F.layer_norm(h, h.shape[-1:]), lnw[i]))
        return torch.baddbmm(bs[2], h, ws[2])


def _init(module: nn.Module) -> None:
    if isinstance(module, nn.Linear):
        nn.init.trunc_normal_(module.weight, std=0.02)
        nn.init.zeros_(module.bias)


class WorldModel(nn.Module):
    def __init__(self, cfg: TDMPC2Config, obs_dim: int, action_dim: int) -> None:
        super().__init__()
        self.cfg, self.action_dim = cfg, action_dim
        latent, hidden = cfg.latent_dim, cfg.mlp_dim
        enc_hidden = [cfg.enc_dim] * max(cfg.num_enc_layers - 1, 1)  # as the official layers.enc
        self.encoder = mlp(obs_dim, enc_hidden, latent, SimNorm(cfg.simnorm_dim))
        self.dynamics = mlp(latent + action_dim, [hidden, hidden], latent, SimNorm(cfg.simnorm_dim))
        self.reward = mlp(latent + action_dim, [hidden, hidden], cfg.num_bins)
        self.termination = mlp(latent, [hidden, hidden], 1) if cfg.episodic else None
        self.pi = mlp(latent, [hidden, hidden], 2 * action_dim)
        self.apply(_init)
        self.Qs = QEnsemble(cfg.num_q, latent + action_dim, hidden, cfg.num_bins, cfg.dropout)
        nn.init.zeros_(self.reward[-1].weight)
        self.target_params = [p.detach().clone() for p in self.Qs.params()]
        self.log_std_span = cfg.log_std_max - cfg.log_std_min

    # --- components -----------------------------------------------------------------------------
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.encoder(obs)

    def next(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.dynamics(torch.cat([z, a], dim=-1))

    def reward_logits(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.reward(torch.cat([z, a], dim=-1))

    def termination_logit(self, z: torch.Tensor) -> torch.Tensor:
        return self.termination(z).squeeze(-1)

    def policy(
        self, z: torch.Tensor, noise: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Gaussian-tanh prior: (sampled action, mean action tanh(μ), log π of the sample).

        log σ = min + ½(max − min)(tanh(x) + 1). log π follows the original TD-MPC2 code
        (`b67b21c`): A·(Σ(−ε²/2 − log σ) − ½ ln 2π) minus the tanh Jacobian.
        """
        mu, raw = self.pi(z).chunk(2, dim=-1)
        log_std = self.cfg.log_std_min + 0.5 * self.log_std_span * (torch.tanh(raw) + 1)
        eps = torch.randn_like(mu) if noise is None else noise
        u = mu + eps * log_std.exp()
        a = torch.tanh(u)
        residual = (-0.5 * eps.pow(2) - log_std).sum(-1)
        log_prob = self.action_dim * (residual - 0.5 * math.log(2 * math.pi))
        log_prob = log_prob - torch.log(F.relu(1 - a.pow(2)) + 1e-6).sum(-1)
        return a, torch.tanh(mu), log_prob

    def q_logits(
        self,
        z: torch.Tensor,
        a: torch.Tensor,
        members: torch.Tensor | None = None,
        target: bool = False,
        detach: bool = False,
    ) -> torch.Tensor:
        params = (
            self.target_params
            if target
            else ([p.detach() for p in self.Qs.params()] if detach else None)
        )
        return self.Qs(torch.cat([z, a], dim=-1), members, params, dropout=not target)

    @torch.no_grad()
    def update_targets(self, tau: float) -> None:
        torch._foreach_lerp_(self.target_params, [p.detach() for p in self.Qs.params()], tau)

    def to(self, *args, **kwargs) -> WorldModel:  # the target copies are plain tensors
        super().to(*args, **kwargs)
        device = next(self.parameters()).device
        self.target_params = [p.to(device) for p in self.target_params]
        return self
