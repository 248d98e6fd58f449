"""The registered ids and the factory `gym.make` calls for them."""

from __future__ import annotations

import inspect
from typing import Any

from hwm_envs.base import HWMEnv
from hwm_envs.tasks.base import Task
from hwm_envs.tasks.door import Door
from hwm_envs.tasks.reach import Reach
from hwm_envs.tasks.stand import Stand
from hwm_envs.tasks.walk import Run, Walk

TASKS: dict[str, type[Task]] = {"stand": Stand, "walk": Walk, "run": Run, "reach": Reach,
                                "door": Door}
ENV_IDS: dict[str, tuple[str, float]] = {
    f"HWM-{name.capitalize()}-v0": (name, cls.success_bar) for name, cls in TASKS.items()
}
_ENV_KWARGS = frozenset(inspect.signature(HWMEnv.__init__).parameters) - {"self", "task"}


def make_task_env(task_name: str, **kwargs: Any) -> HWMEnv:
    """Builds the env for `task_name`; keyword arguments go to the env or to the task.

    Env keywords: action_map, instruction_mode, reset_noise_scale, render_mode, width, height,
    camera_name. Every other keyword must be a constructor argument of the task (its reward
    constants, e.g. `move_speed` for walk); anything else raises TypeError naming it.
    """
    if task_name not in TASKS:
        raise ValueError(f"unknown HWM task {task_name!r}; known: {sorted(TASKS)}")
    task_cls = TASKS[task_name]
    task_params = frozenset(inspect.signature(task_cls.__init__).parameters) - {"self"}
    unknown = set(kwargs) - _ENV_KWARGS - task_params
    if unknown:
        raise TypeError(f"HWM-{task_name.capitalize()}-v0 got unknown keyword argument(s) "
                        f"{sorted(unknown)}; env keywords: {sorted(_ENV_KWARGS)}, task keywords: "
                        f"{sorted(task_params)}")
    env_kwargs = {k: v for k, v in kwargs.items() if k in _ENV_KWARGS}
    task_kwargs = {k: v for k, v in kwargs.items() if k not in _ENV_KWARGS}
    return HWMEnv(task_cls(**task_kwargs), **env_kwargs)
