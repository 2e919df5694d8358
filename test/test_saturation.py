"""Tests of the saturation functions of Definition 1 and the Lemma 5 constants.

Each family in ``FAMILIES`` is checked against properties (1a)-(1f) of
Definition 1 on hypothesis-drawn levels and arguments, its derivatives
against finite differences, and ``alpha``, ``beta``, ``phi`` against
brute-force maxima on a dense grid (and the tanh closed forms).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.law.saturation import FAMILIES, Saturation

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

REL = 1e-12  # floating-point slack on the inequalities of Definition 1

levels = st.floats(min_value=0.01, max_value=100.0, allow_nan=False, allow_infinity=False)
# arguments from tiny to very large magnitude (no subnormals: s/M would underflow)
arguments = st.floats(
    min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False, allow_subnormal=False
)
scaled = st.floats(min_value=-30.0, max_value=30.0, allow_nan=False, allow_subnormal=False)

family_param = pytest.mark.parametrize("family", FAMILIES)
fast = settings(max_examples=40, deadline=None)


# ---------------------------------------------------------------- (1a)-(1f)


@family_param
@given(M=levels)
@fast
def test_saturation_is_zero_at_origin(family, M):
    sat = Saturation(M, family)
    assert sat.value(0.0) == 0.0
    assert sat.d2(0.0) == 0.0


@family_param
@given(M=levels, s=arguments)
@fast
def test_saturation_has_sign_of_argument(family, M, s):
    """(1b) s σ(s) > 0 for s ≠ 0 (checked as equal signs: s·σ(s) underflows)."""
    sat = Saturation(M, family)
    v = float(sat.value(s))
    if s == 0.0:
        assert v == 0.0
    else:
        assert np.sign(v) == np.sign(s)
        assert v * s >= 0.0


@family_param
@given(M=levels, s=arguments)
@fast
def test_saturation_is_bounded_by_level(family, M, s):
    sat = Saturation(M, family)
    assert abs(float(sat.value(s))) <= M * (1.0 + REL)


@family_param
@given(M=levels)
@fast
def test_saturation_tends_to_plus_minus_level(family, M):
    """(1c) σ(±∞) = ±M: the gap to ±M shrinks monotonically and vanishes."""
    sat = Saturation(M, family)
    xs = M * 10.0 ** np.arange(0, 13)
    gaps = M - sat.value(xs)
    assert np.all(gaps >= -REL * M)
    assert np.all(np.diff(gaps) <= REL * M)
    assert gaps[-1] <= 1e-9 * M
    np.testing.assert_allclose(sat.value(-xs), -sat.value(xs), rtol=0, atol=0)
    assert abs(float(sat.value(-1e15 * M)) + M) <= 1e-9 * M


@family_param
@given(M=levels, s=arguments)
@fast
def test_first_derivative_bounded_by_min_one_and_level_over_twice_argument(family, M, s):
    """(1d) 0 ≤ σ'(s) ≤ min(1, M/|2s|) everywhere (σ' may underflow far out)."""
    sat = Saturation(M, family)
    d = float(sat.d1(s))
    bound = 1.0 if s == 0.0 else min(1.0, M / abs(2.0 * s))
    assert 0.0 <= d <= bound * (1.0 + REL)


@family_param
@given(M=levels, x=scaled)
@fast
def test_first_derivative_strictly_positive(family, M, x):
    """(1d) σ'(s) > 0 strictly, for |s/M| ≤ 30 where no underflow occurs."""
    sat = Saturation(M, family)
    s = M * x
    d = float(sat.d1(s))
    assert d > 0.0
    bound = 1.0 if s == 0.0 else min(1.0, M / abs(2.0 * s))
    assert d <= bound * (1.0 + REL)


@family_param
@given(M=levels, s=arguments)
@fast
def test_second_derivative_nonpositive_for_nonnegative_argument(family, M, s):
    """(1e) σ''(s) ≤ 0 for s ≥ 0 (and, by oddness, ≥ 0 for s ≤ 0)."""
    sat = Saturation(M, family)
    a = abs(s)
    assert float(sat.d2(a)) <= 0.0
    assert float(sat.d2(-a)) >= 0.0


@family_param
@given(M=levels, s=arguments)
@fast
def test_second_derivative_bounded_by_inverse_level(family, M, s):
    """(1f) |σ''(s)| ≤ 1/M."""
    sat = Saturation(M, family)
    assert abs(float(sat.d2(s))) <= (1.0 / M) * (1.0 + REL)


@family_param
def test_second_derivative_bound_is_respected_on_dense_grid(family):
    """(1f) on a dense grid around the peak of |σ''|, not only at random points."""
    for M in (0.01, 1.0, 37.0):
        sat = Saturation(M, family)
        s = M * np.linspace(-5.0, 5.0, 200001)
        assert np.max(np.abs(sat.d2(s))) * M <= 1.0 + REL


@family_param
@given(M=levels, s=arguments)
@fast
def test_saturation_is_odd_with_even_slope_and_odd_curvature(family, M, s):
    sat = Saturation(M, family)
    assert float(sat.value(-s)) == -float(sat.value(s))
    assert float(sat.d1(-s)) == float(sat.d1(s))
    assert float(sat.d2(-s)) == -float(sat.d2(s))


@family_param
@given(M=levels, x=scaled)
@fast
def test_saturation_is_strictly_increasing(family, M, x):
    sat = Saturation(M, family)
    s = M * x
    h = M * 1e-3
    # σ is strictly increasing; in floating point tanh reaches 1 - 1ulp far out,
    # so demand strictness only where the increment exceeds rounding
    if abs(x) <= 5.0:
        assert float(sat.value(s + h)) > float(sat.value(s))
    assert float(sat.value(s + h)) >= float(sat.value(s))


