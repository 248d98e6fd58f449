"""The MetaWorld agent: guidance, MPPI candidates, seeding, the gate online, ablations, resume."""

from __future__ import annotations

import csv
import dataclasses
import math
import re
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.common.config import ConfigError
from hwm_agents.experts import load_library
from hwm_agents.hierarchical import MetaWorldAgent, MetaWorldConfig, PlanPolicy
from hwm_agents.semantic import Stall
from hwm_zoo.cli import main

from helpers import SMALL_TDMPC2, door_plan, set_args

TINY = {
    **SMALL_TDMPC2,
    "batch_size": 16,
    "seed_steps": 60,
    "pretrain_updates": 3,
    "gate_hidden": (32,),
    "gate_embed_dim": 8,
    "expert_trajs": 4,
    "planner": "uniform",
}


def stand() -> gym.Env:
    return gym.make("HWM-Stand-v0")


def agent_on(env: gym.Env | None = None, **overrides) -> MetaWorldAgent:
    return MetaWorldAgent(env if env is not None else stand(), **{**TINY, **overrides})


def test_paper_defaults_and_experts_chosen_for_the_env():
    cfg = MetaWorldConfig()
    assert (cfg.alpha, cfg.guidance_coef, cfg.planner_temperature, cfg.horizon) == (
        0.7,
        0.05,
        0.3,
        3,
    )
    assert (cfg.lr, cfg.discount, cfg.batch_size) == (1e-3, 0.99, 256)
    agent = agent_on()
    assert set(agent.expert_names) >= {"stand", "walk"}  # the shipped, trained ones
    assert agent.buffer.extras["expert_actions"].shape[1] == len(agent.expert_names) * 19


def test_bad_input_is_refused_clearly():
    with pytest.raises(TypeError, match="HWM env"):
        MetaWorldAgent(gym.make("Pendulum-v1"), **TINY)
    with pytest.raises(KeyError, match="nosuch"):
        agent_on(experts=("nosuch",))
    with pytest.raises(ConfigError, match="guidance_coef"):
        agent_on(guidance_coef=-1.0)
    with pytest.raises(ConfigError, match="planner_base_url"):
        agent_on(planner="http")
    with pytest.raises(TypeError, match="ExpertPolicy"):
        MetaWorldAgent(stand(), library={"stand": object()}, **TINY)


def test_fusion_step_mixes_plan_gate_and_experts():
    env = stand()
    agent = agent_on(env)
    obs, _ = env.reset(seed=0)
    ref = agent.fuse(agent._guide, obs)
    n = len(agent.expert_names)
    np.testing.assert_allclose(ref.w, np.full(n, 1 / n), atol=1e-6)  # uniform planner
    np.testing.assert_allclose(ref.w_tilde, 0.7 * ref.w + 0.3 * ref.p, atol=1e-6)
    np.testing.assert_allclose(ref.a_ref, np.clip(ref.w_tilde @ ref.actions, -1, 1), atol=1e-5)
    experts = load_library(agent.expert_names)
    expected = [experts[name].act(obs, env.unwrapped.obs_layout) for name in agent.expert_names]
    np.testing.assert_allclose(ref.actions, np.stack(expected), atol=1e-6)


