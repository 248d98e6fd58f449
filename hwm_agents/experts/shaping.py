"""Training-time wrappers for the experts: scaled actions, documented reward shaping, and
episodes that start where another skill leaves off.

Shaping is what legged-robot practice uses to get PPO off the ground: an alive bonus, a penalty on
deviating from the standing pose, early termination when the pelvis drops, and (reach) a dense
hand-to-goal distance term and goals drawn partly from the door handle's region. Every expert is
evaluated on its task's own, unshaped HWM reward; only `ScaledActions` stays part of the policy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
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


START_RETRIES = 10
"""Resets `StartAfter` tries before giving up on a predecessor that keeps falling."""
START_MAX_STEPS = 300
"""A stage's default step budget: 6 s at 50 Hz for a predecessor to hand over."""


@dataclass(frozen=True)
class Stage:
    """One predecessor in a chained start: `expert` acts until predicate `until` holds (or
    `max_steps` pass)."""

    expert: Any  # anything with act(obs, layout) -> env action (an ExpertPolicy)
    until: str
    max_steps: int = START_MAX_STEPS

    def __post_init__(self) -> None:
        if not isinstance(self.until, str) or not self.until:
            raise ValueError(f"start_after until must be a predicate name, got {self.until!r}")
        steps = self.max_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ValueError(f"start_after max_steps must be a positive int, got {steps!r}")


class StartAfter(gym.Wrapper):
    """Skill chaining: episodes start where the skill's predecessors hand over in a plan.

    On reset the frozen experts of `stages` act in turn (mean actions, env units), each until its
    predicate holds or its `max_steps` pass, and the episode starts from that state; their steps
    count toward the env's time limit, as they do in a plan. A skill trained this way takes over
    from the states its predecessors really end in (press leaves the arm up at the lever and the
    door ajar; walk hands over mid-stride), which one trained from the reset pose never sees.
    With `fraction` < 1 the other episodes start from the reset pose. A predecessor that falls is
    reset again (a fresh random start), up to `START_RETRIES` times.
    """

    def __init__(self, env: gym.Env, stages: Sequence[Stage], fraction: float = 1.0) -> None:
        stages = tuple(stages)
        if not stages or not all(isinstance(stage, Stage) for stage in stages):
            raise ValueError("start_after needs at least one Stage")
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"start_after fraction must lie in (0, 1], got {fraction}")
        super().__init__(env)
        self.stages, self.fraction = stages, float(fraction)

    def _holds(self, name: str) -> bool:
        predicates = self.env.unwrapped.predicates()
        if name not in predicates:
            raise KeyError(
                f"start_after waits on {name!r}, which this env does not report "
                f"(it has {sorted(predicates)})"
            )
        return bool(predicates[name])

    def _run(self, obs: np.ndarray, stage: Stage) -> tuple[np.ndarray, dict, int] | None:
        """Act with one predecessor; None if its episode ended (it fell) first."""
        layout, info = self.env.unwrapped.obs_layout, {}
        for steps in range(stage.max_steps):
            if self._holds(stage.until):
                return obs, info, steps
            obs, _, terminated, truncated, info = self.env.step(stage.expert.act(obs, layout))
            if terminated or truncated:
                return None
        return obs, info, stage.max_steps

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        for _ in range(START_RETRIES):
            obs, info = self.env.reset(**kwargs)
            kwargs.pop("seed", None)  # a retry draws a new start from the env's own stream
            if self.fraction < 1.0 and self.env.unwrapped.np_random.random() >= self.fraction:
                return obs, {**info, "start_after_steps": 0}
            total = 0
            for stage in self.stages:
                handed = self._run(obs, stage)
                if handed is None:
                    break
                obs, step_info, steps = handed
                info, total = {**info, **step_info}, total + steps
            else:
                return obs, {**info, "start_after_steps": total}
        raise RuntimeError(
            f"start_after: a predecessor expert ended its episode {START_RETRIES} times in a "
            "row before handing over; it cannot hand over on this env"
        )
