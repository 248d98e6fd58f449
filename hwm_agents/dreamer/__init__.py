"""DreamerV3-lite (Hafner et al., 2023): V1-style, for vector observations, learns on CPUs."""

from hwm_agents.dreamer.agent import DreamerV3
from hwm_agents.dreamer.config import PRESETS, DreamerConfig

__all__ = ["PRESETS", "DreamerConfig", "DreamerV3"]
