"""The MetaWorld skill-transfer layer: fusion, the state-aware gate, and the plan runner."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

import hwm_envs  # noqa: F401
from hwm_agents.experts import library_cards, load_expert
from hwm_agents.hierarchical import (
    GateTrainer,
    PlanRunner,
    StateGate,
    fuse_actions,
    fuse_weights,
    gate_loss,
    precision_fusion,
    reference_action,
)
from hwm_agents.hierarchical.gate import entropy, relative_entropy
from hwm_agents.hierarchical.guide import expert_sources
from hwm_agents.hierarchical.plan_runner import resume_index
from hwm_agents.semantic import EmbeddingPlanner, Plan, PlanError, PlanStep
from hwm_agents.semantic.vocabulary import task_names

from helpers import door_plan, one_hot

CARDS = library_cards()
DOOR_TARGETS, DOOR_PREDICATES = task_names("door")
DOOR_PARTS = {"door_handle": "handle_rel"}


# --- fusion ------------------------------------------------------------------------------------


def test_fused_weights_are_distributions_and_alpha_one_ignores_the_gate() -> None:
    g = torch.Generator().manual_seed(0)
    w = torch.softmax(torch.randn(4, generator=g), -1)
    p = torch.softmax(torch.randn(8, 4, generator=g), -1).requires_grad_()
    fused = fuse_weights(w, p, 0.7)
    assert fused.shape == (8, 4)
    torch.testing.assert_close(fused.sum(-1), torch.ones(8))
    torch.testing.assert_close(fused, 0.7 * w + 0.3 * p)
    assert torch.equal(fuse_weights(w, p, 0.0), p)
    exact = fuse_weights(w, p, 1.0)
    assert torch.equal(exact, w.expand(8, 4))  # exactly w, whatever p is
    assert not exact.requires_grad  # and no path back to the gate
    other = torch.softmax(torch.randn(8, 4, generator=g), -1)
    assert torch.equal(fuse_weights(w, other, 1.0), exact)


def test_fusion_rejects_bad_inputs() -> None:
    w, p = torch.full((3,), 1 / 3), torch.full((2, 3), 1 / 3)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fuse_weights(w, p, 1.5)
    with pytest.raises(TypeError, match="alpha"):
        fuse_weights(w, p, True)
    with pytest.raises(ValueError, match="same experts"):
        fuse_weights(w, torch.full((2, 4), 0.25))
    with pytest.raises(ValueError, match="sum to 1"):
        fuse_weights(torch.tensor([0.5, 0.5, 0.5]), p)
    with pytest.raises(ValueError, match="negative"):
        fuse_weights(torch.tensor([1.5, -0.5, 0.0]), p)
    with pytest.raises(ValueError, match="NaN"):
        fuse_weights(torch.tensor([math.nan, 0.5, 0.5]), p)
    with pytest.raises(ValueError, match="experts"):
        reference_action(w, torch.zeros(2, 4, 5))
    with pytest.raises(ValueError, match="stds"):
        precision_fusion(w, torch.zeros(3, 2), torch.zeros(3, 2))
    rows = torch.full((2, 3), 1 / 3)  # two weight rows against four batches: no broadcast
    with pytest.raises(ValueError, match="do not broadcast"):
        reference_action(rows, torch.zeros(4, 3, 5))
    with pytest.raises(ValueError, match="do not broadcast"):
        precision_fusion(rows, torch.zeros(4, 3, 5), torch.ones(4, 3, 5))
    actions = torch.zeros(3, 5)
    actions[1, 2] = math.nan
    with pytest.raises(ValueError, match="expert_actions holds NaN"):
        reference_action(w, actions)
    with pytest.raises(ValueError, match="means holds NaN"):
        precision_fusion(w, actions, torch.ones(3, 5))
    with pytest.raises(TypeError, match="float"):
        fuse_weights(torch.tensor([1, 0, 0]), p)


def test_reference_action_is_the_weighted_sum_of_expert_actions() -> None:
    w = torch.tensor([[0.2, 0.3, 0.5], [1.0, 0.0, 0.0]])
    actions = torch.tensor(
        [[[1.0, 0.0], [0.0, 1.0], [-1.0, 2.0]], [[0.5, 0.5], [9.0, 9.0], [9.0, 9.0]]]
    )
    expected = torch.tensor([[0.2 - 0.5, 0.3 + 1.0], [0.5, 0.5]])
    torch.testing.assert_close(reference_action(w, actions), expected)
    # One weight row mixes a whole batch; the numpy path agrees and returns float32.
    shared = reference_action(w[0], actions)
    torch.testing.assert_close(shared[0], expected[0])
    a_ref = fuse_actions(
        np.array([0.2, 0.3, 0.5]), np.array([0.2, 0.3, 0.5]), actions[0].numpy(), alpha=0.7
    )
    assert a_ref.dtype == np.float32
    np.testing.assert_allclose(a_ref, expected[0].numpy(), rtol=1e-6)


def test_precision_fusion_matches_the_hand_computation() -> None:
    w = torch.tensor([0.25, 0.75])
    means = torch.tensor([[0.0, 2.0], [1.0, -2.0]])  # (N=2, A=2)
    stds = torch.tensor([[1.0, 0.5], [0.5, 0.5]])
    mean, std = precision_fusion(w, means, stds)
    # dim 0: precision 0.25/1 + 0.75/0.25 = 3.25, mean (0.25·0 + 3·1)/3.25
    # dim 1: precision 0.25/0.25 + 0.75/0.25 = 4, mean (1·2 + 3·(−2))/4 = −1
    torch.testing.assert_close(mean, torch.tensor([3.0 / 3.25, -1.0]))
    torch.testing.assert_close(std, torch.tensor([3.25**-0.5, 0.5]))
    # Equal weights and equal stds: the plain mean, with that std.
    means = torch.randn(5, 3, 4)
    mean, std = precision_fusion(torch.full((3,), 1 / 3), means, torch.full((5, 3, 4), 0.3))
    torch.testing.assert_close(mean, means.mean(-2))
    torch.testing.assert_close(std, torch.full((5, 4), 0.3))


# --- the gate ----------------------------------------------------------------------------------

ACTIONS = torch.tensor([[0.8, -0.5, 0.2], [-0.6, 0.4, 0.9]])  # expert 1, expert 2 (A = 3)


def better_expert(x: torch.Tensor) -> torch.Tensor:
    """Expert 1 (index 0) is right where x[0] > 0, expert 2 elsewhere."""
    return (x[:, 0] <= 0).long()


def q_two_experts(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """Q(x, a) = −‖a − target(x)‖², target(x) the better expert's action."""
    return -(a - ACTIONS[better_expert(x)]).square().sum(-1)


