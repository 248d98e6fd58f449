"""Agents by name, imported lazily, so configs and command lines can name them."""

from __future__ import annotations

import importlib
from typing import Any

# name -> (module, class); an agent joins the zoo by adding a line here.
AGENTS: dict[str, tuple[str, str]] = {
    "tdmpc2": ("hwm_agents.tdmpc2", "TDMPC2"),
    "dreamerv3": ("hwm_agents.dreamer", "DreamerV3"),
    "ppo": ("hwm_agents.sb3", "SB3PPO"),
    "sac": ("hwm_agents.sb3", "SB3SAC"),
    "metaworld": ("hwm_agents.hierarchical", "MetaWorldAgent"),
}


def agent_class(name: str) -> Any:
    if name not in AGENTS:
        raise KeyError(f"unknown agent {name!r}; known: {sorted(AGENTS)}")
    module, cls = AGENTS[name]
    return getattr(importlib.import_module(module), cls)
