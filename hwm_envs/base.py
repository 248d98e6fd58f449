"""HWMEnv: the Gymnasium MuJoCo env that runs one HWM task on the H1-like robot."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.error import ResetNeeded

from hwm_envs.instructions import PARAPHRASES, default_instruction
from hwm_envs.robot import PROPRIO_SIZE, Robot
from hwm_envs.tasks.base import Task
from hwm_envs.validation import check_real

ASSETS = Path(__file__).parent / "assets"
FRAME_SKIP = 10  # 10 x 2 ms physics steps per action: 50 Hz control, as HumanoidBench
INSTRUCTION_MODES = ("default", "paraphrase")
# MuJoCo warnings that mean the simulation blew up: NaN, inf or > 1e10 in qpos, qvel or qacc
# (MuJoCo then resets the state itself).
_FATAL_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
_FATAL_WARNING_IDS = tuple(int(w) for w in _FATAL_WARNINGS)


class HWMEnv(MujocoEnv):
    """A HumanoidBench-like task on the HWM H1 robot, with a natural-language instruction.

    Observations are a flat float32 vector whose named parts are published in `obs_layout`
    (`proprio` first, then the task's parts). Actions are 19 position targets in [-1, 1]; with the
    default `action_map="keyframe"` action 0 holds the standing keyframe and +-1 reach the joint
    limits, with `action_map="humanoidbench"` they map linearly onto the joint range.

    Args:
        task: the Task instance (the registered ids build it from the task's keyword arguments).
        action_map: "keyframe" (default) or "humanoidbench".
        instruction_mode: "default" (the task's default instruction) or "paraphrase" (one of the
            task's paraphrases per episode, drawn from the env's seeded RNG).
        reset_noise_scale: half-width of the uniform noise added to every robot qpos at reset.
        render_mode: None (no renderer is created) or "rgb_array" (headless with MUJOCO_GL=egl).
        width, height: rendered frame size.
        camera_name: camera to render from, one of the scene's (ValueError otherwise); "track"
            follows the robot's centre of mass.

    `step` before the first `reset` raises gymnasium's `ResetNeeded`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        task: Task,
        *,
        action_map: str = "keyframe",
        instruction_mode: str = "default",
        reset_noise_scale: float = 0.01,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera_name: str = "track",
    ) -> None:
        if not isinstance(task, Task):
            raise TypeError(f"task must be a hwm_envs Task, got {type(task).__name__}")
        if instruction_mode not in INSTRUCTION_MODES:
            raise ValueError(
                f"instruction_mode must be one of {INSTRUCTION_MODES}, got {instruction_mode!r}"
            )
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for label, size in (("width", width), ("height", height)):
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise ValueError(f"{label} must be a positive int, got {size!r}")
        self.task = task
        self.instruction_mode = instruction_mode
        self.reset_noise_scale = check_real("reset_noise_scale", reset_noise_scale, "non-negative")
        self.success_bar = float(task.success_bar)

        sizes = (("proprio", PROPRIO_SIZE), *task.obs_parts)
        self.obs_layout: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.obs_layout[name] = slice(start, start + size)
            start += size
        observation_space = spaces.Box(-np.inf, np.inf, shape=(start,), dtype=np.float32)
        super().__init__(
            str(ASSETS / task.scene),
            FRAME_SKIP,
            observation_space,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_name=camera_name if render_mode else None,
        )
        cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
        if camera_name not in cameras:
            # Gymnasium's renderer would fall back to the free camera without a word.
            self.close()
            raise ValueError(
                f"camera_name must be one of the scene's cameras {cameras}, got {camera_name!r}"
            )
        if render_mode is None:
            self.mujoco_renderer.close()
            self.mujoco_renderer = None  # HumanoidBench creates one anyway; we do not.
        self.robot = Robot(self.model, action_map)
        self.task.bind(self.model, self.robot)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self._keyframe = self.robot.keyframe_qpos(self.model.nq)
        self._obs_size = start
        self._last_obs = np.zeros(start, dtype=np.float32)
        self.instruction = default_instruction(task.name)
        self._episode_return = 0.0
        # Set by reset: the fatal-warning counts a step compares against (None: not reset yet)
        # and the reward terms at 0, the info of a step that blew up.
        self._warning_counts: list[int] | None = None
        self._zero_terms: dict[str, float] = {}

    # --- Gymnasium API -------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        instruction = None
        if options is not None:
            if not isinstance(options, dict):
                raise TypeError(f"options must be a dict, got {type(options).__name__}")
            unknown = set(options) - {"instruction"}
            if unknown:
                raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: instruction")
            instruction = options.get("instruction")
            if instruction is not None and (
                not isinstance(instruction, str) or not instruction.strip()
            ):
                raise ValueError(
                    f"options['instruction'] must be a non-empty string, got {instruction!r}"
                )
        obs, info = super().reset(seed=seed)
        if instruction is not None:
            self.instruction = instruction
        elif self.instruction_mode == "paraphrase":
            choices = PARAPHRASES[self.task.name]
            self.instruction = choices[int(self.np_random.integers(len(choices)))]
        else:
            self.instruction = default_instruction(self.task.name)
        self._episode_return = 0.0
        info["instruction"] = self.instruction
        return obs, info

    def reset_model(self) -> np.ndarray:
        qpos = self._keyframe.copy()
        n = self.robot.nq_robot
        qpos[:n] += self.np_random.uniform(-self.reset_noise_scale, self.reset_noise_scale, n)
        qpos[3:7] /= np.linalg.norm(qpos[3:7])  # keep the root quaternion a unit quaternion
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0
        self.data.ctrl[:] = self.robot.keyframe_ctrl
        self.task.reset(self.model, self.data, self.robot, self.np_random)
        mujoco.mj_forward(self.model, self.data)
        self._update_derived()
        self._warning_counts = self._fatal_warning_counts()
        self._zero_terms = dict.fromkeys(self.task.reward(self.data, self.robot)[1], 0.0)
        return self._observation()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._warning_counts is None:
            raise ResetNeeded("call reset() before step(): the episode has not started")
        ctrl = self.robot.action_to_ctrl(self._validate_action(action))
        self.task.before_step(self.model, self.data)
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        error = self._physics_error()
        if error is not None:
            # The keys of a normal step (every reward term, at 0), so that loggers see one schema.
            info = {
                **self._zero_terms,
                "physics_error": error,
                "instruction": self.instruction,
                "is_success": bool(self._episode_return >= self.success_bar),
            }
            return self._last_obs.copy(), 0.0, True, False, info
        self._update_derived()
        obs = self._observation()
        reward, terms = self.task.reward(self.data, self.robot)
        terminated = self.task.terminated(self.data, self.robot)
        self._episode_return += reward
        info: dict[str, Any] = dict(terms)
        info["instruction"] = self.instruction
        # Success so far; at the episode's last step (fall or time limit, whichever wrapper
        # truncates) this is the episode's success. The env cannot know where a TimeLimit
        # wrapper will cut, so it reports it at every step.
        info["is_success"] = self._episode_return >= self.success_bar
        return obs, float(reward), bool(terminated), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        return super().render()

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Sets the full simulation state (positions and velocities) and recomputes what the
        reward and observation read from it."""
        qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
        if qpos.shape != (self.model.nq,) or qvel.shape != (self.model.nv,):
            raise ValueError(
                f"set_state needs qpos of shape ({self.model.nq},) and qvel of "
                f"shape ({self.model.nv},), got {qpos.shape} and {qvel.shape}"
            )
        if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
            raise ValueError("set_state needs finite qpos and qvel")
        super().set_state(qpos, qvel)
        self._update_derived()

    def current_reward(self) -> tuple[float, dict[str, float]]:
        """The reward and its terms for the current state (as `step` would report them)."""
        return self.task.reward(self.data, self.robot)

    def current_observation(self) -> np.ndarray:
        """The observation of the current state."""
        return self._observation()

    # --- planning interface --------------------------------------------------------------------

    def targets(self) -> dict[str, np.ndarray]:
        """Named world positions a plan may refer to (e.g. `door_handle`)."""
        return self.task.targets(self.data, self.robot)

    def predicates(self) -> dict[str, bool]:
        """Named conditions a plan step may wait on (e.g. `handle_turned`)."""
        return self.task.predicates(self.data, self.robot)

    @property
    def target_parts(self) -> dict[str, str]:
        """The observation part that carries each target relative to the left hand."""
        return dict(self.task.target_parts)

    # --- internals -----------------------------------------------------------------------------

    def _validate_action(self, action: Any) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not math.isfinite(a @ a) and not np.all(np.isfinite(a)):  # a @ a: the fast check
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"action contains NaN or inf at indices {bad}")
        return a

    def _fatal_warning_counts(self) -> list[int]:
        numbers = self.data.warning.number
        return [int(numbers[i]) for i in _FATAL_WARNING_IDS]

    def _physics_error(self) -> str | None:
        counts = self._fatal_warning_counts()
        if counts == self._warning_counts:
            # No separate finiteness check: MuJoCo's mj_checkPos/Vel/Acc run every substep and
            # raise exactly these warnings for NaN, inf or values beyond 1e10.
            return None
        raised = [
            w.name
            for w, now, before in zip(_FATAL_WARNINGS, counts, self._warning_counts, strict=True)
            if now > before
        ]
        self._warning_counts = counts  # (counts also fall when someone resets the MjData)
        if not raised:
            return None
        return f"MuJoCo {', '.join(raised)} at t={self.data.time:.3f}s: simulation unstable"

    def _update_derived(self) -> None:
        # mj_step leaves positions, orientations and site positions one substep old; recompute
        # them (and the COM velocity where the reward uses it) for the state we return.
        mujoco.mj_kinematics(self.model, self.data)
        if self.task.needs_com_velocity:
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_comVel(self.model, self.data)
            mujoco.mj_subtreeVel(self.model, self.data)

    def _observation(self) -> np.ndarray:
        obs = self.robot.proprio(self.data)
        if self.task.obs_parts:
            proprio, obs = obs, np.empty(self._obs_size, dtype=np.float32)
            obs[:PROPRIO_SIZE] = proprio
            self.task.write_obs(self.data, self.robot, obs[PROPRIO_SIZE:])
        self._last_obs = obs  # what a physics blow-up returns: the last finite observation
        return obs
