"""A frozen expert policy: observation normalization, an MLP, and its Gaussian head — no SB3.

The weights are the mean network and log-std of a trained Gaussian policy and the running
observation statistics it was trained with. Actions come out in the env's action units: the
policy's [-1, 1] output times the `action_scale` it was trained under, so experts trained with
different scales can be fused directly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu, "elu": torch.nn.functional.elu}


@dataclass(frozen=True)
class GaussianAction:
    """A diagonal Gaussian over env actions (mean and std have the action's shape)."""

    mean: np.ndarray
    std: np.ndarray


class ExpertPolicy:
    """Batched inference for one expert.

    `obs_parts` names the observation parts it consumes, in order (e.g. `proprio`, `goal_rel`);
    `act` accepts a flat env observation with that env's `obs_layout`, or a dict of parts.
    """

    def __init__(
        self,
        name: str,
        obs_parts: Sequence[str],
        part_sizes: Mapping[str, int],
        layers: Sequence[tuple[torch.Tensor, torch.Tensor]],
        log_std: torch.Tensor,
        obs_mean: torch.Tensor,
        obs_var: torch.Tensor,
        *,
        obs_clip: float = 10.0,
        action_scale: float = 1.0,
        activation: str = "tanh",
        meta: Mapping | None = None,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r} is not one of {sorted(ACTIVATIONS)}")
        self.name = name
        self.obs_parts = tuple(obs_parts)
        self.part_sizes = {part: int(part_sizes[part]) for part in self.obs_parts}
        self.obs_dim = sum(self.part_sizes.values())
        if obs_mean.shape != (self.obs_dim,) or obs_var.shape != (self.obs_dim,):
            raise ValueError(
                f"expert {name!r}: normalization statistics have shape {tuple(obs_mean.shape)}, "
                f"but its parts {self.part_sizes} add up to {self.obs_dim}"
            )
        self.layers = [(w.float(), b.float()) for w, b in layers]
        if self.layers[0][0].shape[1] != self.obs_dim:
            raise ValueError(
                f"expert {name!r}: first layer expects {self.layers[0][0].shape[1]}"
                f" inputs, not {self.obs_dim}"
            )
        self.action_dim = self.layers[-1][0].shape[0]
        self.log_std = log_std.float()
        self.obs_mean = obs_mean.float()
        self.obs_var = obs_var.float()
        self.obs_scale = torch.rsqrt(self.obs_var + 1e-8)
        self.obs_clip = float(obs_clip)
        self.action_scale = float(action_scale)
        self.activation = activation
        self.meta = dict(meta or {})

    def __repr__(self) -> str:
        hidden = [w.shape[0] for w, _ in self.layers[:-1]]
        return (
            f"ExpertPolicy({self.name!r}, parts={self.obs_parts}, hidden={hidden}, "
            f"action_dim={self.action_dim}, action_scale={self.action_scale})"
        )

    def features(
        self,
        obs: np.ndarray | Mapping[str, np.ndarray],
        layout: Mapping[str, slice] | None = None,
    ) -> tuple[np.ndarray, bool]:
        """The expert's input (batch, obs_dim) gathered from `obs`, and whether it was batched."""
        if isinstance(obs, Mapping):
            missing = [part for part in self.obs_parts if part not in obs]
            if missing:
                raise KeyError(
                    f"expert {self.name!r} needs observation parts {missing}; got {sorted(obs)}"
                )
            parts = [np.asarray(obs[part], dtype=np.float32) for part in self.obs_parts]
        else:
            if layout is None:
                raise ValueError(
                    f"expert {self.name!r}: a flat observation needs the env's "
                    "obs_layout (pass layout=env.unwrapped.obs_layout)"
                )
            flat = np.asarray(obs, dtype=np.float32)
            missing = [part for part in self.obs_parts if part not in layout]
            if missing:
                raise KeyError(
                    f"expert {self.name!r} needs observation parts {missing}, which "
                    f"this layout lacks (it has {sorted(layout)})"
                )
            parts = [flat[..., layout[part]] for part in self.obs_parts]
        batched = parts[0].ndim == 2
        for part, value in zip(self.obs_parts, parts, strict=True):
            size = self.part_sizes[part]
            if value.shape[-1] != size or value.ndim not in (1, 2) or (value.ndim == 2) != batched:
                raise ValueError(
                    f"expert {self.name!r}: part {part!r} has shape {value.shape}; "
                    f"expected ({size},) or (batch, {size})"
                )
        x = np.concatenate(parts, axis=-1)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"expert {self.name!r}: observation holds NaN or inf")
        return (x if batched else x[None]), batched

    @torch.no_grad()
    def _mean(self, x: np.ndarray) -> torch.Tensor:
        h = torch.from_numpy(x)
        h = ((h - self.obs_mean) * self.obs_scale).clamp_(-self.obs_clip, self.obs_clip)
        act = ACTIVATIONS[self.activation]
        for w, b in self.layers[:-1]:
            h = act(torch.addmm(b, h, w.T))
        w, b = self.layers[-1]
        return torch.addmm(b, h, w.T)

    def act(
        self,
        obs: np.ndarray | Mapping[str, np.ndarray],
        layout: Mapping[str, slice] | None = None,
    ) -> np.ndarray:
        """The deterministic (mean) action in env units, (action_dim,) or (batch, action_dim)."""
        x, batched = self.features(obs, layout)
        action = self.action_scale * self._mean(x).clamp_(-1.0, 1.0).numpy()
        return action if batched else action[0]

    def distribution(
        self,
        obs: np.ndarray | Mapping[str, np.ndarray],
        layout: Mapping[str, slice] | None = None,
    ) -> GaussianAction:
        """The policy's Gaussian in env units (mean clipped as in `act`), for fusion."""
        x, batched = self.features(obs, layout)
        mean = self.action_scale * self._mean(x).clamp_(-1.0, 1.0).numpy()
        std = np.broadcast_to(self.action_scale * self.log_std.exp().numpy(), mean.shape).copy()
        return GaussianAction(mean, std) if batched else GaussianAction(mean[0], std[0])

    def tensors(self) -> dict[str, torch.Tensor]:
        """The weights as a flat dict, the inverse of `from_tensors`."""
        out = {"obs_mean": self.obs_mean, "obs_var": self.obs_var, "log_std": self.log_std}
        for i, (w, b) in enumerate(self.layers):
            out[f"layer{i}.weight"], out[f"layer{i}.bias"] = w, b
        return out

    @classmethod
    def from_tensors(
        cls, name: str, tensors: Mapping[str, torch.Tensor], card: Mapping
    ) -> ExpertPolicy:
        count = sum(1 for key in tensors if key.startswith("layer") and key.endswith(".weight"))
        if count == 0:
            raise ValueError(f"expert {name!r}: the weights hold no layers")
        layers = [(tensors[f"layer{i}.weight"], tensors[f"layer{i}.bias"]) for i in range(count)]
        return cls(
            name,
            card["obs_parts"],
            card["part_sizes"],
            layers,
            tensors["log_std"],
            tensors["obs_mean"],
            tensors["obs_var"],
            obs_clip=card["obs_clip"],
            action_scale=card["action_scale"],
            activation=card["activation"],
            meta=card,
        )
