"""Stable-Baselines3 PPO and SAC behind the `Agent` protocol (HumanoidBench reports both).

    from hwm_agents.sb3 import SB3PPO, sb3_config_for
    agent = SB3PPO(env, sb3_config_for("ppo", "walk"))

The agents import stable-baselines3 when first used, so the configs load without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hwm_agents.sb3.config import SB3PPOConfig, SB3SACConfig, sb3_config_for

if TYPE_CHECKING:
    from hwm_agents.sb3.agent import SB3PPO, SB3SAC, SB3Agent

__all__ = ["SB3PPO", "SB3SAC", "SB3Agent", "SB3PPOConfig", "SB3SACConfig", "sb3_config_for"]


def __getattr__(name: str) -> Any:
    if name in ("SB3PPO", "SB3SAC", "SB3Agent"):
        from hwm_agents.sb3 import agent

        return getattr(agent, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
