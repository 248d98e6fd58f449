"""The robot model: H1 order, ranges, gains, masses, keyframe, sites, primitive collisions."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hwm_envs  # noqa: F401
from hwm_envs.robot import ACTUATOR_NAMES, KEYFRAME_JOINTS


@pytest.fixture(scope="module")
def walk():
    env = gym.make("HWM-Walk-v0")
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


def test_actuators_in_h1_order_with_h1_ranges_and_gains(walk):
    model = walk.model
    assert model.nu == 19
    assert tuple(model.actuator(i).name for i in range(19)) == ACTUATOR_NAMES
    ranges = {
        "left_hip_yaw": (-0.43, 0.43),
        "left_hip_pitch": (-3.14, 2.53),
        "left_knee": (-0.26, 2.05),
        "left_ankle": (-0.87, 0.52),
        "torso": (-2.35, 2.35),
        "left_shoulder_pitch": (-2.87, 2.87),
        "left_shoulder_roll": (-0.34, 3.11),
        "right_shoulder_roll": (-3.11, 0.34),
        "left_shoulder_yaw": (-1.3, 4.45),
        "right_shoulder_yaw": (-4.45, 1.3),
        "left_elbow": (-1.25, 2.61),
    }
    for name, (low, high) in ranges.items():
        np.testing.assert_allclose(model.actuator(name).ctrlrange, [low, high])
        np.testing.assert_allclose(model.joint(name).range, [low, high])
    # (kp, kv, force limit) per class, as HumanoidBench's h1_pos.xml.
    gains = {
        "left_hip_pitch": (200, 5, 200),
        "left_knee": (300, 6, 300),
        "left_ankle": (40, 2, 40),
        "torso": (300, 6, 200),
        "left_shoulder_pitch": (100, 2, 40),
        "left_elbow": (100, 2, 18),
        "right_shoulder_yaw": (100, 2, 18),
    }
    for name, (kp, kv, force) in gains.items():
        act = model.actuator(name)
        assert act.gainprm[0] == kp and act.biasprm[1] == -kp and act.biasprm[2] == -kv
        np.testing.assert_allclose(act.forcerange, [-force, force])
    joint = model.joint("left_knee")
    assert joint.damping[0] == 1.0 and joint.armature[0] == pytest.approx(0.1)


def test_mass_keyframe_and_sites(walk):
    model, data = walk.model, walk.data
    robot_mass = model.body_subtreemass[model.body("pelvis").id]
    assert 45.0 <= robot_mass <= 58.0
    # The keyframe itself, without reset noise.
    walk.set_state(walk.robot.keyframe_qpos(model.nq), np.zeros(model.nv))
    assert data.qpos[2] == pytest.approx(0.98)
    for name, value in KEYFRAME_JOINTS.items():
        assert data.qpos[model.joint(name).qposadr[0]] == pytest.approx(value)
    assert data.site("head").xpos[2] == pytest.approx(1.68, abs=0.03)
    assert model.site_bodyid[model.site("imu").id] == model.body("pelvis").id
    for side in ("left", "right"):
        hand = model.site(f"{side}_hand").id
        assert model.body(model.site_bodyid[hand]).name == f"{side}_elbow_link"
        assert np.linalg.norm(model.site_pos[hand]) == pytest.approx(0.31)
    # Feet rest on the floor in the keyframe (within 5 mm).
    foot_bottoms = [data.geom(f"{side}_heel").xpos[2] - 0.02 for side in ("left", "right")]
    np.testing.assert_allclose(foot_bottoms, 0.0, atol=0.005)


def test_only_primitive_geoms_and_no_self_collision(walk):
    model = walk.model
    primitive = {
        mujoco.mjtGeom.mjGEOM_PLANE,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_BOX,
    }
    assert model.nmesh == 0
    assert all(mujoco.mjtGeom(t) in primitive for t in model.geom_type)
    robot_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    for g in robot_geoms:  # robot geoms never collide with each other
        assert not (model.geom_contype[g] & model.geom_conaffinity).any()


def test_keyframe_action_map_and_humanoidbench_map():
    keyframe = gym.make("HWM-Stand-v0").unwrapped
    hb = gym.make("HWM-Stand-v0", action_map="humanoidbench").unwrapped
    low, high = keyframe.model.actuator_ctrlrange.T
    np.testing.assert_allclose(
        keyframe.robot.action_to_ctrl(np.zeros(19)), keyframe.robot.keyframe_ctrl
    )
    for env in (keyframe, hb):
        np.testing.assert_allclose(env.robot.action_to_ctrl(np.ones(19)), high)
        np.testing.assert_allclose(env.robot.action_to_ctrl(-np.ones(19)), low)
    np.testing.assert_allclose(hb.robot.action_to_ctrl(np.zeros(19)), (low + high) / 2)
    a = np.linspace(-1, 1, 19)
    np.testing.assert_allclose(keyframe.robot.ctrl_to_action(keyframe.robot.action_to_ctrl(a)), a)
    with pytest.raises(ValueError, match="action_map"):
        gym.make("HWM-Stand-v0", action_map="torque")


def test_actions_beyond_the_box_act_as_the_limits():
    """MuJoCo clamps controls to ctrlrange: a = 5 does exactly what a = 1 does."""
    states = []
    for scale in (1.0, 5.0):
        env = gym.make("HWM-Walk-v0")
        env.reset(seed=0)
        action = scale * np.where(np.arange(19) % 2 == 0, -1.0, 1.0).astype(np.float32)
        for _ in range(5):
            env.step(action)
        states.append(env.unwrapped.data.qpos.copy())
    np.testing.assert_array_equal(states[0], states[1])
