"""SB3 `VecNormalize` statistics in our checkpoint format (the experts' trainer and the SB3
agents both save them; pickling the wrapper, as SB3 does, is what we avoid)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch


def normalizer_state(norm: Any) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """(tensors, counts) of a VecNormalize's observation and return running statistics."""
    tensors = {
        "obs_rms/mean": np.asarray(norm.obs_rms.mean),
        "obs_rms/var": np.asarray(norm.obs_rms.var),
        "ret_rms/mean": np.atleast_1d(norm.ret_rms.mean),
        "ret_rms/var": np.atleast_1d(norm.ret_rms.var),
    }
    return tensors, {"obs_count": float(norm.obs_rms.count), "ret_count": float(norm.ret_rms.count)}


def load_normalizer_state(
    norm: Any, tensors: Mapping[str, torch.Tensor], counts: Mapping[str, float]
) -> None:
    """Inverse of `normalizer_state`."""
    norm.obs_rms.mean = tensors["obs_rms/mean"].numpy().astype(np.float64)
    norm.obs_rms.var = tensors["obs_rms/var"].numpy().astype(np.float64)
    norm.obs_rms.count = float(counts["obs_count"])
    norm.ret_rms.mean = float(tensors["ret_rms/mean"][0])
    norm.ret_rms.var = float(tensors["ret_rms/var"][0])
    norm.ret_rms.count = float(counts["ret_count"])
