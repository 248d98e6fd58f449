"""HWM-Door: press the lever, push the door open and walk through (HumanoidBench `door`, pushed).

HumanoidBench's door is a pull door opened with dexterous hands; our robot has no fingers, so the
door opens away from the robot once its lever handle is pressed down past the latch angle. The
reward keeps HumanoidBench's terms and weights (see `Door.reward`).
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from hwm_envs import rewards
from hwm_envs.robot import Robot
from hwm_envs.tasks.base import Task, upright_predicate
from hwm_envs.validation import check_real

# Where the robot must get to: HumanoidBench's passage term is full at imu x >= 1.2 m.
PASSAGE_X = 1.2


class Door(Task):
    """r = 0.1 stand*small_control + 0.45 door_open + 0.05 handle + 0.05 proximity + 0.35 passage.

    - stand = standing * upright (upright margin 0.9, as HumanoidBench's door);
    - door_open = min(1, q_d |q_d|), q_d the door hinge angle in rad;
    - handle = tolerance(q_h, (latch_angle, 2), margin=latch_angle, linear), q_h the handle angle;
    - proximity = tolerance(min hand-to-handle distance, (0, 0.25), margin=1, linear), measured
      to a point `proximity_height` above the grip (default 0: the grip itself; a pressing skill
      trains with the hand drawn above the lever, whence it can push it down);
    - passage = tolerance(imu_x, (1.2, inf), margin=1, linear, value_at_margin=0).
    The episode ends when the pelvis drops below `termination_height`.
    """

    name = "door"
    scene = "door.xml"
    success_bar = 600.0
    obs_parts = (("door", 4), ("handle_rel", 3))
    target_parts: ClassVar[dict[str, str]] = {"door_handle": "handle_rel"}

    def __init__(
        self,
        latch_angle: float = 0.75,
        stand_weight: float = 0.1,
        door_open_weight: float = 0.45,
        handle_weight: float = 0.05,
        proximity_weight: float = 0.05,
        passage_weight: float = 0.35,
        termination_height: float = 0.58,
        door_open_angle: float = 0.8,
        door_ajar_angle: float = 0.1,
        near_handle_distance: float = 0.25,
        proximity_height: float = 0.0,
    ) -> None:
        self.latch_angle = check_real("latch_angle", latch_angle)
        if not 0.0 < self.latch_angle < 1.4:
            raise ValueError(f"latch_angle must lie in (0, 1.4) rad, got {latch_angle}")
        self.door_open_angle = check_real("door_open_angle", door_open_angle, "positive")
        self.door_ajar_angle = check_real("door_ajar_angle", door_ajar_angle)
        if not 0.0 < self.door_ajar_angle <= self.door_open_angle:
            raise ValueError(
                f"door_ajar_angle must lie in (0, door_open_angle={door_open_angle}] rad, "
                f"got {door_ajar_angle}"
            )
        self.proximity_height = check_real("proximity_height", proximity_height)
        if abs(self.proximity_height) > 0.5:
            raise ValueError(f"proximity_height must lie in [-0.5, 0.5] m, got {proximity_height}")
        self.stand_weight = check_real("stand_weight", stand_weight, "non-negative")
        self.door_open_weight = check_real("door_open_weight", door_open_weight, "non-negative")
        self.handle_weight = check_real("handle_weight", handle_weight, "non-negative")
        self.proximity_weight = check_real("proximity_weight", proximity_weight, "non-negative")
        self.passage_weight = check_real("passage_weight", passage_weight, "non-negative")
        self.termination_height = check_real("termination_height", termination_height)
        self.near_handle_distance = check_real(
            "near_handle_distance", near_handle_distance, "positive"
        )

    def bind(self, model: mujoco.MjModel, robot: Robot) -> None:
        door, handle = model.joint("door_hinge"), model.joint("door_handle_hinge")
        self._door_q, self._door_v = door.qposadr[0], door.dofadr[0]
        self._handle_q, self._handle_v = handle.qposadr[0], handle.dofadr[0]
        self._latch = model.equality("latch").id
        self._grip = model.site("handle_grip").id
        self.doorway = np.array([PASSAGE_X + 0.2, 0.0, 0.98])

    def reset(
        self, model: mujoco.MjModel, data: mujoco.MjData, robot: Robot, rng: np.random.Generator
    ) -> None:
        data.qpos[self._door_q] = 0.0
        data.qpos[self._handle_q] = 0.0
        data.eq_active[self._latch] = 1

    def door_angle(self, data: mujoco.MjData) -> float:
        return float(data.qpos[self._door_q])

    def handle_angle(self, data: mujoco.MjData) -> float:
        return float(data.qpos[self._handle_q])

    def latched(self, data: mujoco.MjData) -> bool:
        return bool(data.eq_active[self._latch])

    def before_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        # The bolt retracts while the lever is pressed past the latch angle; it catches again only
        # when the lever is released with the door closed (an open door cannot be latched).
        if self.handle_angle(data) >= self.latch_angle:
            data.eq_active[self._latch] = 0
        elif self.door_angle(data) < 0.01:
            data.eq_active[self._latch] = 1

    def _hand_distances(
        self, data: mujoco.MjData, robot: Robot, height: float = 0.0
    ) -> tuple[float, float]:
        grip = data.site_xpos[self._grip].copy()
        grip[2] += height
        return (
            float(np.linalg.norm(robot.hand_position(data, 0) - grip)),
            float(np.linalg.norm(robot.hand_position(data, 1) - grip)),
        )

    def write_obs(self, data: mujoco.MjData, robot: Robot, out: np.ndarray) -> None:
        out[0] = data.qpos[self._door_q]
        out[1] = data.qvel[self._door_v]
        out[2] = data.qpos[self._handle_q]
        out[3] = data.qvel[self._handle_v]
        grip_rel = data.site_xpos[self._grip] - robot.hand_position(data, 0)
        out[4:7] = robot.to_heading_frame(data, grip_rel)

    def reward(self, data: mujoco.MjData, robot: Robot) -> tuple[float, dict[str, float]]:
        q_door, q_handle = self.door_angle(data), self.handle_angle(data)
        standing = rewards.standing(robot.head_height(data))
        upright = rewards.upright(robot.torso_upright(data), margin=0.9)
        terms = {
            "standing": standing,
            "upright": upright,
            "small_control": rewards.small_control(data.actuator_force),
            "door_open": min(1.0, q_door * abs(q_door)),
            "handle": rewards.tolerance(
                q_handle, bounds=(self.latch_angle, 2.0), margin=self.latch_angle, sigmoid="linear"
            ),
            "proximity": rewards.tolerance(
                min(self._hand_distances(data, robot, self.proximity_height)),
                bounds=(0.0, 0.25),
                margin=1.0,
                sigmoid="linear",
            ),
            "passage": rewards.tolerance(
                float(data.site_xpos[robot.imu_site, 0]),
                bounds=(PASSAGE_X, float("inf")),
                margin=1.0,
                sigmoid="linear",
                value_at_margin=0.0,
            ),
        }
        r = (
            self.stand_weight * standing * upright * terms["small_control"]
            + self.door_open_weight * terms["door_open"]
            + self.handle_weight * terms["handle"]
            + self.proximity_weight * terms["proximity"]
            + self.passage_weight * terms["passage"]
        )
        return r, terms

    def terminated(self, data: mujoco.MjData, robot: Robot) -> bool:
        return robot.pelvis_height(data) < self.termination_height

    def targets(self, data: mujoco.MjData, robot: Robot) -> dict[str, np.ndarray]:
        return {"door_handle": data.site_xpos[self._grip].copy(), "doorway": self.doorway.copy()}

    def predicates(self, data: mujoco.MjData, robot: Robot) -> dict[str, bool]:
        return {
            "upright": upright_predicate(data, robot),
            "near_handle": min(self._hand_distances(data, robot)) < self.near_handle_distance,
            "handle_turned": self.handle_angle(data) >= self.latch_angle,
            # Past the bolt: the latch cannot catch again until the door swings shut, so a
            # plan may let go of the lever (`handle_turned` alone is too early: let go with the
            # door still closed and it latches again).
            "door_ajar": self.door_angle(data) >= self.door_ajar_angle,
            "door_open": self.door_angle(data) >= self.door_open_angle,
            "passed_door": float(data.site_xpos[robot.imu_site, 0]) >= PASSAGE_X,
        }