def train_gate(entropy_coef: float, steps: int = 300, seed: int = 0) -> StateGate:
    torch.manual_seed(seed)
    gate = StateGate(2, 2, hidden=(32, 32), embed_dim=8)
    trainer = GateTrainer(gate, alpha=0.7, entropy_coef=entropy_coef)
    w = torch.tensor([0.5, 0.5])
    for _ in range(steps):
        x = torch.randn(128, 2)
        trainer.step(x, w, ACTIONS.expand(128, 2, 3), q_two_experts)
    return gate


def test_gate_shapes_and_validation() -> None:
    gate = StateGate(5, 4, hidden=(16,), embed_dim=6, activation="elu")
    p = gate(torch.randn(7, 5))
    assert p.shape == (7, 4)
    torch.testing.assert_close(p.sum(-1), torch.ones(7))
    assert gate(torch.randn(5)).shape == (4,)
    # ψ starts small, so an untrained gate is close to uniform.
    with torch.no_grad():
        assert float((StateGate(5, 4)(torch.randn(32, 5)) - 0.25).abs().max()) < 0.05
    with pytest.raises(ValueError, match=r"\(batch, 5\)"):
        gate(torch.randn(7, 6))
    with pytest.raises(ValueError, match="activation"):
        StateGate(5, 4, activation="gelu")
    with pytest.raises(ValueError, match="hidden width"):
        StateGate(5, 4, hidden=(0,))
    x, w, a = torch.randn(3, 5), torch.full((4,), 0.25), torch.randn(3, 4, 2)
    with pytest.raises(ValueError, match=r"shape \(B,\)"):
        gate_loss(gate, x, w, a, lambda x, a: a)
    with pytest.raises(ValueError, match="expert_actions"):
        gate_loss(gate, x, w, torch.randn(3, 2, 2), lambda x, a: a.sum(-1))
    with pytest.raises(ValueError, match="entropy_coef"):
        gate_loss(gate, x, w, a, lambda x, a: a.sum(-1), entropy_coef=-1.0)


