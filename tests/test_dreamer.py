"""DreamerV3-lite: the loss math against hand computations, the RSSM's shapes, replay sequences,
checkpoints (round trip, resume, tampering), config validation, and learning Pendulum-v1."""

from __future__ import annotations

import math
import time

import gymnasium as gym
import numpy as np
import pytest
import torch

from hwm_agents.common.buffer import EpisodeReplayBuffer
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.common.config import ConfigError
from hwm_agents.common.math import TwoHot, symexp, symlog
from hwm_agents.dreamer import PRESETS, DreamerConfig, DreamerV3
from hwm_agents.dreamer.losses import ReturnNormalizer, categorical_kl, kl_losses, lambda_return
from hwm_agents.dreamer.networks import RSSM, WorldModel

# A tiny agent that updates after 100 steps, on small batches: fast enough for unit tests.
FAST = dict(
    preset="tiny",
    device="cpu",
    prefill_steps=100,
    batch_size=4,
    seq_len=8,
    imag_starts=16,
    train_ratio=16.0,
)


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1")


# --- math -----------------------------------------------------------------------------------
def test_symlog_two_hot_round_trip_255_bins() -> None:
    x = torch.tensor([-3e4, -250.0, -3.3, -1e-3, 0.0, 0.5, 1.0, 12.0, 999.0, 4e5])
    torch.testing.assert_close(symexp(symlog(x)), x, rtol=1e-5, atol=1e-6)
    two_hot = TwoHot(255, -20.0, 20.0)
    target = two_hot.encode(x)
    assert target.shape == (10, 255)
    torch.testing.assert_close(target.sum(-1), torch.ones(10))
    assert ((target > 0).sum(-1) <= 2).all()
    decoded = two_hot.decode(torch.log(target + 1e-12))  # a softmax that reproduces the target
    torch.testing.assert_close(decoded, x, rtol=1e-4, atol=1e-4)
    assert abs(two_hot.decode(torch.zeros(255)).item()) < 1e-6  # zero-init heads predict ~0


def test_kl_free_bits_clip_and_balancing() -> None:
    torch.manual_seed(0)
    near = torch.log_softmax(torch.randn(5, 4, 32) * 0.01, -2)  # (B, classes, latents)
    prior = near.clone().requires_grad_(True)
    post = near.clone().requires_grad_(True)
    dyn, rep, kl = kl_losses(post, prior, free_nats=1.0)
    assert torch.all(kl < 1.0)
    torch.testing.assert_close(dyn, torch.ones(5))  # clipped below at 1 nat...
    (dyn + rep).sum().backward()
    assert post.grad.abs().max() == 0 and prior.grad.abs().max() == 0  # ...and no gradient

    far_post = torch.log_softmax(torch.randn(5, 4, 32) * 3, -2).requires_grad_(True)
    far_prior = torch.log_softmax(torch.randn(5, 4, 32) * 3, -2).requires_grad_(True)
    dyn, rep, kl = kl_losses(far_post, far_prior, free_nats=1.0)
    expected = (far_post.exp() * (far_post - far_prior)).sum((-2, -1))
    assert torch.all(expected > 1.0)
    torch.testing.assert_close(dyn, expected)
    torch.testing.assert_close(rep, expected)
    dyn.sum().backward()  # L_dyn trains the prior only
    assert far_post.grad is None and far_prior.grad.abs().max() > 0
    torch.testing.assert_close(categorical_kl(far_post, far_post), torch.zeros(5))


