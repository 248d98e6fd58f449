"""DreamerV3 (V1, `84ecf19 nets.py`) networks: the RSSM, the world model's heads, actor, critic.

Every hidden layer is Linear (no bias) → LayerNorm (eps 1e-3) → SiLU; weights are V1's "normal,
fan avg" (a truncated normal of std √(1/fan_avg)); the reward and critic output layers start at
zero, so both predict exactly 0 at first (the symlog bins are symmetric).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from hwm_agents.common.math import symlog
from hwm_agents.dreamer.config import DreamerConfig


def init_linear(layer: nn.Linear, scale: float = 1.0) -> nn.Linear:
    """V1's initialiser: truncated normal in ±2σ, σ = √(scale / fan_avg) / 0.8796 (so that the
    truncated distribution keeps variance scale/fan_avg); scale 0 gives zeros."""
    if scale == 0.0:
        nn.init.zeros_(layer.weight)
    else:
        fan_avg = 0.5 * (layer.in_features + layer.out_features)
        std = math.sqrt(scale / fan_avg) / 0.87962566103423978
        nn.init.trunc_normal_(layer.weight, std=std, a=-2 * std, b=2 * std)
    if layer.bias is not None:
        nn.init.zeros_(layer.bias)
    return layer


class DenseLN(nn.Sequential):
    """Linear (no bias: LayerNorm has one) → LayerNorm(eps 1e-3) → SiLU."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__(
            init_linear(nn.Linear(in_dim, out_dim, bias=False)),
            nn.LayerNorm(out_dim, eps=1e-3),
            nn.SiLU(),
        )


def mlp(in_dim: int, units: int, layers: int) -> nn.Sequential:
    return nn.Sequential(*[DenseLN(in_dim if i == 0 else units, units) for i in range(layers)])


class Head(nn.Module):
    """`layers` DenseLN layers, then a plain Linear to `out_dim` initialised at `outscale`."""

    def __init__(
        self, in_dim: int, out_dim: int, units: int, layers: int, outscale: float = 1.0
    ) -> None:
        super().__init__()
        self.body = mlp(in_dim, units, layers)
        self.out = init_linear(nn.Linear(units if layers else in_dim, out_dim), outscale)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.body(x))


