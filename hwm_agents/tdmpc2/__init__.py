"""TD-MPC2 (Hansen et al., 2024), faithful to the official code and fast on CPUs."""

from hwm_agents.tdmpc2.agent import TDMPC2
from hwm_agents.tdmpc2.config import MODEL_SIZES, PLANNING_PRESETS, TDMPC2Config

__all__ = ["MODEL_SIZES", "PLANNING_PRESETS", "TDMPC2", "TDMPC2Config"]
