"""HWM-Stand: stand still (HumanoidBench `stand`)."""

from __future__ import annotations

import mujoco
import numpy as np

from hwm_envs import rewards
from hwm_envs.robot import Robot
from hwm_envs.tasks.base import Task
from hwm_envs.validation import check_real


class Stand(Task):
    """HumanoidBench's stand: r = small_control * standing * upright * dont_move.

    `dont_move` is the mean over the horizontal centre-of-mass velocity components of a gaussian
    tolerance with margin `dont_move_margin`. The episode ends when the pelvis drops below
    `termination_height`.
    """

    name = "stand"
    scene = "locomotion.xml"
    success_bar = 800.0
    needs_com_velocity = True

    def __init__(
        self,
        stand_height: float = rewards.STAND_HEIGHT,
        upright_margin: float = 1.9,
        dont_move_margin: float = 2.0,
        termination_height: float = 0.2,
    ) -> None:
        self.stand_height = check_real("stand_height", stand_height, "positive")
        self.upright_margin = check_real("upright_margin", upright_margin, "non-negative")
        self.dont_move_margin = check_real("dont_move_margin", dont_move_margin, "non-negative")
        self.termination_height = check_real("termination_height", termination_height)

    def stand_terms(self, data: mujoco.MjData, robot: Robot) -> dict[str, float]:
        """The terms stand, walk and run share: standing, upright, small_control."""
        return {
            "standing": rewards.standing(robot.head_height(data), self.stand_height),
            "upright": rewards.upright(robot.torso_upright(data), self.upright_margin),
            "small_control": rewards.small_control(data.actuator_force),
        }

    def reward(self, data: mujoco.MjData, robot: Robot) -> tuple[float, dict[str, float]]:
        terms = self.stand_terms(data, robot)
        horizontal = robot.com_velocity(data)[:2]
        terms["dont_move"] = float(
            np.mean(rewards.tolerance(horizontal, margin=self.dont_move_margin))
        )
        r = terms["small_control"] * terms["standing"] * terms["upright"] * terms["dont_move"]
        return r, terms

    def terminated(self, data: mujoco.MjData, robot: Robot) -> bool:
        return robot.pelvis_height(data) < self.termination_height
