"""The HWM H1 robot: joints, actuators, keyframe, action mapping and proprioception.

The robot is data (`assets/h1.xml`) plus this thin accessor; tasks never index MuJoCo arrays by
hand. Everything here is per-instance state derived from the compiled model, so two envs in one
process never share mutable globals.
"""

from __future__ import annotations

import mujoco
import numpy as np

# H1 actuator order: per leg hip yaw, hip roll, hip pitch, knee, ankle; torso; per arm shoulder
# pitch, roll, yaw, elbow.
ACTUATOR_NAMES: tuple[str, ...] = (
    "left_hip_yaw",
    "left_hip_roll",
    "left_hip_pitch",
    "left_knee",
    "left_ankle",
    "right_hip_yaw",
    "right_hip_roll",
    "right_hip_pitch",
    "right_knee",
    "right_ankle",
    "torso",
    "left_shoulder_pitch",
    "left_shoulder_roll",
    "left_shoulder_yaw",
    "left_elbow",
    "right_shoulder_pitch",
    "right_shoulder_roll",
    "right_shoulder_yaw",
    "right_elbow",
)

# HumanoidBench's h1 keyframe: pelvis at 0.98 m, hips -0.4, knees 0.8, ankles -0.4, the rest 0.
KEYFRAME_PELVIS_HEIGHT = 0.98
KEYFRAME_JOINTS: dict[str, float] = {
    "left_hip_pitch": -0.4,
    "left_knee": 0.8,
    "left_ankle": -0.4,
    "right_hip_pitch": -0.4,
    "right_knee": 0.8,
    "right_ankle": -0.4,
}

ACTION_MAPS = ("keyframe", "humanoidbench")

# Sizes of the proprioceptive vector, in order (see `Robot.proprio`).
PROPRIO_PARTS: tuple[tuple[str, int], ...] = (
    ("pelvis_height", 1),
    ("pelvis_quat", 4),
    ("joint_pos", 19),
    ("root_linvel_local", 3),
    ("root_angvel_local", 3),
    ("joint_vel", 19),
)
PROPRIO_SIZE = sum(size for _, size in PROPRIO_PARTS)


