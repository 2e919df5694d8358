"""Tests of the rotor allocation (9) and the rotor sufficiency relations."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.law.allocation import Allocation

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

G = 9.81
fast = settings(max_examples=50, deadline=None)

arm = st.floats(0.05, 0.5)
coef = st.floats(0.005, 0.05)
tmax = st.floats(1.0, 10.0)


@st.composite
def allocations(draw):
    return Allocation(draw(arm), tuple(draw(coef) for _ in range(4)), tuple(draw(tmax) for _ in range(4)))


def vertices(alloc):
    """All 16 corners of the rotor box ∏[0, Ti,max]."""
    T = np.asarray(alloc.rotor_thrust_max, float)
    return np.array([np.where(bits, T, 0.0) for bits in itertools.product([0, 1], repeat=4)])


def producible_bounds(alloc):
    """Per-row [min, max] of A·T over the rotor box (attained at corners)."""
    W = vertices(alloc) @ alloc.matrix.T
    return W.min(axis=0), W.max(axis=0)


# --------------------------------------------------------------- matrix


@given(alloc=allocations())
@fast
def test_allocation_matrix_rows_match_equation_9(alloc):
    L = alloc.arm_length
    c1, c2, c3, c4 = alloc.yaw_coefficients
    A = alloc.matrix
    np.testing.assert_array_equal(A[0], [1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(A[1], [L, -L, -L, L])
    np.testing.assert_array_equal(A[2], [-L, -L, L, L])
    np.testing.assert_array_equal(A[3], [c1, -c2, c3, -c4])
    assert abs(np.linalg.det(A)) > 0.0


def test_rotor_layout_gives_right_handed_torques():
    """FLU body: rotors 1, 4 sit on +y, so lifting them rolls about +x;
    rotors 3, 4 sit on -x, so lifting them gives r × F = (y F, L F, 0), +pitch."""
    alloc = Allocation(0.1, (0.01,) * 4, (5.0,) * 4)
    _, tau = alloc.wrench_from_rotors([1.0, 0.0, 0.0, 1.0])
    assert tau[0] > 0 and tau[1] == 0
    _, tau = alloc.wrench_from_rotors([0.0, 0.0, 1.0, 1.0])
    assert tau[1] > 0 and tau[0] == 0


# ------------------------------------------------------------ round trips


@given(
    alloc=allocations(),
    thrust=st.floats(0.0, 30.0),
    torque=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
)
@fast
def test_wrench_to_rotors_to_wrench_round_trip(alloc, thrust, torque):
    rotors = alloc.rotors_from_wrench(thrust, torque)
    T, tau = alloc.wrench_from_rotors(rotors)
    assert T == pytest.approx(thrust, abs=1e-9)
    np.testing.assert_allclose(tau, torque, atol=1e-9)


@given(alloc=allocations(), frac=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
@fast
def test_rotors_to_wrench_to_rotors_round_trip(alloc, frac):
    rotors = np.array(frac) * np.asarray(alloc.rotor_thrust_max)
    T, tau = alloc.wrench_from_rotors(rotors)
    np.testing.assert_allclose(alloc.rotors_from_wrench(T, tau), rotors, atol=1e-9)


@given(alloc=allocations(), frac=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
@fast
def test_wrench_from_rotors_is_matrix_product(alloc, frac):
    rotors = np.array(frac) * np.asarray(alloc.rotor_thrust_max)
    T, tau = alloc.wrench_from_rotors(rotors)
    w = alloc.matrix @ rotors
    assert isinstance(T, float)
    assert T == w[0]
    np.testing.assert_array_equal(tau, w[1:])


# ------------------------------------------------------------- saturation


@given(alloc=allocations(), rotors=st.lists(st.floats(-20.0, 20.0), min_size=4, max_size=4))
@fast
def test_saturate_clips_each_rotor_to_its_range(alloc, rotors):
    Tm = np.asarray(alloc.rotor_thrust_max)
    r = np.array(rotors)
    out = alloc.saturate(r)
    assert np.all(out >= 0.0) and np.all(out <= Tm)
    inside = (r >= 0.0) & (r <= Tm)
    np.testing.assert_array_equal(out[inside], r[inside])
    np.testing.assert_array_equal(out[r < 0.0], 0.0)
    np.testing.assert_array_equal(out[r > Tm], Tm[r > Tm])


@given(
    alloc=allocations(),
    thrust=st.floats(-5.0, 60.0),
    torque=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
)
@fast
def test_clipped_wrench_stays_inside_producible_set(alloc, thrust, torque):
    rotors = alloc.saturate(alloc.rotors_from_wrench(thrust, torque))
    T, tau = alloc.wrench_from_rotors(rotors)
    lo, hi = producible_bounds(alloc)
    w = np.concatenate(([T], tau))
    assert np.all(w >= lo - 1e-9) and np.all(w <= hi + 1e-9)
    # the clipped wrench is exactly what the clipped rotors produce
    np.testing.assert_allclose(alloc.rotors_from_wrench(T, tau), rotors, atol=1e-9)


def test_wrench_needing_negative_rotor_thrust_is_clipped_to_zero():
    alloc = Allocation(0.1, (0.02, 0.02, 0.02, 0.02), (4.0,) * 4)
    # little thrust, large yaw torque: rotors 2 and 4 would have to pull down
    rotors = alloc.rotors_from_wrench(1.0, [0.0, 0.0, 0.05])
    assert np.min(rotors) < 0.0
    sat = alloc.saturate(rotors)
    assert np.all(sat >= 0.0)
    T, tau = alloc.wrench_from_rotors(sat)
    assert 0.0 <= T <= 16.0
    assert tau[2] <= 0.02 * (4.0 + 4.0) + 1e-12


def test_wrench_needing_excess_rotor_thrust_is_clipped_to_maximum():
    alloc = Allocation(0.1, (0.02, 0.02, 0.02, 0.02), (4.0,) * 4)
    rotors = alloc.rotors_from_wrench(15.0, [0.2, 0.0, 0.0])  # rotors 1, 4 beyond 4 N
    assert np.max(rotors) > 4.0
    sat = alloc.saturate(rotors)
    assert np.all(sat <= 4.0) and np.all(sat >= 0.0)
    T, tau = alloc.wrench_from_rotors(sat)
    assert T <= 16.0 + 1e-12
    assert abs(tau[0]) <= 0.1 * 8.0 + 1e-12


# -------------------------------------------------------------- hover


@given(L=arm, c=coef, Tm=tmax, mass=st.floats(0.1, 2.0))
@fast
def test_hover_thrust_with_zero_torque_gives_equal_rotor_thrusts(L, c, Tm, mass):
    alloc = Allocation(L, (c, c, c, c), (Tm,) * 4)
    rotors = alloc.rotors_from_wrench(mass * G, np.zeros(3))
    np.testing.assert_allclose(rotors, mass * G / 4.0, rtol=1e-12)


def test_hover_of_paper_mass_with_illustrative_rotors():
    """m = 0.460 kg (paper); L, ci, Ti,max are illustrative (config-like) values."""
    alloc = Allocation(0.12, (0.14,) * 4, (3.0,) * 4)
    rotors = alloc.rotors_from_wrench(0.460 * G, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(rotors, 0.460 * G / 4.0, rtol=1e-12)
    np.testing.assert_array_equal(alloc.saturate(rotors), rotors)


# ------------------------------------------------------------ sufficiency


@given(alloc=allocations())
@fast
def test_sufficiency_returns_four_named_relations(alloc):
    rel = alloc.sufficiency(1.0, (0.01, 0.01, 0.001))
    assert len(rel) == 4
    names = [r[0] for r in rel]
    for prefix, name in zip(("rotor_thrust", "rotor_roll", "rotor_pitch", "rotor_yaw"), names):
        assert name.startswith(prefix)
    assert len(set(names)) == 4
    for name, lhs, rhs in rel:
        assert isinstance(name, str) and isinstance(lhs, float) and isinstance(rhs, float)


@given(alloc=allocations())
@fast
def test_sufficiency_bounds_are_largest_symmetric_producible_wrench(alloc):
    """Each rhs equals min(max, -min) of the matching row of A over the rotor box."""
    lo, hi = producible_bounds(alloc)
    rel = alloc.sufficiency(1.0, (0.0, 0.0, 0.0))
    assert rel[0][2] == pytest.approx(hi[0], rel=1e-12)
    for i in (1, 2, 3):
        assert rel[i][2] == pytest.approx(min(hi[i], -lo[i]), rel=1e-12)


@given(alloc=allocations(), excess=st.floats(1.001, 3.0))
@fast
def test_sufficiency_flags_roll_torque_above_arm_times_rotor_pair(alloc, excess):
    T = alloc.rotor_thrust_max
    L = alloc.arm_length
    roll_cap = L * min(T[0] + T[3], T[1] + T[2])
    rel = {
        name.split(":")[0]: (lhs, rhs)
        for name, lhs, rhs in alloc.sufficiency(0.5 * sum(T), (excess * roll_cap, 0.0, 0.0))
    }
    lhs, rhs = rel["rotor_roll"]
    assert lhs == pytest.approx(excess * roll_cap)
    assert rhs == pytest.approx(roll_cap)
    assert lhs > rhs
    for other in ("rotor_thrust", "rotor_pitch", "rotor_yaw"):
        assert rel[other][0] <= rel[other][1]


@given(alloc=allocations())
@fast
def test_sufficiency_flags_each_violated_relation_separately(alloc):
    ok = alloc.sufficiency(0.0, (0.0, 0.0, 0.0))
    caps = [rhs for _, _, rhs in ok]
    assert all(lhs <= rhs for _, lhs, rhs in ok)
    for i in range(4):
        limits = [0.0, 0.0, 0.0, 0.0]
        limits[i] = 1.01 * caps[i]
        rel = alloc.sufficiency(limits[0], limits[1:])
        violated = [lhs > rhs for _, lhs, rhs in rel]
        assert violated == [j == i for j in range(4)]


@given(
    allocations(),
    st.floats(0.0, 4.0),
    st.floats(0.0, 8.0),
    st.lists(st.floats(0.0, 0.3), min_size=3, max_size=3),
)
@fast
def test_wrench_extremes_bound_every_wrench_of_the_box_and_are_reached(alloc, t_lo, dt, tau):
    """Each rotor is affine in (T, τ): over T in [T_lo, T_hi], |τi| ≤ τ̄i its least and
    greatest values are at vertices, which wrench_extremes finds; random wrenches of the box
    stay between them."""
    t_hi = t_lo + dt
    lo, hi = alloc.wrench_extremes(t_lo, t_hi, tau)
    rng = np.random.default_rng(0)
    T = rng.uniform(t_lo, t_hi, 200)
    taus = rng.uniform(-1.0, 1.0, (200, 3)) * np.asarray(tau)
    rot = np.array([alloc.rotors_from_wrench(t, q) for t, q in zip(T, taus)])
    assert np.all(rot >= lo - 1e-9) and np.all(rot <= hi + 1e-9)
    corners = np.array(
        [
            alloc.rotors_from_wrench(t, np.asarray(s) * tau)
            for t in (t_lo, t_hi)
            for s in itertools.product([-1, 1], repeat=3)
        ]
    )
    assert np.allclose(corners.min(axis=0), lo) and np.allclose(corners.max(axis=0), hi)


@given(allocations(), st.lists(st.floats(0.0, 0.3), min_size=3, max_size=3))
@fast
def test_least_thrust_for_is_where_every_torque_allocates_with_rotors_at_least_0(alloc, tau):
    t = alloc.least_thrust_for(tau)
    lo, _ = alloc.wrench_extremes(t, t, tau)
    assert np.min(lo) == pytest.approx(0.0, abs=1e-9)
    lo_below, _ = alloc.wrench_extremes(0.99 * t, 0.99 * t, tau)
    assert t < 1e-300 or np.min(lo_below) < 0.0  # (a subnormal torque: 0.99 t rounds to t)
