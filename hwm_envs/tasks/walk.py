"""HWM-Walk and HWM-Run: move forward along world +x (HumanoidBench `walk` and `run`)."""

from __future__ import annotations

import mujoco

from hwm_envs import rewards
from hwm_envs.robot import Robot
from hwm_envs.tasks.stand import Stand
from hwm_envs.validation import check_real

WALK_SPEED = 1.0
RUN_SPEED = 5.0


class Walk(Stand):
    """HumanoidBench's walk/run: r = small_control * standing * upright * move.

    move = (5 * clip(vx / move_speed, 0, 1) + 1) / 6, vx the whole-robot centre-of-mass velocity
    along world +x; there is no heading or lateral term (as in HumanoidBench).
    """

    name = "walk"
    success_bar = 700.0

    def __init__(
        self,
        move_speed: float = WALK_SPEED,
        stand_height: float = rewards.STAND_HEIGHT,
        upright_margin: float = 1.9,
        termination_height: float = 0.2,
    ) -> None:
        move_speed = check_real("move_speed", move_speed, "positive")  # 0: use HWM-Stand
        super().__init__(
            stand_height=stand_height,
            upright_margin=upright_margin,
            termination_height=termination_height,
        )
        self.move_speed = move_speed

    def reward(self, data: mujoco.MjData, robot: Robot) -> tuple[float, dict[str, float]]:
        terms = self.stand_terms(data, robot)
        vx = float(robot.com_velocity(data)[0])
        move = rewards.tolerance(
            vx,
            bounds=(self.move_speed, float("inf")),
            margin=self.move_speed,
            sigmoid="linear",
            value_at_margin=0.0,
        )
        terms["move"] = (5.0 * move + 1.0) / 6.0
        terms["com_velocity_x"] = vx
        r = terms["small_control"] * terms["standing"] * terms["upright"] * terms["move"]
        return r, terms


class Run(Walk):
    """HumanoidBench's run: the walk reward at 5 m/s."""

    name = "run"

    def __init__(
        self,
        move_speed: float = RUN_SPEED,
        stand_height: float = rewards.STAND_HEIGHT,
        upright_margin: float = 1.9,
        termination_height: float = 0.2,
    ) -> None:
        super().__init__(
            move_speed=move_speed,
            stand_height=stand_height,
            upright_margin=upright_margin,
            termination_height=termination_height,
        )
