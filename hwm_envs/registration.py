"""The registered ids and the factories `gym.make` calls for them."""

from __future__ import annotations

import hashlib
import inspect
import json
from typing import Any

from hwm_envs.base import HWMEnv
from hwm_envs.tasks.base import Task
from hwm_envs.tasks.door import Door
from hwm_envs.tasks.reach import Reach
from hwm_envs.tasks.stand import Stand
from hwm_envs.tasks.walk import Run, Walk

TASKS: dict[str, type[Task]] = {
    "stand": Stand,
    "walk": Walk,
    "run": Run,
    "reach": Reach,
    "door": Door,
}
ENV_IDS: dict[str, tuple[str, float]] = {
    f"HWM-{name.capitalize()}-v0": (name, cls.success_bar) for name, cls in TASKS.items()
}
_ENV_KWARGS = frozenset(inspect.signature(HWMEnv.__init__).parameters) - {"self", "task"}


def make_task_env(task_name: str, **kwargs: Any) -> HWMEnv:
    """Builds the env for `task_name`; keyword arguments go to the env or to the task.

    Env keywords: action_map, instruction_mode, reset_noise_scale, render_mode, width, height,
    camera_name. Every other keyword must be a constructor argument of the task (its reward
    constants, e.g. `move_speed` for walk); anything else raises TypeError naming it. `gym.make`
    reaches it through the id's `TaskEnvFactory`, which fixes `task_name`.
    """
    if task_name not in TASKS:
        raise ValueError(f"unknown HWM task {task_name!r}; known: {sorted(TASKS)}")
    task_cls = TASKS[task_name]
    task_params = frozenset(inspect.signature(task_cls.__init__).parameters) - {"self"}
    unknown = set(kwargs) - _ENV_KWARGS - task_params
    if unknown:
        raise TypeError(
            f"HWM-{task_name.capitalize()}-v0 got unknown keyword argument(s) "
            f"{sorted(unknown)}; env keywords: {sorted(_ENV_KWARGS)}, task keywords: "
            f"{sorted(task_params)}"
        )
    env_kwargs = {k: v for k, v in kwargs.items() if k in _ENV_KWARGS}
    task_kwargs = {k: v for k, v in kwargs.items() if k not in _ENV_KWARGS}
    return HWMEnv(task_cls(**task_kwargs), **env_kwargs)


class TaskEnvFactory:
    """The entry point of one registered id: `make_task_env` with the id's task bound.

    The task is bound here rather than registered as `kwargs={"task_name": ...}`, because
    `gym.make` merges the caller's keywords over the registered ones: `gym.make("HWM-Walk-v0",
    task_name="door")` would build a door env under the walk id. A string entry point naming a
    module attribute (below) keeps `env.spec` picklable and JSON-serialisable.
    """

    def __init__(self, task_name: str) -> None:
        if task_name not in TASKS:
            raise ValueError(f"unknown HWM task {task_name!r}; known: {sorted(TASKS)}")
        self.task_name = task_name

    def __call__(self, **kwargs: Any) -> HWMEnv:
        if "task_name" in kwargs:
            raise TypeError(
                f"HWM-{self.task_name.capitalize()}-v0 always builds the {self.task_name!r} task; "
                f"got task_name={kwargs['task_name']!r}: make that task's id instead "
                f"(one of {sorted(ENV_IDS)})"
            )
        return make_task_env(self.task_name, **kwargs)

    def __repr__(self) -> str:
        return f"TaskEnvFactory({self.task_name!r})"


# One per task, named by `entry_point` (a test checks that every task has one).
make_stand_env = TaskEnvFactory("stand")
make_walk_env = TaskEnvFactory("walk")
make_run_env = TaskEnvFactory("run")
make_reach_env = TaskEnvFactory("reach")
make_door_env = TaskEnvFactory("door")


def entry_point(task_name: str) -> str:
    """The `module:attribute` entry point that `hwm_envs` registers for `task_name`."""
    return f"{__name__}:make_{task_name}_env"


def _task_of(env_id: str) -> type[Task]:
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown HWM env id {env_id!r}; known: {sorted(ENV_IDS)}")
    return TASKS[ENV_IDS[env_id][0]]


def obs_layout_of(env_id: str) -> dict[str, tuple[int, int]]:
    """The observation layout of `env_id` as {part: (start, stop)}, without building the env."""
    from hwm_envs.base import PROPRIO_SIZE

    layout, start = {}, 0
    for name, size in (("proprio", PROPRIO_SIZE), *_task_of(env_id).obs_parts):
        layout[name] = (start, start + size)
        start += size
    return layout


def layout_hash(env_id: str) -> str:
    """sha256 of `env_id`'s observation layout: a policy trained on another layout is refused."""
    text = json.dumps({"env_id": env_id, "layout": obs_layout_of(env_id)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def model_fingerprint(env_id: str) -> str:
    """sha256 over the MJCF files `env_id` is built from (its scene and every asset it shares).

    A change here means the physics an expert was trained on changed: retrain it.
    """
    from hwm_envs.base import ASSETS

    scene = _task_of(env_id).scene
    digest = hashlib.sha256()
    for path in sorted(ASSETS.glob("*.xml")):
        if path.name in (scene, "h1.xml", "common.xml"):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()