def test_lambda_return_hand_computed() -> None:
    reward = torch.tensor([[1.0], [2.0], [3.0]])  # r_1, r_2, r_3
    value = torch.tensor([[10.0], [20.0], [30.0], [40.0]])  # v_0..v_3
    disc = torch.tensor([[0.9], [0.9], [0.0]])  # the state reached at t=3 is terminal
    lam = 0.5
    r2 = 3.0 + 0.0 * (0.5 * 40 + 0.5 * 40)  # R_H = v_H; a terminal cuts the bootstrap
    r1 = 2.0 + 0.9 * (0.5 * 30.0 + 0.5 * r2)
    r0 = 1.0 + 0.9 * (0.5 * 20.0 + 0.5 * r1)
    out = lambda_return(reward, value, disc, lam)
    torch.testing.assert_close(out, torch.tensor([[r0], [r1], [r2]]))
    # λ = 1 is the discounted Monte-Carlo return bootstrapped at the end; λ = 0 is TD(0)
    ones = torch.ones(3, 1)
    mc = lambda_return(ones, value, 0.5 * ones, 1.0)
    torch.testing.assert_close(mc[0], torch.tensor([1 + 0.5 * (1 + 0.5 * (1 + 0.5 * 40.0))]))
    td = lambda_return(ones, value, 0.5 * ones, 0.0)
    torch.testing.assert_close(td[:, 0], 1 + 0.5 * value[1:, 0])
    with pytest.raises(ValueError, match="value"):
        lambda_return(reward, value[:3], disc, lam)


def test_percentile_return_normalizer() -> None:
    norm = ReturnNormalizer(decay=0.99, low=5.0, high=95.0, limit=1.0)
    returns = torch.arange(101, dtype=torch.float32)  # P5 = 5, P95 = 95
    assert norm.update(returns).item() == 1.0  # EMAs from 0: spread 0.9 < limit 1
    torch.testing.assert_close(norm.low, torch.tensor(0.05))
    torch.testing.assert_close(norm.high, torch.tensor(0.95))
    for _ in range(2000):
        scale = norm.update(returns)
    torch.testing.assert_close(scale, torch.tensor(90.0), rtol=1e-3, atol=0)
    small = ReturnNormalizer(0.0, 5.0, 95.0, 1.0)  # decay 0: this batch only
    assert small.update(torch.linspace(0, 0.1, 50)).item() == 1.0  # small spread: not scaled up


# --- networks and replay --------------------------------------------------------------------
def test_rssm_shapes_unimix_and_one_hot() -> None:
    torch.manual_seed(0)
    rssm = RSSM(deter=24, units=16, stoch=32, classes=4, action_dim=3, embed_dim=10, unimix=0.01)
    T, B = 6, 5
    h, z, post, prior = rssm.observe(torch.randn(T, B, 10), torch.randn(T, B, 3))
    assert h.shape == (T, B, 24) and z.shape == (T, B, 128)
    assert post.shape == prior.shape == (T, B, 4, 32)
    torch.testing.assert_close(post.exp().sum(-2), torch.ones(T, B, 32))
    assert post.exp().min() >= 0.01 / 4 - 1e-6  # 1% unimix floor
    onehot = z.detach().view(T, B, 4, 32)
    torch.testing.assert_close(onehot, onehot.round())  # one-hot up to p − sg(p) rounding
    torch.testing.assert_close(onehot.sum(-2), torch.ones(T, B, 32))
    z.sum().backward()  # straight-through: gradients reach the posterior network
    assert rssm.obs_logits.weight.grad.abs().max() > 0
    h0, z0 = rssm.initial_state(7)
    assert h0.shape == (7, 24) and z0.shape == (7, 128)
    model = WorldModel(DreamerConfig(preset="tiny").resolved(), obs_dim=3, action_dim=1)
    assert model.feat_dim == 128 + 32 * 4
    assert model.reward.out.weight.abs().max() == 0  # zero-initialised: predicts exactly 0


