"""The task interface: what a task adds to the robot (scene, observation parts, reward, ...).

As in dm_control's composer, the robot is separate from the task: `HWMEnv` owns the simulation
and the robot, a `Task` owns the scene file, its extra observation parts, the reward with its
named constants, termination, success bar, plan targets and predicates. Every reward term is
returned by name so that it can go into `info`. Each task checks its constants in `__init__` with
`hwm_envs.validation`, so that a NaN or wrong-signed one fails at construction, not mid-run.
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from hwm_envs.robot import Robot


class Task:
    """Base class of the HWM tasks. Subclasses set the class variables and override the hooks."""

    name: ClassVar[str]  # instruction key, e.g. "walk"
    scene: ClassVar[str]  # scene XML file in hwm_envs/assets
    success_bar: ClassVar[float]  # episode return at or above which the episode is a success
    # Extra observation parts after `proprio`, in order: (name, size).
    obs_parts: ClassVar[tuple[tuple[str, int], ...]] = ()
    # Which observation part carries each plan target relative to the left hand.
    target_parts: ClassVar[dict[str, str]] = {}
    # Whether the reward needs the centre-of-mass velocity (costs one mj_subtreeVel per step).
    needs_com_velocity: ClassVar[bool] = False

    def bind(self, model: mujoco.MjModel, robot: Robot) -> None:
        """Looks up the task's ids in the compiled scene. Called once by the env."""

    def reset(
        self, model: mujoco.MjModel, data: mujoco.MjData, robot: Robot, rng: np.random.Generator
    ) -> None:
        """Task-specific reset after the robot's keyframe and noise (e.g. draw a goal)."""

    def before_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Called before the physics substeps of each env step (e.g. to update a latch)."""

    def write_obs(self, data: mujoco.MjData, robot: Robot, out: np.ndarray) -> None:
        """Writes the task's observation parts (in `obs_parts` order) into `out`."""

    def reward(self, data: mujoco.MjData, robot: Robot) -> tuple[float, dict[str, float]]:
        """The per-step reward and its terms by name."""
        raise NotImplementedError

    def terminated(self, data: mujoco.MjData, robot: Robot) -> bool:
        return False

    def targets(self, data: mujoco.MjData, robot: Robot) -> dict[str, np.ndarray]:
        """Named world positions a plan may refer to."""
        return {}

    def predicates(self, data: mujoco.MjData, robot: Robot) -> dict[str, bool]:
        """Named conditions a plan step may wait on."""
        return {"upright": upright_predicate(data, robot)}


def upright_predicate(data: mujoco.MjData, robot: Robot) -> bool:
    """Standing or walking: the torso is nearly vertical and the head is high."""
    return robot.torso_upright(data) > 0.8 and robot.head_height(data) > 1.2
