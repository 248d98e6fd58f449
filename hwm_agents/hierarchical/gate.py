"""The state-aware gate p(i|s) = softmax(φ(s)ᵀψ_i) and how it is trained.

The gate corrects the plan's weights w by state: w̃ = α·w + (1−α)·p (`fusion.fuse_weights`).
Nothing labels which expert is right in which state, so the gate learns from the critic the
physical layer already trains:

    L(φ, ψ) = −mean_b Q(x_b, a_ref(x_b)) / S  +  c · mean_b KL(p(·|x_b) ‖ prior),
    a_ref(x) = Σ_i [α w_i + (1−α) p(i|x)] a_i(x),

minimized over the gate's parameters only. Q (`q_fn`) is used as given and is not trained here
(its parameters get no gradient; the expert actions a_i, w and x are constants), so the one path
from the loss to the gate runs through the differentiable fusion: ∂a_ref/∂p_i = (1−α) a_i, and
the gate moves weight toward experts whose action points up the critic's action gradient
∇_a Q. Why this signal: it optimizes exactly what the gate's output is used for, the fused
reference action, and it rewards mixtures when a blend beats every single expert — a classifier
on "the best single expert" would not. S is TD-MPC2's running scale of Q (a running average
of the batch's P95 − P5, at least 1), so c means the same whatever the reward scale. The
paper's prior is uniform, and KL(p ‖ uniform) = log N − H(p): the term is the paper's entropy
bonus (same gradient; the loss is c·log N higher), which keeps p soft while the critic is still
inaccurate early in training; without it the gate can lock onto an expert on the critic's
first noisy differences. With α = 1 the Q term has no gradient (the gate is switched off).
An agent that acts with the precision-weighted fusion passes the experts' stds and trains the
gate through that fusion instead, so the gate optimizes the a_ref it is used for.

With `prior="plan"` (not the paper's) the gate corrects the plan's weights instead of
starting beside them: p(i|s) ∝ w_i · exp(φ(s)ᵀψ_i). An untrained gate then gives p ≈ w, so
w̃ ≈ w and a_ref starts as the plan alone; with the paper's p ≈ 1/N, (1−α) = 30% of w̃ is
spread over every expert, the irrelevant ones included (on HWM-Door, six experts: a_ref
alone scores 277.8 against the plan's 753.1). The Q term trains it the same way, and the
regularizer becomes KL(p ‖ w): the gate pays c·log(p_i / w_i) per unit of weight it moves onto
expert i, so an expert the plan ruled out (w_i ≈ 1e-6 at τ = 0.05) costs about 14c per unit, and
reweighting among the plan's own experts costs little. An entropy bonus would pull p toward
uniform instead, away from the plan; with c = 1e-3 nothing held it: on HWM-Door the gate moved
p onto the run expert (w = 1e-6, p = 1) within the 5000 pretraining updates, and the agent
that had scored 844 at step 0 scored 14.0 at 5k (`zoo/results/reference/door/superseded/`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from hwm_agents.common.math import RunningScale
from hwm_agents.hierarchical.fusion import (
    ALPHA,
    check_alpha,
    check_distribution_rows,
    fuse_weights,
    precision_fusion,
    reference_action,
)
from hwm_agents.tdmpc2.world_model import Mish, NormedLinear

ENTROPY_COEF = 1e-3
"""Default c: weight of the gate's KL to its prior (the entropy bonus, with the paper's uniform
prior) against Q/S (TD-MPC2's policy uses 1e-4 on log π)."""

QFunction = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(x (B, D), a (B, A)) → Q (B,); e.g. TD-MPC2's two_hot.decode(q_logits(z, a)) ensemble mean."""

PRIORS = ("uniform", "plan")
"""What an untrained gate's p starts at: uniform (the paper's softmax(φᵀψ)) or the plan's w."""
W_FLOOR = 1e-8  # log w of a weight that underflowed to 0 (τ = 0.05 gives 1e-6 to irrelevant ones)

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "mish": Mish,
    "elu": nn.ELU,
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
}


