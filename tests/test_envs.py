"""The Gymnasium contract: registration, checkers, determinism, bad input, rendering, make_vec."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hwm_envs

ENV_IDS = list(hwm_envs.ENV_IDS)
OBS_SIZES = {
    "HWM-Stand-v0": 49,
    "HWM-Walk-v0": 49,
    "HWM-Run-v0": 49,
    "HWM-Reach-v0": 52,
    "HWM-Door-v0": 56,
}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers_pass(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=False)
    assert env.spec.max_episode_steps == 1000
    assert env.spec.reward_threshold == env.unwrapped.success_bar
    assert env.unwrapped.dt == pytest.approx(0.02) and env.unwrapped.frame_skip == 10
    assert env.unwrapped.model.opt.timestep == pytest.approx(0.002)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_layout_is_published_and_float32(env_id):
    env = gym.make(f"hwm_envs:{env_id}")  # also reachable without importing hwm_envs
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.obs_layout
    assert obs.dtype == np.float32 and obs.shape == (OBS_SIZES[env_id],)
    assert next(iter(layout)) == "proprio" and layout["proprio"] == slice(0, 49)
    assert sum(s.stop - s.start for s in layout.values()) == obs.shape[0]
    proprio = obs[layout["proprio"]]
    assert proprio[0] == pytest.approx(0.98, abs=0.02)  # pelvis height, no global x/y


def test_success_bars():
    bars = {e: gym.make(e).unwrapped.success_bar for e in ENV_IDS}
    assert bars == {
        "HWM-Stand-v0": 800,
        "HWM-Walk-v0": 700,
        "HWM-Run-v0": 700,
        "HWM-Reach-v0": 12000,
        "HWM-Door-v0": 600,
    }


@pytest.mark.parametrize("env_id", ["HWM-Walk-v0", "HWM-Door-v0"])
def test_same_seed_and_actions_give_identical_trajectories(env_id):
    actions = np.random.default_rng(1).uniform(-1, 1, (60, 19)).astype(np.float32)

    def rollout(seed):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, reward, terminated, _, _ = env.step(a)
            out.append(np.append(obs, reward))
            if terminated:
                break
        return np.concatenate(out)

    first, second, other = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(first, second)
    assert first.shape != other.shape or not np.array_equal(first, other)


def test_reset_noise_does_not_touch_global_rng():
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    env = gym.make("HWM-Reach-v0")
    env.reset(seed=0)
    env.step(np.zeros(19, dtype=np.float32))
    assert np.random.rand() == expected


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros(18), "shape"),
        (np.zeros((1, 19)), "shape"),
        (np.full(19, np.nan), "NaN or inf"),
        (np.r_[np.zeros(18), np.inf], "NaN or inf"),
    ],
)
def test_bad_actions_raise_and_leave_the_state_untouched(bad, message):
    env = gym.make("HWM-Walk-v0")
    env.reset(seed=0)
    env.step(np.zeros(19, dtype=np.float32))
    data = env.unwrapped.data
    before = (data.qpos.copy(), data.qvel.copy(), data.ctrl.copy(), data.time)
    with pytest.raises(ValueError, match=message):
        env.step(bad)
    np.testing.assert_array_equal(data.qpos, before[0])
    np.testing.assert_array_equal(data.qvel, before[1])
    np.testing.assert_array_equal(data.ctrl, before[2])
    assert data.time == before[3]


def test_unknown_keyword_arguments_raise_type_error():
    with pytest.raises(TypeError, match="colour"):
        gym.make("HWM-Walk-v0", colour="red")
    with pytest.raises(TypeError, match="move_speed"):
        gym.make("HWM-Door-v0", move_speed=2.0)  # a walk keyword is not a door keyword
    walk = gym.make("HWM-Walk-v0", move_speed=2.0)  # task keywords pass through
    assert walk.unwrapped.task.move_speed == 2.0
    with pytest.raises(ValueError, match="instruction_mode"):
        gym.make("HWM-Walk-v0", instruction_mode="random")
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("HWM-Walk-v0", render_mode="human")
    for noise in (-0.1, np.inf, np.nan):
        with pytest.raises(ValueError, match="reset_noise_scale must be finite"):
            gym.make("HWM-Walk-v0", reset_noise_scale=noise)
    with pytest.raises(ValueError, match="width must be a positive int"):
        gym.make("HWM-Walk-v0", width=0)


def test_physics_blow_up_ends_the_episode_with_a_finite_observation():
    env = gym.make("HWM-Walk-v0")
    env.reset(seed=0)
    env.unwrapped.data.qvel[:] = 1e12  # beyond MuJoCo's 1e10 sanity bound
    obs, reward, terminated, truncated, info = env.step(np.zeros(19, dtype=np.float32))
    assert terminated and not truncated
    assert "physics_error" in info and "BADQVEL" in info["physics_error"]
    assert np.all(np.isfinite(obs)) and reward == 0.0
    obs, _ = env.reset(seed=0)  # and the env is usable again
    _, _, terminated, _, info = env.step(np.zeros(19, dtype=np.float32))
    assert not terminated
    assert "physics_error" not in info


def test_no_renderer_without_render_mode_and_a_real_frame_with_rgb_array():
    env = gym.make("HWM-Walk-v0")
    env.reset(seed=0)
    assert env.unwrapped.mujoco_renderer is None
    env = gym.make("HWM-Door-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    env.step(np.zeros(19, dtype=np.float32))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank frame
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("HWM-Walk-v0", num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 49)
    for _ in range(3):
        obs, reward, terminated, _, info = envs.step(np.zeros((2, 19), np.float32))
    assert reward.shape == (2,) and np.all(np.isfinite(obs)) and not terminated.any()
    assert len(info["instruction"]) == 2
    # Different seeds per sub-env give different noise.
    assert not np.array_equal(obs[0], obs[1])
    envs.close()
