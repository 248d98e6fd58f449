"""TD-MPC2: the model's pieces, MPPI, the update, checkpoints, and a real learning test."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.common.config import ConfigError
from hwm_agents.tdmpc2 import TDMPC2, TDMPC2Config
from hwm_agents.tdmpc2.world_model import SimNorm, mish

# A small model and planner so each test takes seconds; the learning test uses it too.
TINY = dict(
    model_size="1M",
    enc_dim=64,
    mlp_dim=128,
    latent_dim=64,
    batch_size=128,
    num_samples=64,
    num_elites=8,
    num_pi_trajs=4,
    iterations=3,
    device="cpu",
)


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1")


def test_simnorm_gives_simplices():
    x = torch.randn(5, 64) * 3
    y = SimNorm(8)(x).view(5, 8, 8)
    torch.testing.assert_close(y.sum(-1), torch.ones(5, 8))
    assert (y >= 0).all()


def test_fast_mish_matches_torch():
    x = torch.cat([torch.linspace(-200, 200, 4001), torch.randn(1000) * 4])
    torch.testing.assert_close(mish(x), F.mish(x), atol=2e-6, rtol=1e-5)
    mine, ref = x.clone().requires_grad_(True), x.clone().requires_grad_(True)
    mish(mine).sum().backward()
    F.mish(ref).sum().backward()
    torch.testing.assert_close(mine.grad, ref.grad, atol=2e-6, rtol=1e-5)
    extreme = torch.tensor([-1e4, -100.0, 100.0, 1e4], requires_grad=True)
    y = mish(extreme)
    y.sum().backward()
    torch.testing.assert_close(y.detach(), torch.tensor([0.0, 0.0, 100.0, 1e4]))
    torch.testing.assert_close(extreme.grad, torch.tensor([0.0, 0.0, 1.0, 1.0]))


def test_fast_mish_gradient_is_exact_in_float64():
    x = (torch.randn(64, dtype=torch.float64) * 3).requires_grad_(True)
    assert torch.autograd.gradcheck(mish, (x,))


def test_config_resolution_follows_the_reference():
    cfg = TDMPC2Config().resolved(action_dim=19, episode_length=1000)
    assert (cfg.latent_dim, cfg.mlp_dim, cfg.num_q) == (512, 512, 5)
    assert cfg.iterations == 6 and cfg.num_samples == 512 and cfg.num_elites == 64
    assert cfg.discount == pytest.approx(0.995) and cfg.seed_steps == 5000
    assert TDMPC2Config().resolved(61, 1000).iterations == 8
    assert TDMPC2Config().resolved(1, 200).discount == pytest.approx(0.975)
    assert TDMPC2Config(model_size="1M").resolved(6, 500).num_q == 2
    cpu = TDMPC2Config(planning="cpu").resolved(19, 1000)
    assert (cpu.num_samples, cpu.iterations) == (128, 4)
    with pytest.raises(ValueError, match="multiple of simnorm_dim"):
        TDMPC2Config(latent_dim=60)
    with pytest.raises(ConfigError, match="unknown config key 'horizn'"):
        TDMPC2(pendulum(), horizn=5)
    with pytest.raises(TypeError, match="Box action"):
        TDMPC2(gym.make("CartPole-v1"))


def test_parameter_count_of_the_5m_model():
    agent = TDMPC2(gym.make("HalfCheetah-v5"), device="cpu", episodic=False)
    params = sum(p.numel() for p in agent.model.parameters())
    assert round(params / 1e6, 2) == 4.96  # the reference's count for cheetah (obs 17, A 6)


def test_one_encoder_layer_keeps_a_hidden_layer_as_the_official_encoder():
    agent = TDMPC2(pendulum(), **{**TINY, "num_enc_layers": 1})
    widths = [
        m.out_features for m in agent.model.encoder.modules() if isinstance(m, torch.nn.Linear)
    ]
    assert widths == [TINY["enc_dim"], TINY["latent_dim"]]  # max(num_enc_layers - 1, 1) hidden


def test_q_member_subsets_match_the_full_ensemble():
    agent = TDMPC2(pendulum(), model_size="5M", mlp_dim=64, latent_dim=32, enc_dim=32)
    for w in agent.model.Qs.weights:  # non-zero weights so members differ
        torch.nn.init.normal_(w, std=0.1)
    z, a = torch.randn(7, 32), torch.randn(7, 1)
    full = agent.model.q_logits(z, a)
    members = torch.tensor([3, 1])
    torch.testing.assert_close(agent.model.q_logits(z, a, members), full[members])
    assert full.shape == (5, 7, 101)


def test_initial_values_are_zero_and_targets_follow_by_polyak():
    agent = TDMPC2(pendulum(), **TINY)
    z, a = torch.randn(4, 64), torch.rand(4, 1)
    assert agent.two_hot.decode(agent.model.q_logits(z, a)).abs().max() < 1e-6
    assert agent.two_hot.decode(agent.model.reward_logits(z, a)).abs().max() < 1e-6
    online = agent.model.Qs.params()
    with torch.no_grad():
        for p in online:
            p.add_(1.0)
    before = [t.clone() for t in agent.model.target_params]
    agent.model.update_targets(0.01)
    for old, new, p in zip(before, agent.model.target_params, online, strict=True):
        torch.testing.assert_close(new, 0.99 * old + 0.01 * p.detach())


def test_mppi_stays_in_bounds_and_optimizes_a_known_objective():
    agent = TDMPC2(
        gym.make("HWM-Walk-v0"),
        **{**TINY, "num_samples": 256, "num_elites": 32, "iterations": 6, "num_pi_trajs": 0},
    )
    target = torch.linspace(-0.9, 0.9, 19)

    def value(z, actions, noise, members):  # V = -|a_0 - target|^2, known optimum
        return -(actions[0] - target).pow(2).sum(-1)

    agent._value = value
    obs = torch.zeros(agent.obs_dim)
    action = agent.plan(obs, deterministic=True)
    assert action.shape == (19,) and action.abs().max() <= 1.0
    random_error = (torch.rand(1000, 19) * 2 - 1 - target).pow(2).sum(-1).mean()
    assert (action - target).pow(2).sum() < 0.1 * random_error
    agent.reset()  # forget the warm start: the same deterministic plan again
    torch.testing.assert_close(agent.plan(obs, deterministic=True), action)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"model_size": "2M"}, "model_size must be one of"),
        ({"planning": "gpu"}, "planning must be one of"),
        ({"replay_sampling": "prioritized"}, "replay_sampling must be one of"),
        ({"temperature": -1.0}, "temperature must be a finite number > 0"),
        ({"lr": float("nan")}, "lr must be a finite number > 0"),
        ({"min_std": 5.0}, r"min_std \(5.0\) must be below max_std"),
        ({"vmin": 10.0}, "vmin"),
        ({"entropy_coef": -1e-4}, "entropy_coef must be a finite number >= 0"),
        ({"dropout": 1.0}, r"dropout must be in \[0, 1\)"),
        ({"rho": 0.0}, r"rho must be in \(0, 1\]"),
        ({"discount_max": 1.0}, "must lie in"),
        ({"num_pi_trajs": -3}, "num_pi_trajs must be >= 0"),
        ({"pretrain_updates": -5}, "pretrain_updates must be >= 0"),
        ({"seed_steps": 0}, "seed_steps must be >= 1"),
    ],
)
def test_config_refuses_values_the_agent_cannot_use(bad, message):
    with pytest.raises(ValueError, match=message):
        TDMPC2Config(**bad)


def test_replay_sampling_episodes_updates_from_the_official_buffers_draws():
    agent = TDMPC2(pendulum(), **TINY, replay_sampling="episodes", seed_steps=210)
    calls = []
    sample = agent.buffer.sample
    agent.buffer.sample = lambda *args: calls.append(args[3:]) or sample(*args)
    agent.learn(215)  # the seed phase ends 10 steps into episode 2: episode 1 is finished
    assert calls and all(by_episode == (True,) for by_episode in calls)
    batch = agent.buffer.sample(64, 3, np.random.default_rng(0), True)
    open_rows = agent.buffer.episode[: agent.buffer.size] == agent.buffer.episodes - 1
    assert not np.isin(batch.obs[0], agent.buffer.obs[: agent.buffer.size][open_rows]).all(-1).any()
    assert TDMPC2(pendulum(), **TINY).cfg.replay_sampling == "windows"


def test_plan_pessimism_scores_by_the_ensembles_mean_minus_its_spread():
    with pytest.raises(ValueError, match="plan_pessimism"):
        TDMPC2Config(plan_pessimism=-1.0)
    agent = TDMPC2(pendulum(), **TINY, num_q=5, plan_pessimism=2.0, episodic=False)  # no end mask
    for w in agent.model.Qs.weights:  # non-zero weights so members differ
        torch.nn.init.normal_(w, std=0.3)
    seen = []
    estimate = agent._estimate_value

    def spy(z, actions, noise, members):
        seen.append(members.tolist())
        return estimate(z, actions, noise, members)

    agent._value = spy
    agent.plan(torch.zeros(agent.obs_dim), deterministic=True)
    assert seen == [list(range(agent.cfg.num_q))] * agent.cfg.iterations  # every member, always
    z, actions, noise = torch.randn(6, 64), torch.rand(agent.cfg.horizon, 6, 1), torch.randn(6, 1)
    members = torch.arange(agent.cfg.num_q)
    agent.model.eval()  # no dropout in the Qs, as in planning
    agent.cfg = dataclasses.replace(agent.cfg, plan_pessimism=0.0)
    mean_value = estimate(z, actions, noise, members)
    agent.cfg = dataclasses.replace(agent.cfg, plan_pessimism=2.0)
    pessimistic = estimate(z, actions, noise, members)
    zh = z  # the terminal latent and action, rolled as _estimate_value does
    for t in range(agent.cfg.horizon):
        zh = agent.model.dynamics(torch.cat([zh, actions[t]], -1))
    a, _, _ = agent.model.policy(zh, noise)
    qs = agent.two_hot.decode(agent.model.Qs(torch.cat([zh, a], -1), members))
    spread = agent.cfg.discount**agent.cfg.horizon * 2.0 * qs.std(0)
    assert (spread > 0).all()
    torch.testing.assert_close(pessimistic, mean_value - spread)
    # the value's terms, as a probe reads them: they add up to it exactly
    torch.nn.init.normal_(agent.model.reward[-1].weight, std=0.3)  # non-zero rewards
    rewards, weight, q = agent._value_parts(z, actions, noise, members)
    assert torch.equal(rewards + weight * q, estimate(z, actions, noise, members))
    zt, expected = z, torch.zeros(6)
    for t in range(agent.cfg.horizon):
        za = torch.cat([zt, actions[t]], -1)
        expected += agent.cfg.discount**t * agent.two_hot.decode(agent.model.reward(za))
        zt = agent.model.dynamics(za)
    assert expected.abs().max() > 0
    torch.testing.assert_close(rewards, expected)
    torch.testing.assert_close(weight, torch.full((6,), agent.cfg.discount**agent.cfg.horizon))
    torch.testing.assert_close(q, qs.mean(0) - 2.0 * qs.std(0))


def test_update_changes_weights_and_reports_losses():
    agent = TDMPC2(pendulum(), **{**TINY, "seed_steps": 50, "pretrain_updates": 1})
    agent.learn(60)
    assert agent.num_updates == 1 + 10
    before = [p.clone() for p in agent.model.parameters()]
    metrics = agent.update()
    assert {"consistency", "reward", "value", "termination", "pi_loss"} <= set(metrics)
    assert all(np.isfinite(v) for v in metrics.values())
    changed = sum(
        not torch.equal(a, b) for a, b in zip(before, agent.model.parameters(), strict=True)
    )
    assert changed > len(before) // 2


def test_an_evaluation_inside_an_episode_keeps_its_warm_start():
    agent = TDMPC2(pendulum(), **{**TINY, "seed_steps": 20, "pretrain_updates": 1})
    agent.learn(30)  # mid-episode (Pendulum's are 200 steps), planning since step 20
    warm_start = agent._prev_mean.clone()
    agent.evaluate(pendulum(), episodes=1)
    assert torch.equal(agent._prev_mean, warm_start)  # the training episode's own last plan


def test_terminations_reach_the_buffer_on_a_falling_humanoid():
    env = gym.make("HWM-Stand-v0")
    agent = TDMPC2(env, **{**TINY, "seed_steps": 10_000, "mpc": False})
    agent.learn(400)  # random actions: the humanoid falls and the episode terminates
    buffer = agent.buffer
    assert agent.num_episodes >= 1 and buffer.terminated[: buffer.size].sum() >= 1
    batch = buffer.sample(64, 3, np.random.default_rng(0))
    assert batch.terminated[:-1].sum() == 0  # a termination can only be a slice's last step


def test_save_load_gives_identical_actions_and_resumes(tmp_path):
    env = pendulum()
    agent = TDMPC2(env, **{**TINY, "seed_steps": 100, "pretrain_updates": 5})
    agent.learn(150)
    obs = env.reset(seed=3)[0]
    agent.reset()  # an episode's MPPI warm start is not saved: compare from a fresh episode
    expected = agent.act(obs, deterministic=True)
    path = agent.save(tmp_path / "agent")
    loaded = TDMPC2.load(path, pendulum())
    np.testing.assert_array_equal(loaded.act(obs, deterministic=True), expected)
    assert loaded.num_timesteps == 150 and loaded.buffer.transitions == 150
    loaded.learn(180)
    assert loaded.num_timesteps == 180 and loaded.num_updates == agent.num_updates + 30
    with pytest.raises(TypeError, match="runtime options"):
        TDMPC2.load(path, pendulum(), horizon=5)
    with pytest.raises(ValueError, match="obs/action dims"):
        TDMPC2.load(path, gym.make("HWM-Walk-v0"))


def test_tampered_agent_checkpoint_is_refused(tmp_path):
    agent = TDMPC2(pendulum(), **TINY)
    agent.save(tmp_path / "a", include_buffer=False)
    blob = tmp_path / "a.safetensors"
    data = bytearray(blob.read_bytes())
    data[len(data) // 2] ^= 0x01
    blob.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        TDMPC2.load(tmp_path / "a", pendulum())


def test_policy_prior_acting_without_planning():
    agent = TDMPC2(pendulum(), **{**TINY, "mpc": False})
    obs = np.zeros(3, np.float32)
    np.testing.assert_array_equal(agent.act(obs), agent.act(obs))
    assert agent.act(obs).shape == (1,) and abs(agent.act(obs)[0]) <= 2.0
    with pytest.raises(ValueError, match="obs has shape"):
        agent.act(np.zeros(4))


def test_tdmpc2_learns_pendulum(tmp_path):
    """The untrained agent scores below -900 (random actions about -1200); a working TD-MPC2
    gains at least 300 of return within 2000 steps."""
    agent = TDMPC2(pendulum(), **{**TINY, "seed_steps": 600, "pretrain_updates": 300, "seed": 0})
    before = agent.evaluate(pendulum(), episodes=3, seed=100).mean_return
    agent.learn(2000, log_dir=tmp_path)
    result = agent.evaluate(pendulum(), episodes=3, seed=100)
    print(f"TD-MPC2 on Pendulum-v1: {before:.0f} before, {result.returns} after 2000 steps")
    assert before < -900
    assert result.mean_return > max(-900, before + 300), (before, result.returns)
    assert (tmp_path / "train.csv").read_text().count("\n") == 11  # header + 10 episodes
    assert dataclasses.asdict(agent.cfg)["discount"] == pytest.approx(0.975)


def test_bf16_on_a_cpu_without_bf16_units_warns(monkeypatch):
    import warnings

    import hwm_agents.common.device as device

    for native, bf16, warned in ((False, True, True), (True, True, False), (False, False, False)):
        monkeypatch.setattr(device, "cpu_has_native_bf16", lambda native=native: native)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            TDMPC2(pendulum(), **{**TINY, "bf16": bf16})
        assert any("emulated" in str(w.message) for w in caught) == warned, (native, bf16)