def test_sequences_pad_past_episode_end() -> None:
    buffer = EpisodeReplayBuffer(100, obs_dim=1, action_dim=1)
    for episode, length in enumerate((3, 20)):
        buffer.start_episode(np.array([100.0 * episode]))
        for k in range(length):
            terminal = episode == 0 and k == length - 1
            buffer.add(np.array([k]), float(k), terminal, np.array([100.0 * episode + k + 1]))
        buffer.end_episode()
    batch = buffer.sample_sequences(256, 6, np.random.default_rng(0))
    assert batch.obs.shape == (6, 256, 1) and batch.prev_action.shape == (6, 256, 1)
    for b in range(256):
        valid = batch.mask[:, b].astype(bool)
        obs = batch.obs[valid, b, 0]
        assert np.all(np.diff(obs) == 1.0)  # consecutive rows of one episode, never crossing
        assert np.all(batch.mask[~valid, b] == 0) and np.all(batch.obs[~valid, b] == 0)
        assert np.all(valid[: valid.sum()])  # padding only at the end
        known = batch.has_prev[1:, b].astype(bool)
        assert np.all(known == valid[1:])
        step = (obs % 100).astype(int)  # the step index within its episode
        np.testing.assert_array_equal(batch.reward[1:, b][valid[1:]], step[1:] - 1)
        np.testing.assert_array_equal(batch.prev_action[1:, b, 0][valid[1:]], step[1:] - 1)
        assert batch.prev_action[0, b, 0] == 0.0  # each sequence starts from a zero action
        terminal = batch.terminal[valid, b]
        np.testing.assert_array_equal(terminal, (obs == 3.0).astype(np.float32))
    assert batch.terminal.sum() > 0  # the short, terminated episode is replayed


# --- agent ----------------------------------------------------------------------------------
def test_config_validation_and_presets() -> None:
    assert set(PRESETS) == {"tiny", "small", "medium"}
    cfg = DreamerConfig().resolved()
    assert (cfg.preset, cfg.deter, cfg.units, cfg.classes, cfg.stoch) == ("small", 512, 256, 16, 32)
    assert cfg.num_bins == 255 and cfg.discount == 0.997 and cfg.imag_horizon == 15
    assert DreamerConfig(preset="small", deter=256).resolved().deter == 256
    env = pendulum()
    with pytest.raises(ConfigError, match="trian_ratio"):
        DreamerV3(env, trian_ratio=64)
    with pytest.raises(ConfigError, match="train_ratio"):
        DreamerV3(env, train_ratio=-1.0)
    with pytest.raises(ConfigError, match="preset"):
        DreamerV3(env, preset="huge")
    with pytest.raises(TypeError, match="Box"):
        DreamerV3(gym.make("CartPole-v1"))


def test_update_is_finite_and_bf16_runs() -> None:
    env = pendulum()
    agent = DreamerV3(env, **FAST)
    agent.learn(120)
    assert agent.num_updates == 10  # steps 100..120: 21 × 16 / (4 × 8), rounded down
    metrics = agent.update()
    assert all(math.isfinite(v) for v in metrics.values()), metrics
    assert metrics["actor_grad_norm"] > 0
    bf16 = DreamerV3(env, **FAST, bf16=True)
    bf16.learn(102)
    assert all(math.isfinite(v) for v in bf16.update().values())
    assert env.action_space.contains(bf16.act(env.reset(seed=0)[0]))


def test_actor_sees_imagined_states_stop_gradient() -> None:
    """V1's `actor(sg(s))`: the entropy of the actor's imagined actions reaches the actor's
    parameters only, not the dynamics that produced the states it acted on."""
    agent = DreamerV3(pendulum(), **FAST)
    with torch.no_grad():
        h, z = agent.model.rssm.initial_state(4)
    feats, entropy = agent._imagine(h, z)
    rssm = [p for p in agent.model.rssm.parameters() if p.requires_grad]
    grads = torch.autograd.grad(
        entropy.sum(), [*rssm, *agent.actor.parameters()], allow_unused=True
    )
    assert all(g is None or not g.any() for g in grads[: len(rssm)])
    assert any(g is not None and g.any() for g in grads[len(rssm) :])
    assert feats.requires_grad  # the returns still reach the actor through the dynamics


