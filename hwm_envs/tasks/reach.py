"""HWM-Reach: bring the left hand to a goal point (HumanoidBench `reach`)."""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from hwm_envs.robot import Robot
from hwm_envs.tasks.base import Task, upright_predicate
from hwm_envs.validation import check_real, check_real_vector

# HumanoidBench draws the goal from U([-2, -2, 0.2], [2, 2, 2.0]) in world coordinates.
GOAL_LOW = (-2.0, -2.0, 0.2)
GOAL_HIGH = (2.0, 2.0, 2.0)


class Reach(Task):
    """HumanoidBench's reach: r = 5 * pelvis_zz - 1e-4 * |qvel|^2 + 5 [d < 1] + 10 [d < 0.05].

    d is the distance from the left hand site to the goal, drawn once per episode from the env's
    seeded RNG (HumanoidBench uses the global `np.random`). The episode never terminates.
    The goal region is a constructor argument so that experts can be trained on goals that
    cover other tasks' targets (e.g. the door handle).
    """

    name = "reach"
    scene = "reach.xml"
    success_bar = 12000.0
    obs_parts = (("goal_rel", 3),)
    target_parts: ClassVar[dict[str, str]] = {"goal": "goal_rel"}

    def __init__(
        self,
        goal_low: tuple[float, float, float] = GOAL_LOW,
        goal_high: tuple[float, float, float] = GOAL_HIGH,
        upright_weight: float = 5.0,
        velocity_weight: float = 1e-4,
        near_bonus: float = 5.0,
        near_distance: float = 1.0,
        goal_bonus: float = 10.0,
        goal_distance: float = 0.05,
    ) -> None:
        self.goal_low = check_real_vector("goal_low", goal_low, 3)
        self.goal_high = check_real_vector("goal_high", goal_high, 3)
        if np.any(self.goal_low > self.goal_high):
            raise ValueError(f"goal_low {goal_low} must not exceed goal_high {goal_high}")
        self.upright_weight = check_real("upright_weight", upright_weight, "non-negative")
        self.velocity_weight = check_real("velocity_weight", velocity_weight, "non-negative")
        self.near_bonus = check_real("near_bonus", near_bonus, "non-negative")
        self.near_distance = check_real("near_distance", near_distance, "positive")
        self.goal_bonus = check_real("goal_bonus", goal_bonus, "non-negative")
        self.goal_distance = check_real("goal_distance", goal_distance, "positive")
        self.goal = (self.goal_low + self.goal_high) / 2

    def bind(self, model: mujoco.MjModel, robot: Robot) -> None:
        self._marker = model.body("goal_marker").mocapid[0]

    def reset(
        self, model: mujoco.MjModel, data: mujoco.MjData, robot: Robot, rng: np.random.Generator
    ) -> None:
        self.goal = rng.uniform(self.goal_low, self.goal_high)
        data.mocap_pos[self._marker] = self.goal

    def set_goal(self, data: mujoco.MjData, goal: np.ndarray) -> None:
        """Moves the goal (e.g. for scripted evaluation); takes effect at the next step."""
        goal = np.asarray(goal, dtype=np.float64)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal must be a finite 3-vector, got {goal!r}")
        self.goal = goal.copy()
        data.mocap_pos[self._marker] = self.goal

    def _distance(self, data: mujoco.MjData, robot: Robot) -> float:
        return float(np.linalg.norm(robot.hand_position(data, 0) - self.goal))

    def write_obs(self, data: mujoco.MjData, robot: Robot, out: np.ndarray) -> None:
        out[0:3] = robot.to_heading_frame(data, self.goal - robot.hand_position(data, 0))

    def reward(self, data: mujoco.MjData, robot: Robot) -> tuple[float, dict[str, float]]:
        d = self._distance(data, robot)
        qvel = data.qvel[: robot.nv_robot]
        terms = {
            "upright": self.upright_weight * robot.pelvis_upright(data),
            "velocity_penalty": -self.velocity_weight * float(qvel @ qvel),
            "near_bonus": self.near_bonus * float(d < self.near_distance),
            "goal_bonus": self.goal_bonus * float(d < self.goal_distance),
            "hand_goal_distance": d,
        }
        r = terms["upright"] + terms["velocity_penalty"] + terms["near_bonus"] + terms["goal_bonus"]
        return r, terms

    def targets(self, data: mujoco.MjData, robot: Robot) -> dict[str, np.ndarray]:
        return {"goal": self.goal.copy()}

    def predicates(self, data: mujoco.MjData, robot: Robot) -> dict[str, bool]:
        return {
            "upright": upright_predicate(data, robot),
            "goal_reached": self._distance(data, robot) < self.goal_distance,
        }
