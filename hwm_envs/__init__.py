"""HWM environments: HumanoidBench-like tasks on a fast H1-like humanoid, with instructions.

    import gymnasium as gym
    import hwm_envs  # registers HWM-Stand/Walk/Run/Reach/Door-v0
    env = gym.make("HWM-Door-v0")

Importing this package is light: it registers the ids and imports nothing heavy.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from hwm_envs.registration import ENV_IDS, entry_point, make_task_env

__all__ = ["ENV_IDS", "make_task_env"]

for _env_id, (_task, _bar) in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point=entry_point(_task),  # binds the task: see TaskEnvFactory
            max_episode_steps=1000,
            reward_threshold=_bar,
            # The passive checker costs a few us per step; tests run check_env instead.
            disable_env_checker=True,
        )
