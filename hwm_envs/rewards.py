"""`tolerance()` and the reward terms HumanoidBench's tasks share.

`tolerance` re-implements `dm_control.utils.rewards.tolerance` (the function every HumanoidBench
reward is built from) so that HWM needs no dm_control. The shared terms below are HumanoidBench's
`standing`, `upright` and `small_control` with their published constants as defaults.
"""

from __future__ import annotations

import math

import numpy as np

_SIGMOIDS = (
    "gaussian",
    "linear",
    "quadratic",
    "hyperbolic",
    "long_tail",
    "reciprocal",
    "cosine",
    "tanh_squared",
)


def _sigmoid(d: np.ndarray, value_at_margin: float, kind: str) -> np.ndarray:
    """Maps a distance in margin units (d >= 0) to [0, 1], with `value_at_margin` at d = 1."""
    v = value_at_margin
    if kind == "gaussian":
        return np.exp(np.square(d) * math.log(v))  # = exp(-0.5 (d sqrt(-2 ln v))^2)
    # linear and quadratic as dm_control writes them, "1 - s where s < 1, else 0": a NaN d gives 0.
    if kind == "linear":
        s = d * (1.0 - v)
        return np.where(s < 1.0, 1.0 - s, 0.0)
    if kind == "quadratic":
        s = np.square(d) * (1.0 - v)
        return np.where(s < 1.0, 1.0 - s, 0.0)
    if kind == "hyperbolic":
        return 1.0 / np.cosh(d * math.acosh(1.0 / v))
    if kind == "long_tail":
        return 1.0 / (np.square(d) * (1.0 / v - 1.0) + 1.0)
    if kind == "reciprocal":
        return 1.0 / (d * (1.0 / v - 1.0) + 1.0)
    if kind == "cosine":
        scaled = d * math.acos(2.0 * v - 1.0) / math.pi
        return np.where(scaled < 1.0, (1.0 + np.cos(math.pi * scaled)) / 2.0, 0.0)
    if kind == "tanh_squared":
        return 1.0 - np.square(np.tanh(d * math.atanh(math.sqrt(1.0 - v))))
    raise ValueError(f"unknown sigmoid {kind!r}; choose one of {_SIGMOIDS}")


def _sigmoid_scalar(d: float, v: float, kind: str) -> float:
    """`_sigmoid` for one float with `math`: the reward hot path calls it several times a step
    and numpy costs ~10 us per scalar call. Covers the sigmoids HWM's rewards use."""
    if kind == "gaussian":
        return math.exp(d * d * math.log(v))  # = exp(-0.5 (d sqrt(-2 ln v))^2)
    if kind == "linear":
        s = d * (1.0 - v)
        return 1.0 - s if s < 1.0 else 0.0
    if kind == "quadratic":
        s = d * d * (1.0 - v)
        return 1.0 - s if s < 1.0 else 0.0
    return float(_sigmoid(np.float64(d), v, kind))


def tolerance(
    x: float | np.ndarray,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> float | np.ndarray:
    """1 inside `bounds`, decaying with the distance to the nearest bound outside them.

    With `margin == 0` the result is 1 inside and 0 outside; otherwise the distance is measured in
    units of `margin` and shaped by `sigmoid`, so that it equals `value_at_margin` one margin away.
    Same contract and numbers as dm_control's `rewards.tolerance`, non-finite x included (an
    infinite x on an infinite bound is inside; a NaN x gives 0 with margin 0 and the linear,
    quadratic and cosine sigmoids, NaN with the others); a float in gives a float out.
    """
    lower, upper = bounds
    if lower > upper:
        raise ValueError(f"lower bound {lower} must not exceed upper bound {upper}")
    if not margin >= 0:  # (NaN too)
        raise ValueError(f"margin must be non-negative, got {margin}")
    if sigmoid not in _SIGMOIDS:
        raise ValueError(f"unknown sigmoid {sigmoid!r}; choose one of {_SIGMOIDS}")
    # As dm_control: sigmoids that reach 0 accept value_at_margin = 0; the others need (0, 1).
    zero_ok = sigmoid in ("linear", "quadratic", "cosine")
    lowest_ok = value_at_margin >= 0.0 if zero_ok else value_at_margin > 0.0
    if margin > 0 and not (lowest_ok and value_at_margin < 1.0):
        raise ValueError(f"value_at_margin={value_at_margin} is out of range for {sigmoid!r}")
    # Distance outside the bounds (<= 0 inside); every sigmoid is 1 at distance 0. Inside is
    # tested as such (not by the distance's sign) and fmax skips NaN: an infinite x on an infinite
    # bound makes one difference inf - inf = NaN.
    if isinstance(x, (float, int, np.floating, np.integer)):
        if lower <= x <= upper:
            return 1.0
        outside = max(lower - x, x - upper)  # no NaN here unless x is NaN
        if margin == 0:
            return 0.0
        return _sigmoid_scalar(max(outside, 0.0) / margin, value_at_margin, sigmoid)
    x = np.asarray(x, dtype=np.float64)
    outside = np.fmax(lower - x, x - upper)
    if margin == 0:
        return np.where(outside <= 0, 1.0, 0.0)
    return _sigmoid(np.maximum(outside, 0.0) * (1.0 / margin), value_at_margin, sigmoid)


# HumanoidBench constants (humanoid_bench/envs/basic_locomotion_envs.py).
STAND_HEIGHT = 1.65
UPRIGHT_THRESHOLD = 0.9


def standing(head_height: float, stand_height: float = STAND_HEIGHT) -> float:
    """Gaussian in head height: 1 at or above `stand_height`, 0.1 a quarter below it."""
    return tolerance(head_height, bounds=(stand_height, float("inf")), margin=stand_height / 4)


def upright(torso_zz: float, margin: float = 1.9) -> float:
    """Linear in the torso's z-axis z component: 1 above 0.9, 0 at `0.9 - margin`."""
    return tolerance(
        torso_zz,
        bounds=(UPRIGHT_THRESHOLD, float("inf")),
        sigmoid="linear",
        margin=margin,
        value_at_margin=0.0,
    )


def small_control(actuator_force: np.ndarray, margin: float = 10.0) -> float:
    """HumanoidBench's control term: (4 + mean_i tol(f_i, (0, 0), margin, quadratic, 0)) / 5.

    That tolerance is exactly 1 - min((f/margin)^2, 1); written so, it costs three numpy calls
    instead of ten on the env's hot path (a test checks it against `tolerance`).
    """
    scaled = actuator_force * (1.0 / margin)
    penalty = float(np.minimum(scaled * scaled, 1.0).sum()) / scaled.size
    return (5.0 - penalty) / 5.0
