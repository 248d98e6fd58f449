"""Checks for the envs' and tasks' constructor constants, so that a bad one fails at construction.

Unchecked, a NaN reward constant gives NaN rewards for a whole run, a negative margin fails only
at the first step, a NaN goal bound only at the first reset, and `True` silently acts as 1.0.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Literal

import numpy as np

Sign = Literal["any", "positive", "non-negative"]
_SIGN_WORDS: dict[str, str] = {"any": "", "positive": " and > 0", "non-negative": " and >= 0"}


def check_real(name: str, value: object, sign: Sign = "any") -> float:
    """`value` as a float if it is a finite real number of the required sign; raises otherwise.

    TypeError for a non-number or a bool, ValueError for NaN, inf or the wrong sign; both name
    the parameter and the bad value.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    number = float(value)
    if not (
        math.isfinite(number)
        and (sign != "positive" or number > 0)
        and (sign != "non-negative" or number >= 0)
    ):
        raise ValueError(f"{name} must be finite{_SIGN_WORDS[sign]}, got {value!r}")
    return number


def check_real_vector(name: str, value: object, size: int) -> np.ndarray:
    """`value` as a float64 array of shape (size,) with finite entries; raises ValueError naming
    the parameter and the bad value otherwise."""
    array = np.asarray(value)
    # dtype kinds i, u, f: ints and floats (not bools, complex numbers, strings or objects).
    if array.shape != (size,) or array.dtype.kind not in "iuf" or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {size} finite real numbers, got {value!r}")
    return array.astype(np.float64)
