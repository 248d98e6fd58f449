"""What several test files share: a small TD-MPC2 for job and CLI tests, and hand-made plans
over the shipped library's experts."""

from __future__ import annotations

from hwm_agents.experts import library_cards
from hwm_agents.semantic import Plan, PlanStep

# A TD-MPC2 small enough for a job of a few hundred steps to take seconds on one thread; each
# test file adds its own batch size and seed phase.
SMALL_TDMPC2: dict[str, object] = {
    "model_size": "1M",
    "enc_dim": 32,
    "mlp_dim": 64,
    "latent_dim": 32,
    "num_samples": 32,
    "num_elites": 4,
    "num_pi_trajs": 2,
    "iterations": 2,
    "threads": 1,
}
EXPERT_NAMES = tuple(card.name for card in library_cards())


def set_args(settings: dict[str, object]) -> list[str]:
    """`settings` as the CLI's `--set key=value` pairs (tuples written as YAML lists)."""
    return [
        arg
        for key, value in settings.items()
        for arg in ("--set", f"{key}={list(value) if isinstance(value, tuple) else value}")
    ]


def one_hot(name: str) -> dict[str, float]:
    """All the weight on the expert `name`."""
    return {n: float(n == name) for n in EXPERT_NAMES}


def door_plan(first: str = "walk") -> Plan:
    """The door's three steps (walk to the handle, press it, walk through); `first` swaps the
    first step's expert, for the replanning tests."""
    steps = (
        PlanStep(one_hot(first), "near_handle", {}, "walk to the door"),
        PlanStep(one_hot("reach"), "handle_turned", {"goal_rel": "door_handle"}, "press it"),
        PlanStep(one_hot("walk"), "passed_door", {}, "walk through"),
    )
    return Plan(
        "walk to the door, press it, walk through",
        one_hot("walk"),
        steps,
        "test",
        {"note": "hand-made"},
    )
