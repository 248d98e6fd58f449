"""Reward terms of each task at constructed states, termination, success, targets, predicates."""

import math

import gymnasium as gym
import numpy as np
import pytest

import hwm_envs
from hwm_envs.rewards import tolerance


def standing_state(env, root_velocity=(0.0, 0.0, 0.0), drop=0.0):
    """The keyframe (no noise), optionally lowered by `drop` and moving rigidly."""
    base = env.unwrapped
    qpos = base.robot.keyframe_qpos(base.model.nq)
    qpos[2] -= drop
    qvel = np.zeros(base.model.nv)
    qvel[:3] = root_velocity
    base.data.ctrl[:] = base.robot.keyframe_ctrl  # zero actuator force at the keyframe
    base.set_state(qpos, qvel)
    return base


def test_stand_reward_at_constructed_states():
    env = gym.make("HWM-Stand-v0")
    env.reset(seed=0)
    base = standing_state(env)
    r, terms = base.current_reward()
    assert terms["standing"] == 1.0 and terms["upright"] == 1.0
    assert terms["small_control"] == pytest.approx(1.0)
    assert terms["dont_move"] == pytest.approx(1.0)
    assert r == pytest.approx(1.0)
    # Moving rigidly at 1 m/s along x: dont_move = mean(gaussian(1 / 2), 1).
    base = standing_state(env, root_velocity=(1.0, 0.0, 0.0))
    r, terms = base.current_reward()
    expected = (math.exp(math.log(0.1) * 0.25) + 1.0) / 2
    assert terms["dont_move"] == pytest.approx(expected)
    # Head lowered to 1.38 m: standing is HumanoidBench's gaussian in head height.
    base = standing_state(env, drop=0.3)
    _, terms = base.current_reward()
    assert terms["standing"] == pytest.approx(tolerance(1.38, (1.65, math.inf), 1.65 / 4), abs=1e-3)


@pytest.mark.parametrize("env_id, speed", [("HWM-Walk-v0", 1.0), ("HWM-Run-v0", 5.0)])
def test_walk_and_run_move_term(env_id, speed):
    env = gym.make(env_id)
    env.reset(seed=0)
    for vx in (-1.0, 0.0, 0.5 * speed, speed, 2 * speed):
        base = standing_state(env, root_velocity=(vx, 0.3, 0.0))
        r, terms = base.current_reward()
        move = (5 * min(max(vx / speed, 0.0), 1.0) + 1) / 6
        assert terms["com_velocity_x"] == pytest.approx(vx)
        assert terms["move"] == pytest.approx(move)
        assert r == pytest.approx(move)


def test_reach_reward_terms_and_goal_rel():
    env = gym.make("HWM-Reach-v0")
    env.reset(seed=0)
    base = standing_state(env)
    hand = base.data.site("left_hand").xpos.copy()
    for offset, near, at_goal in (
        ((0.02, 0, 0), 5.0, 10.0),
        ((0.5, 0, 0), 5.0, 0.0),
        ((1.5, 0, 0), 0.0, 0.0),
    ):
        base.task.set_goal(base.data, hand + np.array(offset))
        r, terms = base.current_reward()
        assert terms["upright"] == pytest.approx(5.0)
        assert terms["near_bonus"] == near and terms["goal_bonus"] == at_goal
        assert r == pytest.approx(5.0 + near + at_goal)
        obs = base.current_observation()
        np.testing.assert_allclose(obs[base.obs_layout["goal_rel"]], offset, atol=1e-5)
    base = standing_state(env, root_velocity=(1.0, 0.0, 0.0))
    _, terms = base.current_reward()
    assert terms["velocity_penalty"] == pytest.approx(-1e-4)


def test_reach_goals_come_from_the_seeded_rng_and_the_region():
    goals = []
    for _ in range(2):
        env = gym.make("HWM-Reach-v0", goal_low=(0.7, -0.2, 1.0), goal_high=(0.9, 0.2, 1.3))
        env.reset(seed=3)
        goals.append(env.unwrapped.targets()["goal"])
    np.testing.assert_array_equal(goals[0], goals[1])
    assert np.all(goals[0] >= [0.7, -0.2, 1.0]) and np.all(goals[0] <= [0.9, 0.2, 1.3])
    with pytest.raises(ValueError, match="goal_low"):
        gym.make("HWM-Reach-v0", goal_low=(1, 1, 1), goal_high=(0, 0, 0))


def test_door_initial_reward_terms_match_humanoidbench_form():
    env = gym.make("HWM-Door-v0")
    env.reset(seed=0)
    base = standing_state(env)
    r, terms = base.current_reward()
    assert terms["door_open"] == pytest.approx(0.0, abs=1e-6)
    assert terms["handle"] == pytest.approx(0.1)  # linear, 0.1 at margin = latch angle
    assert terms["passage"] == 0.0
    d = min(
        np.linalg.norm(base.data.site(f"{s}_hand").xpos - base.data.site("handle_grip").xpos)
        for s in ("left", "right")
    )
    assert terms["proximity"] == pytest.approx(tolerance(d, (0, 0.25), 1.0, "linear"))
    expected = 0.1 * 1.0 + 0.05 * 0.1 + 0.05 * terms["proximity"]
    assert r == pytest.approx(expected, abs=1e-6)