def test_guidance_pulls_the_policy_prior_to_a_ref_and_vanishes_at_lambda_zero():
    env = stand()
    agent = agent_on(env, guidance_coef=1.0, seed_steps=10_000)
    agent.learn(80)  # seed phase only: a buffer, no updates
    target = torch.full((agent.cfg.horizon, 16, agent.action_dim), 0.5)
    zs = torch.randn(agent.cfg.horizon + 1, 16, agent.cfg.latent_dim)

    def distance() -> float:
        with torch.no_grad():
            return float((agent.model.policy(zs[:-1])[1] - target).pow(2).mean())

    before = distance()
    for _ in range(60):
        loss, terms = agent._pi_loss(zs, torch.arange(2), target)
        agent.pi_optim.zero_grad()
        loss.backward()
        agent.pi_optim.step()
    assert "guidance" in terms and distance() < 0.5 * before
    # the update feeds the a_ref stored with each state (not the next state's), scaled by λ
    batch = agent.buffer.sample(16, agent.cfg.horizon, np.random.default_rng(0))
    (fed,) = agent._policy_loss_inputs(batch)
    np.testing.assert_array_equal(fed.numpy(), batch.extras["a_ref"])
    assert not np.array_equal(batch.extras["a_ref"], batch.next_extras["a_ref"])
    _, unit = agent._pi_loss(zs, torch.arange(2), target)
    agent.cfg = dataclasses.replace(agent.cfg, guidance_coef=2.0)
    torch.manual_seed(0)
    doubled = agent._pi_loss(zs, torch.arange(2), target)[0].detach()
    agent.cfg = dataclasses.replace(agent.cfg, guidance_coef=1.0)
    torch.manual_seed(0)
    single = agent._pi_loss(zs, torch.arange(2), target)[0].detach()
    assert float(doubled - single) == pytest.approx(unit["guidance"].item(), rel=1e-4)

    off = agent_on(env, guidance_coef=0.0)
    batch = off.buffer  # empty is fine: with λ = 0 nothing is read from the batch
    assert off._policy_loss_inputs(batch) == ()
    torch.manual_seed(0)
    plain, plain_terms = off._pi_loss(zs, torch.arange(2))
    assert "guidance" not in plain_terms and torch.isfinite(plain)


def test_mppi_weighs_the_fused_expert_sequences():
    env = stand()
    obs, _ = env.reset(seed=0)
    for guided in (True, False):
        agent = agent_on(env, mppi_guidance=guided, expert_traj_std=0.0)
        ref = agent.fuse(agent._guide, obs)
        target = torch.as_tensor(ref.a_ref)
        # a value function that only likes a_ref held over the horizon
        agent._value = lambda z, actions, noise, members, t=target: (
            -(actions - t).pow(2).sum((0, 2))
        )
        action = agent._guided_action(obs, ref, deterministic=True)
        hit = np.allclose(action, ref.a_ref, atol=1e-5)
        assert hit == guided
    agent._reference = ref
    seqs = agent._guide_candidates()
    assert seqs is None  # mppi_guidance=False
    on = agent_on(env)
    on._reference = ref
    seqs = on._guide_candidates()
    assert seqs.shape == (on.cfg.horizon, on.cfg.expert_trajs, on.action_dim)
    torch.testing.assert_close(seqs[:, 0], target.expand(on.cfg.horizon, -1))


def test_mpc_ref_coef_puts_a_ref_into_the_planning_objective():
    env = stand()
    obs, _ = env.reset(seed=0)
    distances = {}
    for coef in (0.0, 100.0):
        agent = agent_on(stand(), mpc_ref_coef=coef)
        ref = agent.fuse(agent._guide, obs)
        action = agent._guided_action(obs, ref, deterministic=True)
        distances[coef] = float(np.linalg.norm(action - ref.a_ref))
        assert agent._plan_penalty(torch.zeros(3, 5, agent.action_dim), torch.ones(5)) is None
    # untrained, MPPI picks any candidate; paying 100·‖a − a_ref‖², it picks a_ref itself
    assert distances[0.0] > 0.5 and distances[100.0] < 1e-5
    agent._reference = agent.fuse(agent._guide, obs)
    a_ref = torch.as_tensor(agent._reference.a_ref)
    sequences = torch.stack([a_ref.expand(3, -1), (a_ref + 0.5).expand(3, -1)], dim=1)
    value = torch.tensor([-3.0, 1.0])
    expected = [0.0, 100.0 * 0.25 * agent.action_dim]
    np.testing.assert_allclose(agent._plan_penalty(sequences, value).numpy(), expected, rtol=1e-5)
    # in units of the candidates' mean |value| (2 here), and so blind to the reward's scale
    agent.cfg = dataclasses.replace(agent.cfg, mpc_ref_scale="value")
    for scale in (1.0, 1000.0):
        np.testing.assert_allclose(
            agent._plan_penalty(sequences, scale * value).numpy() / scale,
            [2.0 * e for e in expected],
            rtol=1e-5,
        )
    with pytest.raises(ConfigError, match="mpc_ref_coef"):
        agent_on(mpc_ref_coef=-1.0)
    with pytest.raises(ConfigError, match="mpc_ref_scale"):
        agent_on(mpc_ref_scale="q")