@family_param
def test_saturation_applies_per_component(family):
    sat = Saturation(2.5, family)
    s = np.array([[-7.0, -0.3, 0.0], [0.1, 2.5, 40.0]])
    for fun in (sat.value, sat.d1, sat.d2):
        out = fun(s)
        assert out.shape == s.shape
        expected = np.array([[float(fun(v)) for v in row] for row in s])
        np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(sat(s), sat.value(s))


# ------------------------------------------------------------- derivatives


@family_param
@given(M=levels, x=st.floats(min_value=-20.0, max_value=20.0, allow_nan=False))
@settings(max_examples=50, deadline=None)
def test_first_derivative_matches_central_difference(family, M, x):
    sat = Saturation(M, family)
    s = M * x
    h = 1e-5 * M
    fd = (float(sat.value(s + h)) - float(sat.value(s - h))) / (2.0 * h)
    assert abs(float(sat.d1(s)) - fd) <= 1e-8


@family_param
@given(M=levels, x=st.floats(min_value=-20.0, max_value=20.0, allow_nan=False))
@settings(max_examples=50, deadline=None)
def test_second_derivative_matches_central_difference_of_first(family, M, x):
    sat = Saturation(M, family)
    s = M * x
    h = 1e-5 * M
    fd = (float(sat.d1(s + h)) - float(sat.d1(s - h))) / (2.0 * h)
    # σ'' scales as 1/M: compare the dimensionless M σ''
    assert abs(M * float(sat.d2(s)) - M * fd) <= 1e-8


# --------------------------------------------------------- Lemma 5 constants

GRID = np.linspace(-30.0, 30.0, 600001)  # s/M, step 1e-4


def _brute_force_constants(sat):
    s = sat.M * GRID
    v, d1, d2 = sat.value(s), sat.d1(s), sat.d2(s)
    return (float(np.max(np.abs(d1 * v))), float(np.max(np.abs(d2 * v * v))), float(np.max(np.abs(d2 * v))))


@family_param
@pytest.mark.parametrize("M", [0.01, 0.3, 1.0, 4.0, 100.0])
def test_lemma5_constants_match_brute_force_maxima(family, M):
    sat = Saturation(M, family)
    a, b, p = _brute_force_constants(sat)
    for name, got, grid_max in (("alpha", sat.alpha, a), ("beta", sat.beta, b), ("phi", sat.phi, p)):
        # the grid maximum cannot exceed the true maximum ...
        assert grid_max <= got * (1.0 + 1e-9), name
        # ... and a grid of step 1e-4 M gets within ~1e-8 of it
        assert got <= grid_max * (1.0 + 1e-6), name


@family_param
def test_lemma5_constants_scale_with_level(family):
    """α and β scale with M, φ is level independent."""
    ref = Saturation(1.0, family)
    for M in (0.01, 0.5, 3.0, 100.0):
        sat = Saturation(M, family)
        assert sat.alpha == pytest.approx(M * ref.alpha, rel=1e-12)
        assert sat.beta == pytest.approx(M * ref.beta, rel=1e-12)
        assert sat.phi == pytest.approx(ref.phi, rel=1e-12)


@pytest.mark.parametrize("M", [0.01, 0.3, 1.0, 4.0, 100.0])
def test_tanh_constants_equal_closed_forms(M):
    sat = Saturation(M, "tanh")
    assert sat.alpha == pytest.approx(2.0 * M / (3.0 * math.sqrt(3.0)), rel=1e-12)
    assert sat.beta == pytest.approx(12.0 * math.sqrt(3.0) * M / (25.0 * math.sqrt(5.0)), rel=1e-12)
    assert sat.phi == pytest.approx(0.5, rel=1e-12)
    a, b, p = _brute_force_constants(sat)
    assert a == pytest.approx(2.0 * M / (3.0 * math.sqrt(3.0)), rel=1e-7)
    assert b == pytest.approx(12.0 * math.sqrt(3.0) * M / (25.0 * math.sqrt(5.0)), rel=1e-7)
    assert p == pytest.approx(0.5, rel=1e-7)


def test_default_family_is_tanh():
    sat = Saturation(2.0)
    assert sat.family == "tanh"
    assert float(sat.value(1.3)) == pytest.approx(2.0 * math.tanh(1.3 / 2.0), rel=1e-15)


# ------------------------------------------------------------------- ratio


@family_param
@given(M1=levels, M2=levels)
@fast
def test_ratio_is_level_independent(family, M1, M2):
    r1 = Saturation(M1, family).ratio
    r2 = Saturation(M2, family).ratio
    assert r1 == pytest.approx(r2, rel=1e-12)
    assert r1 > 1.0


@given(M=levels)
@fast
def test_tanh_ratio_is_inverse_tanh_one(M):
    sat = Saturation(M, "tanh")
    assert sat.ratio == pytest.approx(1.0 / math.tanh(1.0), rel=1e-12)
    assert sat.sigma_M == pytest.approx(M * math.tanh(1.0), rel=1e-12)


# ------------------------------------------------------------- validation


def test_unknown_family_raises_value_error():
    with pytest.raises(ValueError):
        Saturation(1.0, "logistic")
    with pytest.raises(ValueError):
        Saturation(1.0, "")


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("M", [0.0, -0.0, -1e-9, -1.0, float("nan"), float("inf"), -float("inf")])
def test_nonpositive_or_nonfinite_level_raises_value_error(family, M):
    with pytest.raises(ValueError):
        Saturation(M, family)
