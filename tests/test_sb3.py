"""The SB3 agents: the protocol, checkpoints without pickle, learning, and the zoo configs."""

import inspect
import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import stable_baselines3
import yaml

import hwm_envs
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.common.config import ConfigError
from hwm_agents.sb3 import SB3PPO, SB3SAC, SB3PPOConfig, SB3SACConfig, sb3_config_for
from hwm_agents.sb3.config import agent_config_path
from hwm_agents.sb3.rl_zoo import RL_ZOO_KEYS, parse_python_kwargs, rl_zoo_entry, rl_zoo_path

SMALL = {"device": "cpu", "threads": 1}
SMALL_SAC = {**SMALL, "net_arch": (32, 32), "batch_size": 32, "learning_starts": 50}
SMALL_PPO = {**SMALL, "net_arch": (32, 32), "n_steps": 64, "batch_size": 32, "n_epochs": 2}


class TargetEnv(gym.Env):
    """Five steps; each shows a target t ~ U(−1, 1) (observed as `scale`·t) and pays −|a − 2t|
    for action a in [−2, 2] (bounds other than [−1, 1]); success when the return beats `bar`."""

    action_space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)

    def __init__(self, bar: float = -1.0, horizon: int = 5, scale: float = 1.0) -> None:
        self.bar, self.horizon, self.scale = bar, horizon, scale
        self.observation_space = gym.spaces.Box(-scale, scale, (1,), np.float32)

    def _draw(self) -> float:
        # beta(1, 1) is uniform; drawn another way than Box.sample's uniform, so an agent whose
        # action space shares the env's seed does not replay the targets with its random actions.
        return 2.0 * float(self.np_random.beta(1.0, 1.0)) - 1.0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.total = 0, 0.0
        self.target = self._draw()
        return np.array([self.scale * self.target], np.float32), {}

    def step(self, action):
        reward = -abs(float(action[0]) - 2.0 * self.target)
        self.t += 1
        self.total += reward
        self.target = self._draw()
        done = self.t >= self.horizon
        info = {"is_success": self.total > self.bar} if done else {}
        return np.array([self.scale * self.target], np.float32), reward, False, done, info


def probe_observations(env: gym.Env, n: int = 16) -> np.ndarray:
    low = np.maximum(env.observation_space.low, -3.0)
    high = np.minimum(env.observation_space.high, 3.0)
    return np.random.default_rng(0).uniform(low, high, (n, *low.shape)).astype(np.float32)


# --- the zoo's configs ------------------------------------------------------------------------
RL_ZOO_ALGO = {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}
CONFIG_CLASS = {"ppo": SB3PPOConfig, "sac": SB3SACConfig}


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_rl_zoo_entries_parse_and_use_only_keys_rl_zoo_accepts(algo):
    entries = yaml.safe_load(rl_zoo_path(algo).read_text())
    assert set(entries) == set(hwm_envs.ENV_IDS)
    constructor = set(inspect.signature(RL_ZOO_ALGO[algo].__init__).parameters)
    # Our configs' SB3 keys must be real constructor arguments: rl-zoo passes them through.
    assert set(CONFIG_CLASS[algo].SB3_KEYS) <= constructor
    accepted = set(RL_ZOO_KEYS) | set(CONFIG_CLASS[algo].SB3_KEYS)
    for env_id, entry in entries.items():
        assert set(entry) <= accepted, (env_id, set(entry) - accepted)
        assert entry["policy"] == "MlpPolicy"
        assert isinstance(entry["n_timesteps"], float) and entry["n_timesteps"] >= 1e6
        assert isinstance(entry["learning_rate"], float)  # "3e-5" would load as a string
        kwargs = parse_python_kwargs(entry["policy_kwargs"])
        assert isinstance(kwargs, dict) and set(kwargs) <= set(
            inspect.signature(RL_ZOO_ALGO[algo].policy_aliases["MlpPolicy"].__init__).parameters
        )
        assert isinstance(entry["normalize"], bool) or isinstance(
            parse_python_kwargs(entry["normalize"]), dict
        )


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_rl_zoo_entries_say_what_our_agent_configs_say(algo):
    entries = yaml.safe_load(rl_zoo_path(algo).read_text())
    for env_id, entry in entries.items():
        expected = rl_zoo_entry(sb3_config_for(algo, env_id), entry["n_timesteps"])
        assert set(entry) == set(expected), env_id
        for key in expected:
            if key == "policy_kwargs":
                assert parse_python_kwargs(entry[key]) == parse_python_kwargs(expected[key])
            else:
                assert entry[key] == expected[key], (env_id, key)