def test_save_load_gives_identical_deterministic_actions(tmp_path) -> None:
    env = pendulum()
    agent = DreamerV3(env, **FAST)
    agent.learn(130)
    agent.save(tmp_path / "ckpt")
    loaded = DreamerV3.load(tmp_path / "ckpt", env, threads=1)
    assert loaded.num_updates == agent.num_updates and loaded.buffer.size == agent.buffer.size
    obs, _ = env.reset(seed=3)
    agent.reset()
    loaded.reset()
    for _ in range(20):  # the recurrent state must carry over identically too
        a, b = agent.act(obs), loaded.act(obs)
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
    for name in ("model", "actor", "critic", "slow_critic"):
        for (key, x), y in zip(
            getattr(agent, name).state_dict().items(),
            getattr(loaded, name).state_dict().values(),
            strict=True,
        ):
            assert torch.equal(x, y), f"{name}/{key}"


def test_resume_continues_the_run(tmp_path) -> None:
    """learn(200) → save → load → learn(400) matches an uninterrupted learn(400) exactly (the
    save falls on an episode boundary, so the env is where the uninterrupted run has it)."""
    slow = {**FAST, "train_ratio": 4.0}  # 0.125 updates per step: the credit is fractional
    straight = DreamerV3(pendulum(), **slow).learn(200)
    straight.save(tmp_path / "half")
    straight.learn(400)
    resumed = DreamerV3.load(tmp_path / "half", pendulum())
    assert resumed.num_timesteps == 200 and resumed.num_updates == 12
    events = []
    resumed.learn(400, callback=lambda agent, event: events.append(event))
    assert resumed.num_timesteps == 400 and [(e.step, e.episode) for e in events] == [(400, 2)]
    assert resumed.num_updates == straight.num_updates == 37  # 301 × 0.125: the credit carried
    assert resumed.buffer.transitions == 400 and resumed.buffer.episodes == 2
    for x, y in zip(straight.actor.parameters(), resumed.actor.parameters(), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    resumed.learn(400)  # already there: nothing happens
    assert resumed.num_timesteps == 400


def test_tampered_or_mismatched_checkpoint_refused(tmp_path) -> None:
    env = pendulum()
    agent = DreamerV3(env, **FAST)
    agent.learn(10)
    path = agent.save(tmp_path / "ckpt")
    tensors = tmp_path / "ckpt.safetensors"
    data = bytearray(tensors.read_bytes())
    data[-5] ^= 0xFF
    tensors.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        DreamerV3.load(path, env)
    agent.save(tmp_path / "good")
    with pytest.raises(TypeError, match="runtime"):
        DreamerV3.load(tmp_path / "good", env, train_ratio=8.0)
    with pytest.raises(ValueError, match="obs/action dims"):
        DreamerV3.load(tmp_path / "good", gym.make("MountainCarContinuous-v0"))


def test_runs_on_hwm_walk() -> None:
    import hwm_envs  # noqa: F401  (registers the ids)

    env = gym.make("HWM-Walk-v0")
    agent = DreamerV3(env, **{**FAST, "prefill_steps": 40})
    agent.learn(48)
    assert agent.num_updates == 4
    assert env.action_space.contains(agent.act(env.reset(seed=0)[0]))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_update() -> None:
    agent = DreamerV3(pendulum(), **{**FAST, "device": "cuda"})
    agent.learn(110)
    assert all(math.isfinite(v) for v in agent.update().values())


# --- learning -------------------------------------------------------------------------------
def test_tiny_learns_pendulum() -> None:
    """The untrained agent scores below -900 (random play about −1200); `tiny` must gain at
    least 300 of return after a short run."""
    env = pendulum()
    agent = DreamerV3(env, preset="tiny", device="cpu", seed=0)
    before = agent.evaluate(pendulum(), episodes=3, seed=1000).mean_return
    started = time.time()
    agent.learn(LEARN_STEPS)
    result = agent.evaluate(pendulum(), episodes=3, seed=1000)
    print(
        f"tiny on Pendulum-v1: {LEARN_STEPS} steps, {agent.num_updates} updates, "
        f"{time.time() - started:.0f} s, eval returns {result.returns} ({before:.0f} before)"
    )
    assert before < -900
    assert result.mean_return > max(-900, before + 300), (before, result.returns)


LEARN_STEPS = 2400  # 500 updates after the 400-step prefill
