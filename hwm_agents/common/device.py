"""Device choice and seeding, the same for every agent."""

from __future__ import annotations

import random
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(device: str) -> torch.device:
    """ "auto" → CUDA when torch sees a GPU, else the CPU; "cuda" without a GPU is an error."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(f"device {device!r} requested, but torch sees no CUDA GPU")
        return torch.device(device)
    if device == "cpu":
        return torch.device("cpu")
    raise ValueError(f"device must be one of {DEVICES} (or cuda:N), got {device!r}")


BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")
"""x86 CPU flags of native bfloat16 matmul units; without them oneDNN emulates bf16."""


@lru_cache(maxsize=1)
def cpu_has_native_bf16() -> bool | None:
    """Whether the CPU has bf16 matmul units (from /proc/cpuinfo; None where unreadable)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    flags = next(
        (line.split(":", 1)[1].split() for line in text.splitlines() if line.startswith("flags")),
        None,
    )
    return None if flags is None else any(flag in flags for flag in BF16_CPU_FLAGS)


def warn_if_bf16_is_emulated(bf16: bool, device: torch.device) -> None:
    """bf16 autocast pays only with native bf16 units: emulated, it ran 15-30× slower than fp32
    (TD-MPC2 on an AVX2-only AMD EPYC, `benchmarks/agent_speed.py`, 2026-12-16)."""
    if bf16 and device.type == "cpu" and cpu_has_native_bf16() is False:
        warnings.warn(
            "bf16=True on a CPU without AMX or AVX512-BF16: bfloat16 matmuls are "
            "emulated there and many times slower than float32; use bf16=False",
            RuntimeWarning,
            stacklevel=3,
        )


SEEDS = range(2**32)  # numpy's legacy seeding and SB3 take these; torch takes them too


def check_seed(seed: Any) -> int:
    """`seed` if it is an int in SEEDS; a ValueError saying so otherwise (a huge one would
    fail later, inside numpy or torch, with an overflow message)."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed not in SEEDS:
        raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
    return seed


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy's and torch's global RNGs; returns a numpy Generator for the agent."""
    check_seed(seed)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)