def test_mpc_ref_radius_keeps_every_candidate_and_the_action_near_a_ref():
    env = stand()
    obs, _ = env.reset(seed=0)
    agent = agent_on(env, mpc_ref_radius=0.05)
    ref = agent.fuse(agent._guide, obs)
    scored = []
    estimate = agent._value

    def spy(z, actions, *rest):
        scored.append(actions.clone())
        return estimate(z, actions, *rest)

    agent._value = spy
    for deterministic in (True, False):
        action = agent._guided_action(obs, ref, deterministic=deterministic)
        assert np.linalg.norm(action - ref.a_ref) <= 0.05 + 1e-5  # untrained: > 0.5 without
    a_ref = torch.as_tensor(ref.a_ref)
    distances = (torch.cat(scored, dim=1) - a_ref).norm(dim=-1)
    assert distances.max() <= 0.05 + 1e-5 and distances.max() > 0.04  # samples reach the edge
    # the projection: radial onto the ball, points inside kept, the box respected
    agent._reference = ref
    direction = torch.zeros(agent.action_dim)
    direction[0] = 1.0
    inside, outside = a_ref + 0.01 * direction, a_ref + 3.0 * direction
    moved = agent._feasible(torch.stack([inside, outside]))
    torch.testing.assert_close(moved[0], inside.clamp(-1, 1))
    box = outside.clamp(-1, 1)
    expected = a_ref + (box - a_ref) * 0.05 / (box - a_ref).norm()
    torch.testing.assert_close(moved[1], expected)
    assert moved.abs().max() <= 1.0
    agent._reference = None  # no reference (e.g. plain TD-MPC2 acting): the box only
    torch.testing.assert_close(agent._feasible(outside), outside.clamp(-1, 1))
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ConfigError, match="mpc_ref_radius"):
            agent_on(mpc_ref_radius=bad)