def _positive_int(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{what} must be a positive int, got {value!r}")
    return int(value)


class StateGate(nn.Module):
    """p(i|s) = softmax(φ(s)ᵀψ_i): an MLP φ over the state (or a TD-MPC2 latent) and a learned
    embedding ψ_i per expert.

    input_dim: size of x (obs dim, or latent_dim when gating on z).
    n_experts: N, in the caller's expert order (the library cards' order).
    hidden: φ's hidden widths; each layer is Linear → LayerNorm → activation, as in TD-MPC2.
    embed_dim: size of φ(s) and of each ψ_i.
    activation: one of `ACTIVATIONS`.
    psi_init_std: ψ starts small so p starts close to uniform (or to w, with the plan prior),
        and w̃ close to α·w + (1−α)/N (or to w).
    prior: "uniform" (the paper's) or "plan": p(i|s) ∝ w_i·exp(φ(s)ᵀψ_i), so the plan's
        weights w must be passed with every state.
    """

    def __init__(
        self,
        input_dim: int,
        n_experts: int,
        hidden: Sequence[int] = (256, 256),
        embed_dim: int = 64,
        activation: str = "mish",
        psi_init_std: float = 0.01,
        prior: Literal["uniform", "plan"] = "uniform",
    ) -> None:
        super().__init__()
        self.input_dim = _positive_int(input_dim, "input_dim")
        self.n_experts = _positive_int(n_experts, "n_experts")
        self.embed_dim = _positive_int(embed_dim, "embed_dim")
        if isinstance(hidden, (str, bytes)) or not isinstance(hidden, Sequence):
            raise TypeError(f"hidden must be a sequence of widths, got {hidden!r}")
        self.hidden = tuple(_positive_int(h, "each hidden width") for h in hidden)
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r} is not one of {sorted(ACTIVATIONS)}")
        if not (
            isinstance(psi_init_std, (int, float))
            and math.isfinite(psi_init_std)
            and psi_init_std >= 0
        ):
            raise ValueError(f"psi_init_std must be finite and >= 0, got {psi_init_std!r}")
        if prior not in PRIORS:
            raise ValueError(f"prior {prior!r} is not one of {PRIORS}")
        self.activation, self.prior = activation, prior
        dims = [self.input_dim, *self.hidden]
        layers: list[nn.Module] = [
            NormedLinear(dims[i], dims[i + 1], ACTIVATIONS[activation]())
            for i in range(len(self.hidden))
        ]
        layers.append(nn.Linear(dims[-1], self.embed_dim))
        self.phi = nn.Sequential(*layers)
        self.psi = nn.Parameter(torch.randn(self.n_experts, self.embed_dim) * psi_init_std)

    def extra_repr(self) -> str:
        return (
            f"input_dim={self.input_dim}, n_experts={self.n_experts}, hidden={self.hidden}, "
            f"embed_dim={self.embed_dim}, activation={self.activation!r}, prior={self.prior!r}"
        )

    def logits(self, x: torch.Tensor, w: torch.Tensor | None = None) -> torch.Tensor:
        """φ(x)ᵀψ_i (+ log w_i with the plan prior) for x (B, input_dim) or (input_dim,) →
        (B, N) or (N,); w: the plan's weights, (N,) or one row per state."""
        if not isinstance(x, torch.Tensor) or not x.is_floating_point():
            raise TypeError(
                f"gate input must be a float tensor, got {type(x).__name__}"
                + (f" of {x.dtype}" if isinstance(x, torch.Tensor) else "")
            )
        if x.ndim not in (1, 2) or x.shape[-1] != self.input_dim:
            raise ValueError(
                f"gate input must be ({self.input_dim},) or (batch, "
                f"{self.input_dim}), got {tuple(x.shape)}"
            )
        logits = self.phi(x) @ self.psi.T
        return logits + self.prior_logits(w, logits)

    def prior_logits(self, w: torch.Tensor | None, logits: torch.Tensor) -> torch.Tensor:
        """log of the prior up to a constant, shaped to broadcast against `logits`: 0 (uniform)
        or log w_i (plan; w (N,) or one row per state, floored at W_FLOOR)."""
        if self.prior == "uniform":
            return logits.new_zeros(logits.shape[-1:])
        if not isinstance(w, torch.Tensor) or w.shape not in (logits.shape, logits.shape[-1:]):
            got = tuple(w.shape) if isinstance(w, torch.Tensor) else type(w).__name__
            raise ValueError(
                f"a gate with the plan prior needs the plan's weights w shaped "
                f"({self.n_experts},) or {tuple(logits.shape)}, got {got}"
            )
        return w.to(logits.dtype).clamp_min(W_FLOOR).log()

    def forward(self, x: torch.Tensor, w: torch.Tensor | None = None) -> torch.Tensor:
        """p(i|x): (B, N) rows on the simplex (or (N,) for one state); w: see `logits`."""
        return F.softmax(self.logits(x, w), dim=-1)


