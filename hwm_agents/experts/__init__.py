"""The expert library: semantic cards, frozen expert policies, and their trainer.

from hwm_agents.experts import load_expert
walk = load_expert("walk", layout=env.unwrapped.obs_layout)
action = walk.act(obs, env.unwrapped.obs_layout)
"""

from hwm_agents.experts.library import (
    ExpertEnvChangedWarning,
    library_cards,
    library_root,
    load_expert,
    load_library,
    write_manifest,
)

__all__ = [
    "ExpertEnvChangedWarning",
    "library_cards",
    "library_root",
    "load_expert",
    "load_library",
    "write_manifest",
]