def test_door_proximity_height_moves_the_proximity_point_only():
    """A pressing skill trains with the hand drawn above the grip; the near_handle predicate and
    every other term keep measuring to the grip itself."""
    env = gym.make("HWM-Door-v0", proximity_height=0.1)
    env.reset(seed=0)
    base = standing_state(env)
    _, terms = base.current_reward()
    above = base.data.site("handle_grip").xpos + np.array([0.0, 0.0, 0.1])
    d = min(np.linalg.norm(base.data.site(f"{s}_hand").xpos - above) for s in ("left", "right"))
    assert terms["proximity"] == pytest.approx(tolerance(d, (0, 0.25), 1.0, "linear"))
    plain = gym.make("HWM-Door-v0")
    plain.reset(seed=0)
    plain_terms = standing_state(plain).current_reward()[1]
    assert terms["proximity"] != pytest.approx(plain_terms["proximity"])
    assert base.predicates() == standing_state(plain).predicates()
    for bad in (0.6, float("nan")):
        with pytest.raises(ValueError, match="proximity_height"):
            gym.make("HWM-Door-v0", proximity_height=bad)


@pytest.mark.parametrize("env_id", list(hwm_envs.ENV_IDS))
def test_info_has_every_reward_term_and_success_at_episode_end(env_id):
    env = gym.make(env_id, max_episode_steps=5)
    _, info = env.reset(seed=0)
    assert info["instruction"] == env.unwrapped.instruction
    total = 0.0
    for _ in range(5):
        _, reward, terminated, truncated, info = env.step(np.zeros(19, dtype=np.float32))
        total += reward
        assert info["is_success"] is (total >= env.unwrapped.success_bar)
    assert truncated and not terminated and info["is_success"] is False
    assert env.unwrapped.success_bar == env.spec.reward_threshold
    _, terms = env.unwrapped.current_reward()
    assert set(terms) <= set(info)


def test_is_success_turns_true_at_the_step_the_return_reaches_the_bar():
    """Success is the return so far against the bar: false before, true from that step on (a
    bar no 5-step episode reaches cannot show this, so it is set between two steps' returns)."""
    env = gym.make("HWM-Stand-v0", max_episode_steps=5)
    env.reset(seed=0)
    returns = np.cumsum([env.step(np.zeros(19, np.float32))[1] for _ in range(5)])
    assert np.all(np.diff(returns) > 0)
    env.reset(seed=0)
    env.unwrapped.success_bar = float(returns[1] + returns[2]) / 2
    successes = [env.step(np.zeros(19, np.float32))[4]["is_success"] for _ in range(5)]
    assert successes == [False, False, True, True, True]


def test_falling_terminates_stand_and_door_but_not_reach():
    lengths = {}
    for env_id in ("HWM-Stand-v0", "HWM-Door-v0", "HWM-Reach-v0"):
        env = gym.make(env_id, max_episode_steps=400)
        env.reset(seed=0)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(np.zeros(19, dtype=np.float32))
            steps += 1
        lengths[env_id] = (steps, terminated)
    # Holding the keyframe the robot cannot stand passively (nor can HumanoidBench's H1).
    assert lengths["HWM-Stand-v0"][1] and lengths["HWM-Stand-v0"][0] < 400
    assert lengths["HWM-Door-v0"][1] and lengths["HWM-Door-v0"][0] < 400
    assert lengths["HWM-Reach-v0"] == (400, False)


def test_door_targets_predicates_and_handle_rel():
    env = gym.make("HWM-Door-v0")
    env.reset(seed=0)
    base = env.unwrapped
    targets, predicates = base.targets(), base.predicates()
    assert set(targets) == {"door_handle", "doorway"}
    assert set(predicates) == {
        "upright",
        "near_handle",
        "handle_turned",
        "door_ajar",
        "door_open",
        "passed_door",
    }
    assert predicates["upright"] and not predicates["handle_turned"] and not predicates["door_ajar"]
    assert not predicates["door_open"] and not predicates["passed_door"]
    assert base.target_parts == {"door_handle": "handle_rel"}
    obs = base.current_observation()
    rel = targets["door_handle"] - base.data.site("left_hand").xpos
    # The pelvis faces +x at reset (up to the reset noise), so heading frame ~ world frame.
    np.testing.assert_allclose(obs[base.obs_layout["handle_rel"]], rel, atol=0.03)
    assert 0.6 < targets["door_handle"][0] < 0.8 and 1.0 <= targets["door_handle"][2] <= 1.3


def test_door_latch_holds_until_the_handle_is_turned():
    """A 300 N push on the door panel: held shut by the latch with the handle at rest, opens
    with the handle pressed past the latch angle; once ajar it stays unlatched with the lever let
    go (`door_ajar`), until it swings shut."""

    def push(handle_torque: float, release_steps: int = 0) -> tuple[float, float]:
        env = gym.make("HWM-Door-v0")
        env.reset(seed=0)
        base = env.unwrapped
        door = base.model.body("door").id
        handle = base.model.joint("door_handle_hinge").dofadr[0]
        for _ in range(100):
            base.data.xfrc_applied[door, :3] = [300.0, 0.0, 0.0]
            base.data.qfrc_applied[handle] = handle_torque
            env.step(np.zeros(19, dtype=np.float32))
        if release_steps:
            assert base.predicates()["door_ajar"] and base.predicates()["handle_turned"]
        for _ in range(release_steps):  # the lever springs back; the door swings toward shut
            base.data.xfrc_applied[door, :3] = 0.0
            base.data.qfrc_applied[handle] = 0.0
            env.step(np.zeros(19, dtype=np.float32))
            if base.task.door_angle(base.data) >= 0.1:
                assert not base.task.latched(base.data)
        return base.task.door_angle(base.data), base.task.handle_angle(base.data)

    shut, handle_at_rest = push(0.0)
    assert handle_at_rest < 0.1 and shut < 0.02
    half_turned, handle_half = push(1.0)  # 1 N m against the 2 N m/rad spring: 0.5 rad
    assert 0.3 < handle_half < 0.75 and half_turned < 0.02
    opened, handle_turned = push(3.0)
    assert handle_turned > 0.75 and opened > 0.5
    _, handle_released = push(3.0, release_steps=30)
    assert handle_released < 0.75