def entropy(logits: torch.Tensor) -> torch.Tensor:
    """H(softmax(logits)) = −Σ p log p over the last dim, from logits so it is exact near 0."""
    log_p = F.log_softmax(logits, dim=-1)
    return -(log_p.exp() * log_p).sum(-1)


def relative_entropy(logits: torch.Tensor, prior_logits: torch.Tensor) -> torch.Tensor:
    """KL(softmax(logits) ‖ softmax(prior_logits)) over the last dim, from logits (exact near
    0); prior_logits broadcast against logits."""
    log_p = F.log_softmax(logits, dim=-1)
    log_prior = F.log_softmax(prior_logits.expand_as(logits), dim=-1)
    return (log_p.exp() * (log_p - log_prior)).sum(-1)


def check_entropy_coef(entropy_coef: float) -> float:
    if isinstance(entropy_coef, bool) or not (
        isinstance(entropy_coef, (int, float)) and math.isfinite(entropy_coef) and entropy_coef >= 0
    ):
        raise ValueError(f"entropy_coef must be a finite number >= 0, got {entropy_coef!r}")
    return float(entropy_coef)


def _gate_terms(
    gate: StateGate,
    x: torch.Tensor,
    w: torch.Tensor,
    expert_actions: torch.Tensor,
    q_fn: QFunction,
    alpha: float,
    expert_stds: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Q(x, a_ref) (B,), H(p) (B,), KL(p ‖ prior) (B,) and p (B, N), differentiable in the
    gate only."""
    if not isinstance(gate, StateGate):
        raise TypeError(f"gate must be a StateGate, got {type(gate).__name__}")
    tensors = {"x": x, "w": w, "expert_actions": expert_actions}
    if expert_stds is not None:
        tensors["expert_stds"] = expert_stds
    for what, value in tensors.items():
        if not isinstance(value, torch.Tensor):
            raise TypeError(f"{what} must be a torch.Tensor, got {type(value).__name__}")
    x, w, a = x.detach(), w.detach(), expert_actions.detach()
    if x.ndim != 2:
        raise ValueError(f"x must be a batch (B, {gate.input_dim}), got {tuple(x.shape)}")
    batch = x.shape[0]
    if a.ndim != 3 or a.shape[:2] != (batch, gate.n_experts):
        raise ValueError(
            f"expert_actions must be (B={batch}, N={gate.n_experts}, A), got {tuple(a.shape)}"
        )
    if w.shape not in ((gate.n_experts,), (batch, gate.n_experts)):
        raise ValueError(f"w must be (N={gate.n_experts},) or (B={batch}, N), got {tuple(w.shape)}")
    check_distribution_rows(w, "w")
    if expert_stds is not None and (
        expert_stds.shape != a.shape or not bool((expert_stds > 0).all())
    ):
        raise ValueError(
            f"expert_stds must be > 0 and shaped like expert_actions "
            f"{tuple(a.shape)}, got {tuple(expert_stds.shape)}"
        )
    logits = gate.logits(x, w)
    p = F.softmax(logits, dim=-1)
    w_tilde = fuse_weights(w, p, alpha, check=False)
    if expert_stds is None:
        a_ref = reference_action(w_tilde, a, check=False)
    else:
        a_ref, _ = precision_fusion(w_tilde, a, expert_stds.detach(), check=False)
    q = q_fn(x, a_ref)
    if not isinstance(q, torch.Tensor) or q.shape != (batch,):
        shape = tuple(q.shape) if isinstance(q, torch.Tensor) else type(q).__name__
        raise ValueError(
            f"q_fn must return Q values of shape (B,) = ({batch},), got {shape} "
            "(squeeze a trailing ensemble or value dim)"
        )
    kl = relative_entropy(logits, gate.prior_logits(w, logits))
    return q, entropy(logits), kl, p


def _compose(
    q: torch.Tensor,
    h: torch.Tensor,
    kl: torch.Tensor,
    p: torch.Tensor,
    entropy_coef: float,
    q_scale: float | torch.Tensor,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    loss = -(q / q_scale).mean() + entropy_coef * kl.mean()
    terms = {
        "q": q.detach().mean(),
        "entropy": h.detach().mean(),
        "kl_prior": kl.detach().mean(),
        "p_max": p.detach().max(-1).values.mean(),
    }
    return loss, terms


def gate_loss(
    gate: StateGate,
    x: torch.Tensor,
    w: torch.Tensor,
    expert_actions: torch.Tensor,
    q_fn: QFunction,
    alpha: float = ALPHA,
    entropy_coef: float = ENTROPY_COEF,
    *,
    q_scale: float | torch.Tensor = 1.0,
    expert_stds: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """L = −mean Q(x, a_ref)/q_scale + entropy_coef · mean KL(p ‖ prior): with the uniform
    prior the paper's entropy bonus (−entropy_coef · H(p), plus a constant); see the module
    docstring.

    x (B, D): the gate's input, also what q_fn is evaluated at. w (N,) or (B, N): the plan's
    weights (per transition when the plan step changed along the batch). expert_actions
    (B, N, A): each expert's action at x, in the action units q_fn expects. q_fn(x, a) → (B,).
    expert_stds (B, N, A), when given: the experts' Gaussian stds, and a_ref is then their
    precision-weighted fusion (`fusion.precision_fusion`) instead of the linear one.

    x, w and the expert actions are detached: the loss trains the gate and nothing upstream of
    it. q_fn's parameters are part of the graph, so call `loss.backward(inputs=list(
    gate.parameters()))` (as `GateTrainer` does) to leave the critic's gradients untouched.
    Returns the loss and detached terms (mean q, entropy, kl_prior, p_max) for logging.
    """
    alpha, entropy_coef = check_alpha(alpha), check_entropy_coef(entropy_coef)
    q, h, kl, p = _gate_terms(gate, x, w, expert_actions, q_fn, alpha, expert_stds)
    return _compose(q, h, kl, p, entropy_coef, q_scale)


class GateTrainer:
    """Adam on the gate's parameters with the loss above, gradient clipping and the Q scale.

    The optimizer holds only the gate's parameters and backward() only reaches them, so a
    critic passed as q_fn is neither stepped nor left with stale .grad. `state_dict()` holds the
    optimizer and the Q scale (the gate's weights are `gate.state_dict()`), for checkpoints;
    `hwm_agents.common.checkpoint.optimizer_state` flattens `trainer.optimizer` for safetensors.
    Build it after moving the gate to its device; inputs (tensors or arrays) are moved there.

    lr: Adam's learning rate (paper: 1e-3). alpha: fusion coefficient (paper: 0.7).
    entropy_coef: c of the pull toward the prior, c·KL(p ‖ prior) (the paper's entropy bonus
        with the uniform prior). grad_clip: max gradient norm (None: no clipping).
    scale_tau: rate of the running Q scale S (TD-MPC2's 0.01); None keeps S = 1.
    """

    def __init__(
        self,
        gate: StateGate,
        lr: float = 1e-3,
        alpha: float = ALPHA,
        entropy_coef: float = ENTROPY_COEF,
        grad_clip: float | None = 10.0,
        scale_tau: float | None = 0.01,
    ) -> None:
        if not isinstance(gate, StateGate):
            raise TypeError(f"gate must be a StateGate, got {type(gate).__name__}")
        for what, value in [("lr", lr), ("grad_clip", grad_clip), ("scale_tau", scale_tau)]:
            if value is not None and not (
                isinstance(value, (int, float)) and math.isfinite(value) and value > 0
            ):
                raise ValueError(f"{what} must be a finite number > 0, got {value!r}")
        if scale_tau is not None and scale_tau > 1:
            raise ValueError(f"scale_tau is a rate in (0, 1], got {scale_tau}")
        self.gate = gate
        self.alpha = check_alpha(alpha)
        self.entropy_coef = check_entropy_coef(entropy_coef)
        self.grad_clip = None if grad_clip is None else float(grad_clip)
        device = gate.psi.device
        self.scale = RunningScale(scale_tau, device) if scale_tau is not None else None
        self.optimizer = torch.optim.Adam(gate.parameters(), lr=float(lr))

    def _tensor(self, x: torch.Tensor | np.ndarray) -> torch.Tensor:
        device, dtype = self.gate.psi.device, self.gate.psi.dtype
        if isinstance(x, np.ndarray):
            return torch.as_tensor(np.array(x), device=device, dtype=dtype)
        return x.to(device=device, dtype=dtype)

    def step(
        self,
        x: torch.Tensor | np.ndarray,
        w: torch.Tensor | np.ndarray,
        expert_actions: torch.Tensor | np.ndarray,
        q_fn: QFunction,
        expert_stds: torch.Tensor | np.ndarray | None = None,
    ) -> dict[str, float]:
        """One Adam step on a batch (precision fusion with `expert_stds`, as `gate_loss`);
        returns loss, q, entropy, kl_prior, p_max, grad_norm, q_scale."""
        if self.scale is not None and self.scale.value.device != self.gate.psi.device:
            raise RuntimeError(
                f"the gate is on {self.gate.psi.device} but its trainer was built "
                f"on {self.scale.value.device}; move the gate first, then build "
                "the GateTrainer"
            )
        x, w, a = self._tensor(x), self._tensor(w), self._tensor(expert_actions)
        stds = None if expert_stds is None else self._tensor(expert_stds)
        with torch.enable_grad():  # a step inside an acting loop's no_grad() still trains
            q, h, kl, p = _gate_terms(self.gate, x, w, a, q_fn, self.alpha, stds)
            scale: float | torch.Tensor = 1.0
            if self.scale is not None:
                self.scale.update(q)  # (detached) batch spread, then divide by it: TD-MPC2's π
                scale = self.scale.value
            loss, terms = _compose(q, h, kl, p, self.entropy_coef, scale)
            self.optimizer.zero_grad(set_to_none=True)
            params = [param for param in self.gate.parameters() if param.requires_grad]
            loss.backward(inputs=params)
        max_norm = self.grad_clip if self.grad_clip is not None else float("inf")
        grad_norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
        self.optimizer.step()
        return {
            "loss": loss.item(),
            "grad_norm": float(grad_norm),
            "q_scale": float(scale),
            **{k: v.item() for k, v in terms.items()},
        }

    def state_dict(self) -> dict[str, Any]:
        scale = None if self.scale is None else float(self.scale.value)
        return {"optimizer": self.optimizer.state_dict(), "q_scale": scale}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        keys = sorted(state) if isinstance(state, Mapping) else type(state).__name__
        if keys != ["optimizer", "q_scale"]:
            raise ValueError(
                f"a GateTrainer state needs exactly the keys 'optimizer' and 'q_scale', got {keys}"
            )
        if (state["q_scale"] is None) != (self.scale is None):
            raise ValueError(
                "the state's Q scale does not match this trainer's scale_tau "
                "(one of them has scale_tau=None)"
            )
        self.optimizer.load_state_dict(state["optimizer"])
        if self.scale is not None:
            self.scale.value.fill_(float(state["q_scale"]))