class Robot:
    """Index bookkeeping and fast accessors for the H1-like robot inside a compiled scene."""

    def __init__(self, model: mujoco.MjModel, action_map: str = "keyframe") -> None:
        if action_map not in ACTION_MAPS:
            raise ValueError(f"action_map must be one of {ACTION_MAPS}, got {action_map!r}")
        self.model = model
        self.action_map = action_map
        self.actuator_ids = np.array([model.actuator(n).id for n in ACTUATOR_NAMES])
        if model.nu != len(ACTUATOR_NAMES) or not np.array_equal(self.actuator_ids, np.arange(19)):
            raise ValueError("the scene must hold exactly the robot's 19 actuators, in H1 order")
        joint_ids = model.actuator_trnid[self.actuator_ids, 0]
        # The robot's free joint comes first and its 19 hinges follow in actuator order, so the
        # joints are the contiguous ranges qpos[7:26] and qvel[6:25] (slices are cheap to read).
        if not (
            np.array_equal(model.jnt_qposadr[joint_ids], np.arange(7, 26))
            and np.array_equal(model.jnt_dofadr[joint_ids], np.arange(6, 25))
        ):
            raise ValueError("the robot's free joint and hinges must come first, in H1 order")
        self.joint_qpos = slice(7, 26)
        self.joint_qvel = slice(6, 25)
        self.nq_robot = 7 + len(ACTUATOR_NAMES)
        self.nv_robot = 6 + len(ACTUATOR_NAMES)
        self.pelvis_id = model.body("pelvis").id
        self.torso_id = model.body("torso_link").id
        self.head_site = model.site("head").id
        self.imu_site = model.site("imu").id
        self.hand_sites = (model.site("left_hand").id, model.site("right_hand").id)
        self.ctrl_low = model.actuator_ctrlrange[:, 0].copy()
        self.ctrl_high = model.actuator_ctrlrange[:, 1].copy()
        self.keyframe_ctrl = np.zeros(19)
        for name, value in KEYFRAME_JOINTS.items():
            self.keyframe_ctrl[ACTUATOR_NAMES.index(name)] = value
        # Piecewise-linear map around the keyframe: a = 0 -> keyframe, a = -1/+1 -> the limits.
        if action_map == "keyframe":
            self._centre = self.keyframe_ctrl
            self._scale_neg = self.keyframe_ctrl - self.ctrl_low
            self._scale_pos = self.ctrl_high - self.keyframe_ctrl
        else:  # HumanoidBench: ctrl = low + (a + 1) / 2 * (high - low).
            self._centre = (self.ctrl_low + self.ctrl_high) / 2
            self._scale_neg = self._scale_pos = (self.ctrl_high - self.ctrl_low) / 2

    def keyframe_qpos(self, nq: int) -> np.ndarray:
        """The standing keyframe as a full qpos of length `nq` (task joints left at 0)."""
        qpos = np.zeros(nq)
        qpos[2] = KEYFRAME_PELVIS_HEIGHT
        qpos[3] = 1.0
        qpos[self.joint_qpos] = self.keyframe_ctrl
        return qpos

    def action_to_ctrl(self, action: np.ndarray) -> np.ndarray:
        """Maps a validated action to position targets; +-1 are the joint limits.

        Actions outside [-1, 1] map beyond the limits, where MuJoCo clamps the control to the
        actuator's ctrlrange: the same as clipping the action, without the cost of doing it.
        """
        return self._centre + action * np.where(action < 0.0, self._scale_neg, self._scale_pos)

    def ctrl_to_action(self, ctrl: np.ndarray) -> np.ndarray:
        """Inverse of `action_to_ctrl` (used e.g. to hold a pose)."""
        delta = np.asarray(ctrl, dtype=np.float64) - self._centre
        return np.clip(delta / np.where(delta < 0, self._scale_neg, self._scale_pos), -1.0, 1.0)

    def proprio(self, data: mujoco.MjData) -> np.ndarray:
        """The 49-d proprioceptive state (no global x/y position), float32.

        Layout: pelvis height, pelvis quaternion (w, x, y, z), joint positions, root linear and
        angular velocity in the pelvis frame, joint velocities. Height, quaternion and joints
        are the contiguous qpos[2:26]; angular and joint velocities the contiguous qvel[3:25].
        """
        qvel = data.qvel
        rot = data.xmat[self.pelvis_id].reshape(3, 3)
        # The free joint's linear velocity is in the world frame, its angular one in the body's.
        return np.concatenate((data.qpos[2:26], rot.T @ qvel[0:3], qvel[3:25]), dtype=np.float32)

    def head_height(self, data: mujoco.MjData) -> float:
        return float(data.site_xpos[self.head_site, 2])

    def torso_upright(self, data: mujoco.MjData) -> float:
        """z component of the torso's z axis: 1 upright, -1 upside down."""
        return float(data.xmat[self.torso_id, 8])

    def pelvis_upright(self, data: mujoco.MjData) -> float:
        return float(data.xmat[self.pelvis_id, 8])

    def pelvis_height(self, data: mujoco.MjData) -> float:
        return float(data.qpos[2])

    def com_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """Whole-robot centre-of-mass velocity in the world frame (HumanoidBench's `com_vel`).

        Needs `data.subtree_linvel`, which `HWMEnv` computes once per env step.
        """
        return data.subtree_linvel[self.pelvis_id]

    def heading_rotation(self, data: mujoco.MjData) -> np.ndarray:
        """2x2 rotation from the world xy plane into the pelvis heading (yaw-only) frame."""
        rot = data.xmat[self.pelvis_id]
        yaw = np.arctan2(rot[3], rot[0])
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, s], [-s, c]])

    def to_heading_frame(self, data: mujoco.MjData, vector: np.ndarray) -> np.ndarray:
        """A world-frame 3-vector expressed in the pelvis heading frame (z stays world up)."""
        out = np.empty(3)
        out[:2] = self.heading_rotation(data) @ vector[:2]
        out[2] = vector[2]
        return out

    def hand_position(self, data: mujoco.MjData, side: int = 0) -> np.ndarray:
        """World position of the left (0) or right (1) hand site."""
        return data.site_xpos[self.hand_sites[side]]