def test_gate_receives_gradients_through_the_fusion_only() -> None:
    torch.manual_seed(0)
    gate = StateGate(2, 2, hidden=(16,), embed_dim=4)
    critic = nn.Linear(2 + 3, 1)
    before = [p.detach().clone() for p in critic.parameters()]

    def q_fn(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return critic(torch.cat([x, a], -1)).squeeze(-1)

    x = torch.randn(16, 2)
    loss, _ = gate_loss(
        gate,
        x,
        torch.tensor([0.5, 0.5]),
        ACTIONS.expand(16, 2, 3),
        q_fn,
        alpha=0.7,
        entropy_coef=0.0,
    )
    loss.backward(inputs=list(gate.parameters()))
    for name, param in gate.named_parameters():
        assert param.grad is not None and torch.isfinite(param.grad).all(), name
    assert float(gate.psi.grad.abs().sum()) > 0
    assert float(gate.phi[0][0].weight.grad.abs().sum()) > 0
    # The trainer steps the gate and leaves the critic alone: no update, no stale .grad.
    trainer = GateTrainer(gate)
    psi = gate.psi.detach().clone()
    info = trainer.step(x, torch.tensor([0.5, 0.5]), ACTIONS.expand(16, 2, 3), q_fn)
    assert set(info) >= {"loss", "q", "entropy", "p_max", "grad_norm", "q_scale"}
    assert not torch.equal(gate.psi, psi)
    for param, old in zip(critic.parameters(), before, strict=True):
        assert param.grad is None and torch.equal(param, old)
    # With α = 1 the Q term cannot reach the gate at all.
    gate.zero_grad()
    loss, _ = gate_loss(
        gate,
        x,
        torch.tensor([0.5, 0.5]),
        ACTIONS.expand(16, 2, 3),
        q_fn,
        alpha=1.0,
        entropy_coef=0.0,
    )
    loss.backward(inputs=list(gate.parameters()))
    assert all(p.grad is None or not p.grad.any() for p in gate.parameters())


def test_gate_trains_through_the_precision_fusion_when_given_stds() -> None:
    torch.manual_seed(0)
    gate = StateGate(2, 2, hidden=(16,), embed_dim=4)
    x, w = torch.randn(8, 2), torch.tensor([0.5, 0.5])
    actions = ACTIONS.expand(8, 2, 3)
    stds = torch.tensor([[0.1, 1.0, 0.5], [1.0, 0.1, 0.5]]).expand(8, 2, 3)
    seen: list[torch.Tensor] = []

    def q_fn(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        seen.append(a)
        return a.sum(-1)

    gate_loss(gate, x, w, actions, q_fn, expert_stds=stds)
    w_tilde = fuse_weights(w, gate(x), 0.7)
    torch.testing.assert_close(seen[-1], precision_fusion(w_tilde, actions, stds)[0])
    assert not torch.allclose(seen[-1], reference_action(w_tilde, actions))
    gate_loss(gate, x, w, actions, q_fn)  # without stds: the linear a_ref
    torch.testing.assert_close(seen[-1], reference_action(w_tilde, actions))
    with pytest.raises(ValueError, match="expert_stds"):
        gate_loss(gate, x, w, actions, q_fn, expert_stds=torch.zeros(8, 2, 3))
    info = GateTrainer(gate).step(x, w, actions, q_fn, expert_stds=stds)
    assert math.isfinite(info["loss"])


def test_gate_learns_the_better_expert_per_state() -> None:
    gate = train_gate(entropy_coef=1e-3)
    x = torch.randn(2000, 2, generator=torch.Generator().manual_seed(123))  # held-out states
    with torch.no_grad():
        p = gate(x)
    p_better = p.gather(1, better_expert(x)[:, None]).squeeze(1)
    assert float(p_better.mean()) > 0.9
    clear = x[:, 0].abs() > 0.25  # away from the boundary, where the better expert is clear
    assert float((p_better[clear] > 0.8).float().mean()) > 0.95
    # With a uniform plan and α = 0.7 the fused action moves toward the better expert.
    w = torch.tensor([0.5, 0.5])
    target = ACTIONS[better_expert(x)]
    uniform = reference_action(w, ACTIONS).expand_as(target)
    fused = reference_action(fuse_weights(w, p, 0.7), ACTIONS.expand(len(x), 2, 3))
    gap_uniform = (uniform - target).norm(dim=-1)
    gap_fused = (fused - target).norm(dim=-1)
    assert float((gap_fused[clear] < gap_uniform[clear]).float().mean()) > 0.95
    assert float(q_two_experts(x, fused).mean()) > float(q_two_experts(x, uniform).mean()) + 0.2


def test_a_gate_with_the_plan_prior_starts_at_w_and_still_learns_by_state() -> None:
    torch.manual_seed(0)
    w = torch.tensor([0.2, 0.7, 0.1, 1e-12])
    gate = StateGate(5, 4, prior="plan")
    with torch.no_grad():  # ψ starts small: p ≈ w, and a weight that underflowed stays ~0
        p = gate(torch.randn(32, 5), w)
    assert float((p - w).abs().max()) < 0.02 and float(p[:, 3].max()) < 1e-7
    torch.testing.assert_close(p.sum(-1), torch.ones(32))
    with pytest.raises(ValueError, match="plan prior needs the plan's weights"):
        gate(torch.randn(32, 5))
    with pytest.raises(ValueError, match="plan prior needs"):
        gate(torch.randn(32, 5), torch.ones(3) / 3)
    with pytest.raises(ValueError, match="prior"):
        StateGate(5, 4, prior="expert")
    # On the two-expert problem, from a plan that leans to expert 2, it learns the better one.
    gate = StateGate(2, 2, hidden=(32, 32), embed_dim=8, prior="plan")
    trainer = GateTrainer(gate, alpha=0.7, entropy_coef=1e-3)
    plan = torch.tensor([0.3, 0.7])
    for _ in range(300):
        trainer.step(torch.randn(128, 2), plan, ACTIONS.expand(128, 2, 3), q_two_experts)
    x = torch.randn(2000, 2, generator=torch.Generator().manual_seed(123))
    with torch.no_grad():
        p_better = gate(x, plan).gather(1, better_expert(x)[:, None]).squeeze(1)
    clear = x[:, 0].abs() > 0.25
    assert float((p_better[clear] > 0.8).float().mean()) > 0.9


def test_entropy_bonus_keeps_the_gate_soft() -> None:
    x = torch.randn(512, 2, generator=torch.Generator().manual_seed(7))
    entropies = []
    for coef in (0.0, 0.3, 3.0):
        with torch.no_grad():  # (the trainer's step still trains inside no_grad)
            p = train_gate(entropy_coef=coef, steps=150)(x)
        entropies.append(float(-(p * p.log()).sum(-1).mean()))
    assert entropies[0] < entropies[1] < entropies[2]
    assert entropies[2] > 0.95 * math.log(2)  # a strong bonus keeps it near uniform


def test_relative_entropy_is_kl_and_the_uniform_case_is_the_entropy_bonus() -> None:
    torch.manual_seed(0)
    logits, prior = torch.randn(6, 4), torch.randn(4)
    p, q = torch.softmax(logits, -1), torch.softmax(prior, -1)
    torch.testing.assert_close(relative_entropy(logits, prior), (p * (p / q).log()).sum(-1))
    torch.testing.assert_close(
        relative_entropy(logits, torch.zeros(4)), math.log(4) - entropy(logits)
    )
    # With the paper's uniform prior, c·KL(p ‖ u) has exactly the gradient of −c·H(p).
    gate = StateGate(3, 4, hidden=(8,), embed_dim=4)
    x, w, a = torch.randn(16, 3), torch.full((4,), 0.25), torch.randn(16, 4, 2)

    def q_fn(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return a.sum(-1) * x[:, 0]

    loss, _ = gate_loss(gate, x, w, a, q_fn, alpha=0.7, entropy_coef=0.5)
    grads = torch.autograd.grad(loss, list(gate.parameters()))
    w_tilde = fuse_weights(w, gate(x), 0.7)
    paper = -q_fn(x, reference_action(w_tilde, a)).mean() - 0.5 * entropy(gate.logits(x)).mean()
    for got, want in zip(grads, torch.autograd.grad(paper, list(gate.parameters())), strict=True):
        torch.testing.assert_close(got, want)
    torch.testing.assert_close(loss, paper + 0.5 * math.log(4))


def test_the_plan_prior_regularizer_holds_the_gate_against_a_critic_that_leaves_the_plan() -> None:
    """A critic that prefers an expert the plan ruled out (w = 1e-6) pulls a weakly regularized
    gate onto it; c·KL(p ‖ w) with a larger c keeps p at the plan."""
    actions = torch.tensor([[0.5, 0.0], [0.0, 0.5], [-1.0, -1.0]])
    plan = torch.tensor([0.5, 0.5 - 1e-6, 1e-6])

    def q_fn(x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:  # best at the third expert
        return -(a - actions[2]).square().sum(-1)

    moved = {}
    for coef in (1e-3, 1.0):
        torch.manual_seed(0)
        gate = StateGate(2, 3, hidden=(16,), embed_dim=4, prior="plan")
        trainer = GateTrainer(gate, alpha=0.7, entropy_coef=coef, scale_tau=None)
        for _ in range(300):
            info = trainer.step(torch.randn(64, 2), plan, actions.expand(64, 3, 2), q_fn)
        with torch.no_grad():
            moved[coef] = float(gate(torch.randn(256, 2), plan)[:, 2].mean())
        assert info["kl_prior"] >= 0
    assert moved[1e-3] > 0.5  # the critic wins: p leaves the plan
    assert moved[1.0] < 0.05  # the plan holds


def test_gate_trainer_state_round_trips() -> None:
    gate = StateGate(2, 2, hidden=(8,), embed_dim=4)
    trainer = GateTrainer(gate, lr=1e-3)
    for _ in range(3):
        trainer.step(
            np.random.default_rng(0).normal(size=(8, 2)),
            np.array([0.5, 0.5]),
            ACTIONS.expand(8, 2, 3).numpy(),
            lambda x, a: 100.0 * x[:, 0] - a.sum(-1),
        )
    state = trainer.state_dict()
    assert state["q_scale"] > 1.0  # Q spreads over more than 1, so the running scale moved
    fresh = GateTrainer(gate, lr=1e-3)
    fresh.load_state_dict(state)
    assert fresh.state_dict()["q_scale"] == pytest.approx(state["q_scale"])
    assert fresh.optimizer.state_dict()["state"][0]["step"] == 3
    with pytest.raises(ValueError, match="keys"):
        fresh.load_state_dict({"optimizer": state["optimizer"]})
    with pytest.raises(ValueError, match="scale_tau"):
        GateTrainer(gate, scale_tau=None).load_state_dict(state)
    with pytest.raises(ValueError, match="lr"):
        GateTrainer(gate, lr=0.0)


# --- the plan runner ---------------------------------------------------------------------------


def predicates(*true: str) -> dict[str, bool]:
    return {name: name in true for name in DOOR_PREDICATES}


def runner_for(plan: Plan, **kwargs) -> PlanRunner:
    return PlanRunner(plan, CARDS, DOOR_PREDICATES, DOOR_PARTS, targets=DOOR_TARGETS, **kwargs)


def test_plan_runner_advances_on_predicates_to_the_end() -> None:
    runner = runner_for(door_plan())
    assert runner.update(predicates()) is runner.plan.steps[0]
    assert runner.step.expert == "walk" and runner.binding == {}
    runner.update(predicates("near_handle"))
    assert runner.index == 1 and runner.steps_in_step == 1
    assert runner.binding == {"goal_rel": "handle_rel"}  # the env part that feeds the slot
    np.testing.assert_array_equal(runner.weight_vector(), list(one_hot("reach").values()))
    assert runner.weights == one_hot("reach")
    runner.update(predicates("near_handle", "handle_turned", "passed_door"))  # two at once
    assert runner.index == 2 and runner.done
    for _ in range(500):  # the last step stays current and nothing stalls any more
        runner.update(predicates())
    assert runner.index == 2 and runner.stalls == 0
    assert runner.log == {
        "plan_step": 2,
        "plan_steps": 3,
        "plan_expert": "walk",
        "steps_in_step": 0,
        "plan_done": True,
        "advances": 2,
        "stalls": 0,
        "replans": 0,
        "stalls_kept": 0,
    }
    runner.reset()
    assert runner.index == 0 and not runner.done and runner.advances == 0


def test_stalled_step_asks_for_a_new_plan() -> None:
    calls = []

    def replan(plan: Plan, index: int, preds: dict[str, bool]) -> Plan:
        calls.append((plan.steps[0].expert, index, preds["near_handle"]))
        return door_plan(first="run")

    runner = runner_for(door_plan(), replan=replan, stall_steps=5)
    for _ in range(4):
        runner.update(predicates())
    assert calls == [] and runner.steps_in_step == 4
    runner.update(predicates())
    assert calls == [("walk", 0, False)]
    assert runner.replans == 1 and runner.stalls == 1 and runner.index == 0
    assert runner.step.expert == "run" and runner.steps_in_step == 0
    for _ in range(4):
        runner.update(predicates("near_handle", "handle_turned"))
    assert runner.index == 2 and len(calls) == 1
    for _ in range(5):
        runner.update(predicates("near_handle", "handle_turned"))
    assert calls[-1] == ("run", 2, True) and runner.replans == 2
    # the new plan starts after its last step whose predicate holds: no step is walked again
    assert runner.index == 2 and runner.advances == 2


def test_a_replan_keeps_the_progress_the_env_shows_and_lasts_one_episode() -> None:
    original = door_plan()
    runner = runner_for(original, replan=lambda *args: door_plan(first="run"), stall_steps=3)
    runner.update(predicates("near_handle"))
    runner.update(predicates("near_handle", "handle_turned"))
    assert runner.index == 2  # through the door
    for _ in range(3):  # stalls there, the hand off the handle: near_handle has lapsed
        runner.update(predicates("handle_turned"))
    assert runner.replans == 1 and runner.step.expert == "walk"
    assert runner.index == 2  # after the last step whose predicate holds, not back at 0
    assert runner.plan.steps[0].expert == "run"
    runner.reset()  # the next episode starts from the episode plan, not the replanned one
    assert runner.plan is runner.episode_plan is original and runner.index == 0
    holds = {"near_handle": True, "handle_turned": True, "passed_door": True}.__getitem__
    assert resume_index(original, holds) == 2  # the last step: update finds the plan done
    assert resume_index(original, lambda name: False) == 0


def test_stall_without_replan_keeps_the_step() -> None:
    runner = runner_for(door_plan(), stall_steps=3)
    for _ in range(7):
        runner.update(predicates())
    assert runner.index == 0 and runner.stalls == 2 and runner.stalls_kept == 2
    assert runner.replans == 0 and runner.steps_in_step == 1
    declining = runner_for(door_plan(), stall_steps=3, replan=lambda *args: None)
    for _ in range(3):
        declining.update(predicates())
    assert declining.stalls_kept == 1 and declining.replans == 0 and declining.index == 0


def test_step_without_predicate_lasts_and_never_stalls() -> None:
    plan = Plan("walk", one_hot("walk"), (PlanStep(one_hot("walk")),), "test")
    runner = runner_for(plan, stall_steps=2, replan=lambda *args: pytest.fail("replanned"))
    for _ in range(10):
        runner.update(predicates("near_handle", "passed_door"))
    assert runner.index == 0 and not runner.done and runner.stalls == 0


def test_plan_runner_rejects_bad_plans_and_inputs() -> None:
    bad_predicate = Plan("x", one_hot("walk"), (PlanStep(one_hot("walk"), "goal_reached"),), "t")
    with pytest.raises(PlanError, match="unknown predicate 'goal_reached'"):
        runner_for(bad_predicate)
    runner = runner_for(door_plan())
    with pytest.raises(PlanError, match="unknown predicate"):
        runner.reset(bad_predicate)
    assert runner.plan == door_plan()  # a refused plan changes nothing
    doorway = Plan(
        "x",
        one_hot("reach"),
        (PlanStep(one_hot("reach"), "near_handle", {"goal_rel": "doorway"}),),
        "t",
    )
    with pytest.raises(PlanError, match="observation part"):
        runner_for(doorway)
    with pytest.raises(KeyError, match="near_handle"):
        runner.update({"upright": True})
    with pytest.raises(TypeError, match="bool"):
        runner.update({**predicates(), "near_handle": 1})
    with pytest.raises(ValueError, match="stall_steps"):
        runner_for(door_plan(), stall_steps=0)
    with pytest.raises(TypeError, match="callable"):
        runner_for(door_plan(), replan="again")
    replanning = runner_for(door_plan(), stall_steps=1, replan=lambda *args: bad_predicate)
    with pytest.raises(PlanError, match="unknown predicate"):
        replanning.update(predicates())


def test_embedding_plan_runs_on_the_door_env() -> None:
    env = gym.make("HWM-Door-v0")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    plan = EmbeddingPlanner().plan(
        "open the door and walk through it",
        CARDS,
        targets=base.targets(),
        predicates=base.predicates(),
    )
    runner = PlanRunner.for_env(plan, env, CARDS)
    assert runner.update(base.predicates()) is plan.steps[0]  # the real env's predicates
    ends = [step.until for step in plan.steps]
    assert ends[-1] == "passed_door" and all(ends)
    seen, true = [runner.index], set()
    for end in ends:
        true.add(end)
        for _ in range(3):
            runner.update(predicates(*true))
        seen.append(runner.index)
    assert seen == [*range(len(plan.steps)), len(plan.steps) - 1] and runner.done
    # The press step reads the door's own parts: it binds nothing, and the guide feeds each
    # part the press expert reads from the env part of the same name.
    press_step = next(step for step in plan.steps if step.expert == "press")
    assert press_step.until == "door_ajar" and press_step.binding == {}
    press = load_expert("press")
    card = next(card for card in CARDS if card.name == "press")
    sources = expert_sources(press, card, base.obs_layout, base.target_parts)
    assert sources == {"proprio": "proprio", "door": "door", "handle_rel": "handle_rel"}
    action = press.act(obs, base.obs_layout)
    assert action.shape == (19,) and np.all(np.abs(action) <= 1)
    env.close()