def test_reference_critic_bootstraps_from_the_next_a_ref_and_ends_the_horizon_at_a_ref():
    env = stand()
    agent = agent_on(env, critic_target="reference")
    agent.learn(80)  # seed phase: a buffer with stored a_ref
    batch = agent.buffer.sample(32, agent.cfg.horizon, agent.rng)
    next_ref = agent._bootstrap_actions(batch)
    np.testing.assert_array_equal(next_ref.numpy(), batch.next_extras["a_ref"])
    obs, action, reward, terminated = agent._tensor_batch(batch)
    members = torch.tensor([0, 1])

    def value_loss(next_action: torch.Tensor | None) -> float:
        torch.manual_seed(0)  # the same dropout masks and π samples each call
        terms = agent._world_model_loss(obs, action, reward, terminated, members, next_action)[2]
        return float(terms["value"].detach())

    passed = []
    own_loss = agent._model_loss
    agent._model_loss = lambda *args: passed.append(args[-1]) or own_loss(*args)
    agent.update()  # the update hands the batch's next a_ref to the TD target
    assert passed[0].shape == (agent.cfg.horizon, agent.cfg.batch_size, agent.action_dim)
    agent._model_loss = own_loss
    stored = next_ref.nan_to_num(0.0)  # every next state with an action to bootstrap from
    before, before_pi = value_loss(stored), value_loss(None)
    assert value_loss(torch.full_like(next_ref, math.nan)) == before_pi  # NaN: π's sample
    with torch.no_grad():
        for p in agent.model.pi.parameters():
            p.add_(0.5)
    assert value_loss(stored) == before  # the target no longer depends on π
    assert value_loss(None) != before_pi
    # MPPI values the horizon's end at the current a_ref, held; π's sample without one
    obs0, _ = env.reset(seed=0)
    ref = agent.fuse(agent._guide, obs0)
    terminal = []
    own = agent._terminal_action

    def spy(z: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        terminal.append(own(z, noise))
        return terminal[-1]

    agent._terminal_action = spy
    agent._guided_action(obs0, ref, deterministic=True)
    assert len(terminal) == agent.cfg.iterations
    torch.testing.assert_close(terminal[-1], torch.as_tensor(ref.a_ref).expand_as(terminal[-1]))
    z, noise = torch.zeros(4, agent.cfg.latent_dim), torch.zeros(4, agent.action_dim)
    torch.testing.assert_close(own(z, noise), agent.model.policy(z, noise)[0])  # no reference
    default = agent_on(env)  # critic_target="policy", TD-MPC2's: no stored actions
    assert default.cfg.critic_target == "policy" and default._bootstrap_actions(batch) is None
    default._reference = ref
    torch.testing.assert_close(
        default._terminal_action(z, noise), default.model.policy(z, noise)[0]
    )
    with pytest.raises(ConfigError, match="critic_target"):
        agent_on(critic_target="experts")


def test_seed_phase_acts_with_the_fused_experts():
    for guided in (True, False):
        agent = agent_on(seed_guidance=guided, seed_noise=0.0, seed_steps=10_000)
        agent.learn(40)
        n = agent.buffer.size
        taken, a_ref = agent.buffer.actions[:n], agent.buffer.extras["a_ref"][:n]
        stored = np.isfinite(taken).all(1)  # rows of episode ends hold no action
        assert stored.sum() == 40
        assert np.allclose(taken[stored], a_ref[stored], atol=1e-6) == guided


def test_gate_learns_online_and_alpha_one_switches_it_off():
    for alpha in (0.7, 1.0):
        agent = agent_on(alpha=alpha)
        before = [p.detach().clone() for p in agent.gate.parameters()]
        agent.learn(90)
        moved = any(
            not torch.equal(a, b) for a, b in zip(before, agent.gate.parameters(), strict=True)
        )
        assert moved == (alpha < 1.0)
        metrics = agent.update()
        assert ("gate_loss" in metrics) == (alpha < 1.0)


def test_the_plan_prior_keeps_an_untrained_gate_at_the_plan_and_trains_online():
    env = gym.make("HWM-Door-v0")
    agent = agent_on(env, planner="embedding", planner_temperature=0.05, gate_prior="plan")
    obs, _ = env.reset(seed=0)
    ref = agent.fuse(agent._guide, obs)
    assert ref.w.max() > 0.8  # the door plan's first step leans on one expert
    np.testing.assert_allclose(ref.p, ref.w, atol=0.02)
    np.testing.assert_allclose(ref.w_tilde, ref.w, atol=0.01)
    paper = agent_on(env, planner="embedding", planner_temperature=0.05).fuse(agent._guide, obs)
    np.testing.assert_allclose(paper.p, 1 / len(ref.w), atol=0.02)  # the paper's: uniform
    before = agent.gate.psi.detach().clone()
    agent.learn(90)
    assert not torch.equal(before, agent.gate.psi) and "gate_loss" in agent.update()


def test_precision_fusion_stores_expert_stds_and_trains_the_gate_with_them():
    agent = agent_on(fusion="precision")
    assert "expert_stds" in agent.buffer.extras
    seen = []
    step = agent.gate_trainer.step
    agent.gate_trainer.step = lambda *args: seen.append(args[4]) or step(*args)
    agent.learn(90)
    n, a = len(agent.expert_names), agent.action_dim
    stds = agent.buffer.extras["expert_stds"][: agent.buffer.size].reshape(-1, n, a)
    stds = stds[~np.isnan(stds).any((1, 2))]  # an episode's last row has no transition
    assert len(stds) >= 80 and (stds >= 1e-3).all() and np.ptp(stds) > 0
    assert seen and all(s is not None and s.shape[1:] == (n, a) for s in seen)
    assert "expert_stds" not in agent_on().buffer.extras  # linear fusion: not stored


class ScriptedPlanner:
    """Answers the hand-made door plan and records each call's `stall` (None: a first plan)."""

    name = "scripted"

    def __init__(self) -> None:
        self.stalls: list[Stall | None] = []

    def weights(self, instruction, cards):
        return door_plan().weights

    def plan(self, instruction, cards, targets=(), predicates=(), *, image=None, stall=None):
        self.stalls.append(stall)
        return door_plan()


def test_a_stalled_step_asks_the_planner_again_with_what_stalled():
    """Closed-loop replanning: the planner hears which step of which plan stalled, for the plan
    alone and for the agent (both build their runner's replan with `asking_again`)."""
    planner = ScriptedPlanner()
    policy = PlanPolicy(gym.make("HWM-Door-v0"), MetaWorldConfig(stall_steps=5), planner=planner)
    obs, _ = policy.env.reset(seed=0)
    policy.reset()
    for _ in range(11):  # the handle is metres away: "near_handle" cannot hold, 2 stalls
        obs, *_ = policy.env.step(policy.act(obs))
    first, *again = planner.stalls
    assert first is None and len(again) == 2 == policy.guide.runner.replans
    assert again[0].step == 0 and again[0].plan == door_plan()
    assert again[0].predicates["near_handle"] is False
    agent = agent_on(gym.make("HWM-Door-v0"), planner=ScriptedPlanner(), stall_steps=5)
    agent._guide.env.reset(seed=0)
    agent._guide.reset()
    for _ in range(5):
        agent._guide.runner.update(agent._guide.base.predicates())
    assert [s is None for s in agent.planner.stalls] == [True, False]
    assert agent.planner.stalls[1].step == 0
    fixed = PlanPolicy(
        gym.make("HWM-Door-v0"),
        MetaWorldConfig(stall_steps=5, replan=False),
        planner=ScriptedPlanner(),
    )
    assert fixed.guide.runner.replan_fn is None


def test_plan_alone_acts_with_the_plan_weights_as_the_agent_fuses_them_at_alpha_one():
    env = gym.make("HWM-Door-v0")
    policy = PlanPolicy(env, MetaWorldConfig(planner="uniform"))
    agent = agent_on(gym.make("HWM-Door-v0"), alpha=1.0)
    assert policy.expert_names == agent.expert_names
    obs, _ = env.reset(seed=3)
    action = policy.act(obs)
    ref = agent.fuse(agent._guide, obs)  # the agent's guide is on its own env: same predicates
    np.testing.assert_allclose(action, agent.rescaler.to_env(ref.a_ref), atol=1e-6)
    # the uniform plan is one step of equal weights: its top expert is the first card's
    assert policy.describe()["steps"] == policy.expert_names[0] == "press"
    # one expert with all the weight is that expert, and the episode is the expert's
    single = PlanPolicy(stand(), MetaWorldConfig(planner="uniform", experts=("stand",)))
    expert = load_library(["stand"])["stand"]
    obs, _ = single.env.reset(seed=0)
    np.testing.assert_allclose(
        single.act(obs), expert.act(obs, single.env.unwrapped.obs_layout), atol=1e-6
    )
    result = single.evaluate(episodes=1, seed=0)
    assert result.lengths == (1000,) and result.returns[0] > 800  # the stand expert's ~890
    with pytest.raises(TypeError, match="HWM env"):
        PlanPolicy(gym.make("Pendulum-v1"))
    with pytest.raises(TypeError, match="MetaWorldConfig"):
        PlanPolicy(stand(), {"planner": "uniform"})


def test_act_refuses_a_wrong_observation_before_the_plan_moves():
    agent = agent_on(gym.make("HWM-Door-v0"))
    obs, _ = agent.env.reset(seed=0)
    agent.act(obs)
    runner = agent._acting_guide.runner
    before = (runner.index, runner.steps_in_step)
    for bad, message in [(np.zeros(len(obs) + 7), "obs has shape"), (obs * np.nan, "NaN")]:
        with pytest.raises(ValueError, match=message):
            agent.act(bad)
    assert (runner.index, runner.steps_in_step) == before
    with pytest.raises(ValueError, match="obs has shape"):
        PlanPolicy(stand(), MetaWorldConfig(planner="uniform")).act(np.zeros(56))


@pytest.mark.parametrize("seed_noise", [0.0, 0.05])
def test_steps_log_records_weights_and_plan_step(tmp_path, seed_noise):
    """In the seed phase the action is a_ref + noise: ‖a − a_ref‖ is 0 without noise (a_ref, a
    mix of in-box actions, is never clipped) and about seed_noise·√dim with it."""
    agent = agent_on(step_log_every=5, seed_noise=seed_noise)
    agent.learn(30, log_dir=tmp_path)
    with open(tmp_path / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(0, 30, 5))
    names = agent.expert_names
    expected = seed_noise * np.sqrt(agent.action_dim)
    for r in rows:
        for key in ("w", "p", "w_tilde"):
            assert sum(float(r[f"{key}_{n}"]) for n in names) == pytest.approx(1.0, abs=1e-4)
        assert r["plan_step"] == "0"
        distance = float(r["ref_distance"])
        if seed_noise:
            assert 0.4 * expected < distance < 1.6 * expected
        else:
            assert distance == 0.0


def test_an_evaluation_inside_a_training_episode_leaves_its_state_alone():
    agent = agent_on()
    agent.learn(70)  # past the seed phase, inside an episode
    runner = agent._guide.runner
    before = (runner.plan, runner.index, runner.updates, runner.steps_in_step)
    rng, warm_start = agent.rng.bit_generator.state, agent._prev_mean.clone()
    plan_rng = agent.plan_generator.get_state()
    agent.evaluate(stand(), episodes=1)
    assert (runner.plan, runner.index, runner.updates, runner.steps_in_step) == before
    assert agent.rng.bit_generator.state == rng and torch.equal(agent._prev_mean, warm_start)
    assert torch.equal(agent.plan_generator.get_state(), plan_rng)


def test_save_load_resumes_with_gate_plan_and_expert_check(tmp_path):
    env = gym.make("HWM-Door-v0")
    agent = agent_on(env, planner="embedding")
    agent.learn(90)
    path = agent.save(tmp_path / "mw")
    loaded = MetaWorldAgent.load(path, gym.make("HWM-Door-v0"))
    assert loaded._guide.runner.plan.to_dict() == agent._guide.runner.plan.to_dict()
    assert len(loaded._guide.runner.plan.steps) > 1  # the door's composite plan
    for a, b in zip(agent.gate.parameters(), loaded.gate.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    probe = gym.make("HWM-Door-v0")
    for x in (agent, loaded):
        x.bind(probe)
    actions = []
    for x in (agent, loaded):
        obs, _ = probe.reset(seed=5)
        x.reset()
        actions.append(x.act(obs))
    np.testing.assert_array_equal(actions[0], actions[1])
    loaded.learn(110)
    assert loaded.num_timesteps == 110 and loaded.num_updates == agent.num_updates + 20
    library = load_library(agent.expert_names)
    first = library[agent.expert_names[0]]
    first.layers[0][1].add_(0.01)  # the same expert name, other weights
    with pytest.raises(CheckpointError, match=r"experts \['\w+'\] differ from those"):
        MetaWorldAgent.load(path, gym.make("HWM-Door-v0"), library=library)


def test_train_cli_runs_metaworld_on_the_door_end_to_end(tmp_path):
    out = tmp_path / "door"
    args = [
        "train",
        "metaworld",
        "HWM-Door-v0",
        "--steps",
        "120",
        "--out",
        str(out),
        "--eval-every",
        "120",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "120",
    ]
    args += set_args({k: v for k, v in TINY.items() if k != "planner"})
    assert main(args) == 0
    with open(out / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and "w_tilde_walk" in rows[0]
    assert (out / "result.json").is_file() and (out / "checkpoint.json").is_file()
    saved = tmp_path / "at120"  # the checkpoint at 120, as a job killed after it would leave it
    saved.mkdir()
    for name in ("checkpoint.json", "checkpoint.safetensors", "result.json"):
        shutil.copy(out / name, saved / name)
    args[args.index("--steps") + 1] = "150"  # resume: steps.csv continues without repeats
    assert main(args) == 0
    for name in ("checkpoint.json", "checkpoint.safetensors", "result.json"):
        shutil.copy(saved / name, out / name)  # the logs now hold rows past that checkpoint
    assert main(args) == 0  # resumed at 120 again: the rows from 120 on are logged once
    with open(out / "steps.csv", newline="") as f:
        steps = [int(r["step"]) for r in csv.DictReader(f)]
    assert steps == sorted(set(steps)) and steps[-1] >= 140 and 120 in steps


@pytest.fixture(scope="module")
def door_checkpoint(tmp_path_factory) -> tuple[Path, MetaWorldAgent]:
    """A job folder with a 90-step anchored agent's checkpoint on the door (for the tools)."""
    folder = tmp_path_factory.mktemp("door_job")
    agent = agent_on(gym.make("HWM-Door-v0"), planner="embedding", gate_prior="plan")
    agent.learn(90)
    agent.save(folder / "checkpoint")
    return folder, agent


def test_gate_prior_probe_trains_fresh_gates_whose_kl_to_the_plan_shrinks_with_c(
    door_checkpoint, capsys, load_tool
):
    probe = load_tool("gate_prior_probe")
    folder, _ = door_checkpoint
    probe.main([str(folder), "--coefs", "0", "10", "--steps", "100"])
    out = capsys.readouterr().out
    kl = [float(v) for v in re.findall(r"KL\(p ‖ w\) ([0-9.]+)", out)]
    assert len(kl) == 3 and kl[2] < kl[1]  # checkpoint's gate, then c = 0 and c = 10
    with pytest.raises(SystemExit):
        probe.main([str(folder), "--steps", "0"])


def test_mppi_reference_probe_reports_ranks_the_reference_and_each_coef(
    door_checkpoint, capsys, load_tool
):
    probe = load_tool("mppi_reference_probe")
    folder, agent = door_checkpoint
    args = ["--episodes", "1", "--max-episode-steps", "100", "--coefs", "30", "--scale", "value"]
    probe.main([str(folder), *args, "--seed", "7", "--set", "plan_pessimism=1"])
    out = capsys.readouterr().out
    assert "episode seeds from 7; at act time plan_pessimism=1" in out
    rank = re.search(r"candidates \(last iteration\): median (\d+)", out)
    assert rank and 1 <= int(rank.group(1)) <= agent.cfg.num_samples
    assert re.search(r"mean \|value\| [0-9.]+", out) and "a_ref alone" in out
    # π's distance from a_ref, and the cosine (nan where the agent acts exactly a_ref, as here)
    pi = re.search(r"‖π − a_ref‖ mean ([0-9.]+), cos\(a − a_ref, π − a_ref\) mean ([^;\s]+)", out)
    assert pi and float(pi.group(1)) > 0
    cos = float(pi.group(2))
    assert math.isnan(cos) or -1.0 <= cos <= 1.0
    # the two value terms, a_ref's and the best candidate's: the best's sum cannot be lower
    terms = re.search(
        r"a_ref candidate: rewards (\S+) \+ terminal (\S+), MPPI's best: rewards (\S+) \+ "
        r"terminal (\S+)",
        out,
    )
    assert terms
    ref_rewards, ref_terminal, best_rewards, best_terminal = map(float, terms.groups())
    assert best_rewards + best_terminal >= ref_rewards + ref_terminal - 0.11  # printed to 0.1
    returns = re.search(r"mpc_ref_coef 30 \(value\): return ([0-9.]+)", out)
    assert returns and float(returns.group(1)) > 0
    probe.main([str(folder), "--episodes", "1", "--max-episode-steps", "20", "--reference-only"])
    out = capsys.readouterr().out
    assert "a_ref alone" in out and "MPPI" not in out and "mpc_ref_coef" not in out
    assert "success in 0 of 1" in out  # 20 steps cannot reach the door's bar
    short = [str(folder), "--episodes", "1", "--max-episode-steps", "20", "--policy-only"]
    probe.main([*short, "--updates", "2", "--set", "guidance_coef=1"])
    out = capsys.readouterr().out
    assert "for the updates and at act time guidance_coef=1" in out
    assert "then 2 more updates on its buffer" in out and "a_ref alone" not in out
    pi = re.search(r"π alone .*length (\d+).*‖π − a_ref‖ mean ([0-9.]+)", out)
    assert pi and 1 <= int(pi.group(1)) <= 20 and float(pi.group(2)) > 0
    for bad in (["--updates", "-1"], ["--reference-only", "--policy-only"]):
        with pytest.raises(SystemExit):
            probe.main([str(folder), *bad])
    with pytest.raises(SystemExit):
        probe.main([str(folder), "--set", "no_such_key=1"])