def test_restricted_kwargs_parser_refuses_code():
    assert parse_python_kwargs("dict(net_arch=dict(pi=[64], vf=[32]), log_std_init=-2)") == {
        "net_arch": {"pi": [64], "vf": [32]},
        "log_std_init": -2,
    }
    for text in (
        "__import__('os').system('true')",
        "dict(a=open('x'))",
        "nn.Module",
        "dict(a=nn.Linear)",
        "[1, 2]",
        "dict(**{'a': 1})",
        "dict(a=().__class__)",
    ):
        with pytest.raises(ValueError):
            parse_python_kwargs(text)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_agent_configs_build_agents_for_every_task(algo):
    sections = yaml.safe_load(agent_config_path(algo).read_text())
    assert set(sections) == {"default"} | {task for task, _ in hwm_envs.ENV_IDS.values()}
    cls = {"ppo": SB3PPO, "sac": SB3SAC}[algo]
    for env_id in hwm_envs.ENV_IDS:
        config = sb3_config_for(algo, env_id, {"device": "cpu"})
        assert config == sb3_config_for(algo, hwm_envs.ENV_IDS[env_id][0], ["device=cpu"])
        env = gym.make(env_id)
        agent = cls(env, config)
        obs, _ = env.reset(seed=0)
        action = agent.act(obs)
        assert action.shape == env.action_space.shape
        assert env.action_space.contains(action)
        assert agent.vec_env.num_envs == config.n_envs
        env.close()


def test_sb3_config_for_refuses_bad_input():
    with pytest.raises(ValueError, match="algo"):
        sb3_config_for("td3", "walk")
    with pytest.raises(ValueError, match="unknown task"):
        sb3_config_for("ppo", "fly")
    with pytest.raises(ConfigError, match="did you mean learning_rate"):
        sb3_config_for("ppo", "walk", {"learnig_rate": 1e-3})


# --- construction and validation --------------------------------------------------------------
def test_configs_validate_values():
    with pytest.raises(ConfigError, match="batch_size 64 exceeds"):
        SB3PPO(TargetEnv(), n_steps=16, batch_size=64, **SMALL)
    with pytest.raises(ConfigError, match="gamma"):
        SB3SAC(TargetEnv(), gamma=1.5, **SMALL)
    with pytest.raises(ConfigError, match="ent_coef"):
        SB3SAC(TargetEnv(), ent_coef="automatic", **SMALL)
    with pytest.raises(ConfigError, match="expected an integer"):
        SB3PPO(TargetEnv(), n_steps=64.0, **SMALL)
    with pytest.raises(TypeError, match="SB3PPOConfig"):
        SB3PPO(TargetEnv(), SB3SACConfig())
    with pytest.raises(ValueError, match=r"env\.spec"):
        SB3PPO(TargetEnv(), n_envs=2, **SMALL_PPO)
    with pytest.raises(TypeError, match="Box action space"):
        SB3PPO(gym.make("CartPole-v1"), **SMALL_PPO)
    agent = SB3SAC(TargetEnv(), **SMALL_SAC)
    with pytest.raises(ValueError, match="shape"):
        agent.act(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="NaN"):
        agent.act(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match="total_steps"):
        agent.learn(-1)