class RSSM(nn.Module):
    """Recurrent state-space model: deterministic GRU state h, `stoch` categorical latents z.

    h' = GRU(h, img_in([z, a])); prior p(z | h) from `img_out`; posterior q(z | h, embed) from
    `obs_out`. Logits are returned as log-probabilities after the 1% uniform mixture, shaped
    (..., classes, stoch); z is a flattened one-hot sample with straight-through gradients.
    """

    def __init__(
        self,
        deter: int,
        units: int,
        stoch: int,
        classes: int,
        action_dim: int,
        embed_dim: int,
        unimix: float,
    ) -> None:
        super().__init__()
        self.deter, self.stoch, self.classes, self.unimix = deter, stoch, classes, unimix
        self.latent_dim = stoch * classes
        self.img_in = DenseLN(self.latent_dim + action_dim, units)
        self.gru = init_linear(nn.Linear(units + deter, 3 * deter, bias=False))
        self.gru_norm = nn.LayerNorm(3 * deter, eps=1e-3)
        self.img_out = DenseLN(deter, units)
        self.img_logits = init_linear(nn.Linear(units, self.latent_dim))
        self.obs_out = DenseLN(deter + embed_dim, units)
        self.obs_logits = init_linear(nn.Linear(units, self.latent_dim))
        self.initial = nn.Parameter(torch.zeros(deter))  # learned: h_0 = tanh(W)

    def _mix(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw logits (..., classes·stoch) → log of 0.99·softmax + 0.01/classes, shaped
        (..., classes, stoch): classes-major, so that the softmax and the sampling reduce over a
        strided axis with the latents contiguous (over 10x faster on a CPU than the other way)."""
        raw = raw.float().unflatten(-1, (self.classes, self.stoch))
        if not self.unimix:
            return F.log_softmax(raw, -2)
        probs = (1 - self.unimix) * F.softmax(raw, -2) + self.unimix / self.classes
        return probs.log()

    def sample(self, logits: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Flattened one-hot sample (or the mode) with straight-through gradient
        onehot + p − sg(p); the sample inverts each latent's CDF at a uniform draw."""
        probs = logits.exp()
        if deterministic:
            index = probs.argmax(-2, keepdim=True)
        else:
            u = torch.rand_like(probs[..., :1, :])
            index = (probs.detach().cumsum(-2) < u).sum(-2, keepdim=True)
            index = index.clamp_(max=self.classes - 1)
        onehot = torch.zeros_like(probs).scatter_(-2, index, 1.0)
        return (onehot + probs - probs.detach()).flatten(-2)

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(h, z) before the first step: h = tanh(W), z the mode of the prior at h (as V1)."""
        h = torch.tanh(self.initial).expand(batch, -1)
        return h, self.sample(self.prior(h), deterministic=True)

    def img_step(self, h: torch.Tensor, z: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The next deterministic state; actions beyond |a| = 1 are scaled back (V1 action_clip)."""
        action = action * (1.0 / action.detach().abs().clamp(min=1.0))
        x = self.img_in(torch.cat([z.to(action.dtype), action], -1))
        gates = self.gru_norm(self.gru(torch.cat([x, h.to(x.dtype)], -1)))
        reset, cand, update = gates.float().chunk(3, -1)
        cand = torch.tanh(torch.sigmoid(reset) * cand)
        update = torch.sigmoid(update - 1.0)  # bias −1: the state is kept by default
        return update * cand + (1 - update) * h.float()

    def prior(self, h: torch.Tensor) -> torch.Tensor:
        return self._mix(self.img_logits(self.img_out(h)))

    def posterior(self, h: torch.Tensor, embed: torch.Tensor) -> torch.Tensor:
        return self._mix(self.obs_logits(self.obs_out(torch.cat([h.to(embed.dtype), embed], -1))))

    def observe(
        self, embed: torch.Tensor, prev_action: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Filter a sequence from the initial state: embed (T, B, E), prev_action (T, B, A)
        → h (T, B, D), z (T, B, S·C), posterior and prior log-probs (T, B, C, S).

        Only the GRU and the posterior run step by step; the prior runs once over all h.
        """
        h, z = self.initial_state(embed.shape[1])
        hs, zs, posts = [], [], []
        for t in range(embed.shape[0]):
            h = self.img_step(h, z, prev_action[t])
            post = self.posterior(h, embed[t])
            z = self.sample(post, deterministic)
            hs.append(h)
            zs.append(z)
            posts.append(post)
        hs_all = torch.stack(hs)
        return hs_all, torch.stack(zs), torch.stack(posts), self.prior(hs_all)


class WorldModel(nn.Module):
    """Encoder (symlog inputs), RSSM, and the decoder, reward and continue heads on [h, z]."""

    def __init__(self, cfg: DreamerConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__()
        units, layers = cfg.units, cfg.layers
        self.encoder = mlp(obs_dim, units, layers)
        self.rssm = RSSM(cfg.deter, units, cfg.stoch, cfg.classes, action_dim, units, cfg.unimix)
        self.feat_dim = cfg.deter + cfg.stoch * cfg.classes
        self.decoder = Head(self.feat_dim, obs_dim, units, layers)
        self.reward = Head(self.feat_dim, cfg.num_bins, units, layers, outscale=0.0)
        self.cont = Head(self.feat_dim, 1, units, layers)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.encoder(symlog(obs))


def feature(h: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """What every head reads: concat(h, flatten(z))."""
    return torch.cat([h.float(), z.float()], -1)


class Actor(nn.Module):
    """Bounded Normal policy: mean tanh(x), std (max − min)·σ(x + 2) + min (no tanh squash)."""

    def __init__(
        self,
        feat_dim: int,
        action_dim: int,
        units: int,
        layers: int,
        min_std: float,
        max_std: float,
    ) -> None:
        super().__init__()
        self.net = Head(feat_dim, 2 * action_dim, units, layers)
        self.min_std, self.max_std = min_std, max_std

    def forward(self, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std), each (..., A), in float32."""
        mean, std = self.net(feat).float().chunk(2, -1)
        std = (self.max_std - self.min_std) * torch.sigmoid(std + 2.0) + self.min_std
        return torch.tanh(mean), std


def normal_entropy(std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Normal, summed over the last axis."""
    return (0.5 + 0.5 * math.log(2 * math.pi) + std.log()).sum(-1)
