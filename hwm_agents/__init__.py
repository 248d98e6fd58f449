"""HWM agents behind one protocol (`hwm_agents.common.agent.Agent`), for any Box env.

    from hwm_agents import TDMPC2          # also DreamerV3, SB3PPO, SB3SAC
    agent = TDMPC2(env, model_size="1M")

`MetaWorldAgent` (the hierarchical agent; HWM envs only) is exported the same way.

The agent classes are imported on first use, so `import hwm_agents` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "TDMPC2": "hwm_agents.tdmpc2",
    "DreamerV3": "hwm_agents.dreamer",
    "SB3PPO": "hwm_agents.sb3",
    "SB3SAC": "hwm_agents.sb3",
    "MetaWorldAgent": "hwm_agents.hierarchical",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hwm_agents' has no attribute {name!r}")