# --- checkpoints ------------------------------------------------------------------------------
def test_ppo_save_load_gives_identical_actions_and_resumes(tmp_path):
    env = gym.make("Pendulum-v1")
    agent = SB3PPO(env, normalize=True, n_envs=2, **SMALL_PPO)
    agent.learn(512, log_dir=tmp_path)
    assert agent.num_timesteps == 512 and agent.normalizer.obs_rms.count > 512
    path = agent.save(tmp_path / "ppo")
    assert path.suffix == ".json" and json.loads(path.read_text())["meta"]["kind"] == "sb3-ppo"
    loaded = SB3PPO.load(path, gym.make("Pendulum-v1"))
    assert loaded.num_timesteps == 512 and loaded.num_episodes == agent.num_episodes == 2
    np.testing.assert_array_equal(loaded.normalizer.obs_rms.var, agent.normalizer.obs_rms.var)
    for obs in probe_observations(env):
        np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))
        assert env.action_space.contains(loaded.act(obs, deterministic=False))  # clipped
    old = agent.model.policy.optimizer.state_dict()["state"][0]["exp_avg"]
    new = loaded.model.policy.optimizer.state_dict()["state"][0]["exp_avg"]
    np.testing.assert_array_equal(old.numpy(), new.numpy())
    loaded.learn(1024, log_dir=tmp_path)  # continues to 1024 in all, not 1024 more
    assert loaded.num_timesteps == 1024
    rows = (tmp_path / "train.csv").read_text().splitlines()
    episodes = [int(r.split(",")[1]) for r in rows[1:]]
    # Each run: each of the 2 envs finished one 200-step episode (loading starts new ones).
    assert episodes == [1, 2, 3, 4]
    loaded.learn(100)  # already past it: nothing happens
    assert loaded.num_timesteps == 1024


def test_sac_save_load_gives_identical_actions_and_keeps_buffer(tmp_path):
    env = gym.make("Pendulum-v1")
    agent = SB3SAC(env, **SMALL_SAC)
    agent.learn(300)
    path = agent.save(tmp_path / "sac")
    loaded = SB3SAC.load(path, gym.make("Pendulum-v1"), device="cpu")
    assert loaded.num_timesteps == 300
    for obs in probe_observations(env):
        np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))
    for name in ("critic_target", "critic"):
        for a, b in zip(
            getattr(agent.model, name).parameters(),
            getattr(loaded.model, name).parameters(),
            strict=True,
        ):
            np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())
    log_ent_coef = float(agent.model.log_ent_coef.detach())
    assert float(loaded.model.log_ent_coef.detach()) == log_ent_coef != 0.0
    old, new = agent.model.replay_buffer, loaded.model.replay_buffer
    assert new.pos == old.pos == 300
    np.testing.assert_array_equal(new.observations[:300], old.observations[:300])
    np.testing.assert_array_equal(new.rewards[:300], old.rewards[:300])
    loaded.learn(400)
    assert loaded.num_timesteps == 400 and loaded.model.replay_buffer.pos == 400
    # Without the buffer: updates wait for `learning_starts` fresh transitions.
    small = SB3SAC.load(agent.save(tmp_path / "small", include_buffer=False), env)
    assert small.model.replay_buffer.pos == 0
    assert small.model.learning_starts == 300 + SMALL_SAC["learning_starts"]
    # ... and the trained policy acts meanwhile, not uniformly random actions
    randoms = []
    sample = small.model.action_space.sample
    small.model.action_space.sample = lambda: randoms.append(1) or sample()
    small.learn(330)
    assert small.num_timesteps == 330 and randoms == [] and small.model.replay_buffer.pos == 30
    assert (tmp_path / "small.safetensors").stat().st_size < (
        tmp_path / "sac.safetensors"
    ).stat().st_size


def test_tampered_or_mismatched_checkpoints_are_refused(tmp_path):
    agent = SB3SAC(gym.make("Pendulum-v1"), **SMALL_SAC)
    path = agent.save(tmp_path / "sac")
    with pytest.raises(ValueError, match="'sb3-sac' checkpoint, not 'sb3-ppo'"):
        SB3PPO.load(path, gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="obs/action dims"):
        SB3SAC.load(path, gym.make("MountainCarContinuous-v0"))  # obs 2, not 3
    one = np.float32(1.0)
    rescaled = gym.wrappers.RescaleAction(gym.make("Pendulum-v1"), -one, one)
    with pytest.raises(ValueError, match="actions in"):
        SB3SAC.load(path, rescaled)
    with pytest.raises(TypeError, match="runtime options"):
        SB3SAC.load(path, gym.make("Pendulum-v1"), learning_rate=1.0)
    record = json.loads(path.read_text())
    del record["meta"]["optimizers"]
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(record))
    with pytest.raises(CheckpointError, match="lacks"):
        SB3SAC.load(edited, gym.make("Pendulum-v1"))
    tensors = tmp_path / "sac.safetensors"
    data = bytearray(tensors.read_bytes())
    data[-5] ^= 0xFF
    tensors.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        SB3SAC.load(path, gym.make("Pendulum-v1"))


