"""tolerance() against dm_control's formulas, and the shared HumanoidBench reward terms."""

import math

import numpy as np
import pytest

from hwm_envs import rewards
from hwm_envs.rewards import tolerance

SIGMOIDS = [
    "gaussian",
    "linear",
    "quadratic",
    "hyperbolic",
    "long_tail",
    "reciprocal",
    "cosine",
    "tanh_squared",
]


def reference_sigmoid(d: float, v: float, kind: str) -> float:
    """dm_control.utils.rewards._sigmoids, written out for one value."""
    if kind == "gaussian":
        return math.exp(-0.5 * (d * math.sqrt(-2 * math.log(v))) ** 2)
    if kind == "linear":
        s = d * (1 - v)
        return 1 - s if abs(s) < 1 else 0.0
    if kind == "quadratic":
        s = d * math.sqrt(1 - v)
        return 1 - s * s if abs(s) < 1 else 0.0
    if kind == "hyperbolic":
        return 1 / math.cosh(d * math.acosh(1 / v))
    if kind == "long_tail":
        return 1 / ((d * math.sqrt(1 / v - 1)) ** 2 + 1)
    if kind == "reciprocal":
        return 1 / (abs(d) * (1 / v - 1) + 1)
    if kind == "cosine":
        s = d * math.acos(2 * v - 1) / math.pi
        return (1 + math.cos(math.pi * s)) / 2 if abs(s) < 1 else 0.0
    if kind == "tanh_squared":
        return 1 - math.tanh(d * math.atanh(math.sqrt(1 - v))) ** 2
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", SIGMOIDS)
def test_tolerance_is_one_inside_and_value_at_margin_one_margin_out(kind):
    bounds, margin, v = (1.0, 2.0), 0.5, 0.1
    for x in (1.0, 1.5, 2.0):
        assert tolerance(x, bounds, margin, kind, v) == 1.0
    assert tolerance(2.5, bounds, margin, kind, v) == pytest.approx(v)
    assert tolerance(0.5, bounds, margin, kind, v) == pytest.approx(v)


@pytest.mark.parametrize("kind", SIGMOIDS)
def test_tolerance_matches_dm_control_formula_scalar_and_array(kind):
    bounds, margin, v = (-0.3, 0.7), 1.3, 0.2
    xs = np.linspace(-5, 5, 101)
    expected = []
    for x in xs:
        d = max(bounds[0] - x, x - bounds[1], 0.0) / margin
        expected.append(1.0 if d == 0 else reference_sigmoid(d, v, kind))
    scalar = [tolerance(float(x), bounds, margin, kind, v) for x in xs]
    array = tolerance(xs, bounds, margin, kind, v)
    np.testing.assert_allclose(scalar, expected, atol=1e-12)
    np.testing.assert_allclose(array, expected, atol=1e-12)
    assert isinstance(scalar[0], float)


def test_tolerance_zero_margin_is_an_indicator():
    assert tolerance(0.5, (0, 1)) == 1.0
    assert tolerance(1.5, (0, 1)) == 0.0
    np.testing.assert_array_equal(tolerance(np.array([-1.0, 0.0, 2.0]), (0, 1)), [0, 1, 0])


def test_linear_with_zero_value_reaches_zero_at_margin():
    # HumanoidBench's `move` and `upright` use linear with value_at_margin = 0.
    assert tolerance(0.0, (1.0, math.inf), 1.0, "linear", 0.0) == 0.0
    assert tolerance(0.25, (1.0, math.inf), 1.0, "linear", 0.0) == pytest.approx(0.25)
    assert tolerance(-3.0, (1.0, math.inf), 1.0, "linear", 0.0) == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"bounds": (1.0, 0.0)},
        {"margin": -1.0},
        {"sigmoid": "sigmoid"},
        {"margin": 1.0, "sigmoid": "gaussian", "value_at_margin": 0.0},
        {"margin": 1.0, "sigmoid": "linear", "value_at_margin": 1.0},
    ],
)
def test_tolerance_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        tolerance(0.3, **kwargs)


def test_standing_upright_and_small_control_constants():
    # standing: gaussian, 1 at >= 1.65, 0.1 at 1.65 - 1.65/4 = 1.2375.
    assert rewards.standing(1.68) == 1.0
    assert rewards.standing(1.2375) == pytest.approx(0.1)
    # upright: linear from 1 at zz = 0.9 to 0 at zz = -1 (margin 1.9).
    assert rewards.upright(0.95) == 1.0
    assert rewards.upright(-1.0) == pytest.approx(0.0)
    assert rewards.upright(-0.05) == pytest.approx(0.5)
    # small_control: (4 + mean(max(0, 1 - (f/10)^2))) / 5.
    forces = np.array([0.0, 5.0, 10.0, 20.0])
    assert rewards.small_control(forces) == pytest.approx((4 + (1 + 0.75 + 0 + 0) / 4) / 5)
    assert rewards.small_control(np.zeros(19)) == 1.0
    assert rewards.small_control(np.full(19, 100.0)) == pytest.approx(0.8)


def test_small_control_equals_the_tolerance_it_stands_for():
    forces = np.random.default_rng(0).normal(0, 12, size=(50, 19))
    for f in forces:
        per_actuator = tolerance(f, (0.0, 0.0), 10.0, "quadratic", 0.0)
        assert rewards.small_control(f) == pytest.approx((4 + per_actuator.mean()) / 5, abs=1e-12)
