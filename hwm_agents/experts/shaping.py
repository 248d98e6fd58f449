"""Training-time wrappers for the experts: scaled actions and documented reward shaping.

Shaping is what legged-robot practice uses to get PPO off the ground: an alive bonus, a penalty on
deviating from the standing pose, early termination when the pelvis drops, and (reach) a dense
hand-to-goal distance term and goals drawn partly from the door handle's region. Every expert is
evaluated on its task's own, unshaped HWM reward; only `ScaledActions` stays part of the policy.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hwm_envs.robot import PROPRIO_PARTS

_NAMES = [name for name, _ in PROPRIO_PARTS]
_JOINTS_START = sum(size for _, size in PROPRIO_PARTS[: _NAMES.index("joint_pos")])
_JOINTS_SIZE = dict(PROPRIO_PARTS)["joint_pos"]

# Where the door handle sits relative to the robot, for the reach expert's goals: HWM-Door puts
# it at (0.73, 0.30, 1.05) from the robot's start, on the left hand's side; the box covers the
# robot having walked up to 0.4 m closer and drifted ±0.25 m sideways, and handle heights to 1.3 m.
HANDLE_GOAL_LOW = (0.3, 0.05, 0.95)
HANDLE_GOAL_HIGH = (0.85, 0.55, 1.3)


class ScaledActions(gym.ActionWrapper):
    """Policy actions in [-1, 1] become `scale` × the env's (keyframe-centred) actions."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"action scale must be in (0, 1], got {scale}")
        super().__init__(env)
        self.scale = float(scale)

    def action(self, action: np.ndarray) -> np.ndarray:
        return (self.scale * np.clip(action, -1.0, 1.0)).astype(np.float32)


class Shaping(gym.Wrapper):
    """r' = r + alive − posture·‖q − q_key‖² − distance·d_hand_goal; fall ends the episode."""

    def __init__(
        self,
        env: gym.Env,
        *,
        alive: float = 1.0,
        posture: float = 0.05,
        min_pelvis: float = 0.6,
        distance: float = 0.0,
    ) -> None:
        super().__init__(env)
        self.alive, self.posture = float(alive), float(posture)
        self.min_pelvis, self.distance = float(min_pelvis), float(distance)
        base = env.unwrapped
        start = base.obs_layout["proprio"].start
        self._pelvis = start
        self._joints = start + _JOINTS_START + np.arange(_JOINTS_SIZE)
        self._keyframe = base.robot.keyframe_ctrl

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        deviation = obs[self._joints] - self._keyframe
        reward = reward + self.alive - self.posture * float(deviation @ deviation)
        if self.distance:
            reward -= self.distance * info.get("hand_goal_distance", 0.0)
        if obs[self._pelvis] < self.min_pelvis:
            terminated = True
        return obs, reward, terminated, truncated, info


class MixedGoals(gym.Wrapper):
    """Reach only: with probability `fraction` an episode's goal is drawn from the door handle's
    region instead of HumanoidBench's, so the expert works when fed the door's `handle_rel`."""

    def __init__(self, env: gym.Env, fraction: float) -> None:
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"handle goal fraction must be in [0, 1], got {fraction}")
        super().__init__(env)
        self.fraction = float(fraction)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        base = self.env.unwrapped
        if base.np_random.random() < self.fraction:
            goal = base.np_random.uniform(HANDLE_GOAL_LOW, HANDLE_GOAL_HIGH)
            base.task.set_goal(base.data, goal)
            obs = base.current_observation()
        return obs, info