# --- evaluation and the learning callback -----------------------------------------------------
def test_evaluate_reports_returns_lengths_and_successes():
    agent = SB3PPO(TargetEnv(), **SMALL_PPO)
    manual = []
    for k in range(6):
        env = TargetEnv()
        obs, _ = env.reset(seed=3 + k)
        total, steps, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs))
            total, steps, done = total + reward, steps + 1, terminated or truncated
        manual.append(total)
    bar = float(np.median(manual))  # some episodes succeed, some do not
    result = agent.evaluate(TargetEnv(bar=bar), episodes=6, seed=3)
    assert result.returns == pytest.approx(manual)
    assert result.lengths == (5,) * 6
    assert result.successes == tuple(r > bar for r in manual)
    assert 0 < result.success_rate < 1
    assert agent.evaluate(TargetEnv(bar=bar), episodes=6, seed=3) == result  # seeded
    assert agent.evaluate(TargetEnv(), episodes=6, seed=4).returns != result.returns


def test_callback_sees_each_episode_and_can_stop_learning(tmp_path):
    events = []

    def stop_after_three(agent, event):
        events.append(event)
        return event.episode < 3

    agent = SB3SAC(TargetEnv(), **SMALL_SAC)
    agent.learn(1000, callback=stop_after_three, log_dir=tmp_path)
    assert [e.episode for e in events] == [1, 2, 3]
    assert [e.step for e in events] == [5, 10, 15] and agent.num_timesteps == 15
    assert all(e.episode_length == 5 and e.episode_return < 0 for e in events)
    rows = (tmp_path / "train.csv").read_text().splitlines()
    assert rows[0].startswith("step,episode,return,length,wall_s,actor_loss")
    assert len(rows) == 4
    agent.learn(100, callback=lambda a, e: events.append(e))
    assert agent.num_timesteps == 100 and events[-1].episode == 20
    assert math.isfinite(events[-1].metrics["critic_loss"])  # updates began at step 50


# --- learning ---------------------------------------------------------------------------------
def test_sac_learns_pendulum():
    """Random play scores about −1200 on Pendulum; SAC swings up within a few thousand steps."""
    agent = SB3SAC(
        gym.make("Pendulum-v1"),
        learning_rate=1e-3,
        learning_starts=200,
        batch_size=64,
        net_arch=(64, 64),
        seed=0,
        **SMALL,
    )
    before = agent.evaluate(gym.make("Pendulum-v1"), episodes=5, seed=100).mean_return
    agent.learn(4500)
    after = agent.evaluate(gym.make("Pendulum-v1"), episodes=5, seed=100).mean_return
    assert before < -900
    assert after > -700, f"SAC reached {after:.0f} after 4500 steps (before: {before:.0f})"


def test_ppo_learns_target_with_normalization():
    """Acting 0 scores −5 on TargetEnv and random play about −6.7; the optimum is 0. The
    observations are scaled by 5 and normalized in training: `act` must apply the statistics
    learning used, or the evaluation after learning misses the targets."""
    agent = SB3PPO(
        TargetEnv(scale=5.0),
        normalize=True,
        n_steps=256,
        batch_size=64,
        learning_rate=3e-3,
        gamma=0.5,
        seed=0,
        **SMALL,
    )
    before = agent.evaluate(TargetEnv(scale=5.0), episodes=20, seed=100).mean_return
    agent.learn(4096)
    after = agent.evaluate(TargetEnv(scale=5.0), episodes=20, seed=100).mean_return
    assert before < -4.0
    assert after > -1.0, f"PPO reached {after:.2f} (before: {before:.2f})"


def test_a_budget_between_two_rollouts_says_what_will_run():
    agent = SB3PPO(gym.make("Pendulum-v1"), **{**SMALL, "n_steps": 64, "batch_size": 32})
    with pytest.warns(UserWarning, match="collects 64 env steps at a time: 100 more asked, 128"):
        agent.learn(100)
    assert agent.num_timesteps == 128
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        agent.learn(192)  # a whole rollout more: no warning
        agent.learn(200)  # said once per agent: a job calls learn() at every evaluation
    assert agent.num_timesteps == 256
