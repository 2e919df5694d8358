"""Tests of the rotation / MRP toolkit (Section 2 of the paper)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.law.rotation import (
    euler_zyx_rates_many,
    euler_zyx_to_rot,
    euler_zyx_to_rot_many,
    exp_so3,
    mrp_kinematics,
    mrp_to_quat,
    mrp_to_rot,
    orthonormalize,
    quat_multiply,
    quat_to_mrp,
    quat_to_mrp_shadow,
    quat_to_rot,
    quat_to_rot_many,
    rot_to_euler_zyx,
    rot_to_euler_zyx_many,
    rot_to_quat,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
    rotation_angle_many,
    shadow,
    skew,
    vee,
    wrap_angle,
)

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

fast = settings(max_examples=40, deadline=None)

coord = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_subnormal=False)


@st.composite
def unit_quaternions(draw):
    """Four normals (from a drawn seed) or four drawn floats, normalised."""
    if draw(st.booleans()):
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        v = rng.standard_normal(4)
    else:
        v = np.array(
            draw(
                st.lists(st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False), min_size=4, max_size=4)
            )
        )
    n = np.linalg.norm(v)
    assume(n > 1e-3)
    return v / n


vectors = st.lists(coord, min_size=3, max_size=3).map(np.array)


@st.composite
def mrps(draw, max_norm=5.0):
    v = draw(vectors)
    n = np.linalg.norm(v)
    if n > max_norm:
        v = v * (max_norm / n)
    return v


def is_rotation(R, tol=1e-10):
    return np.allclose(R.T @ R, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol


expm_so3 = exp_so3


# ----------------------------------------------------------- MRP and shadow


@given(q=unit_quaternions())
@fast
def test_mrp_and_shadow_mrp_give_same_rotation(q):
    assume(abs(q[0]) < 1.0 - 1e-6)
    R1 = mrp_to_rot(quat_to_mrp(q))
    R2 = mrp_to_rot(quat_to_mrp_shadow(q))
    R3 = mrp_to_rot(quat_to_mrp(-q))
    np.testing.assert_allclose(R1, R2, atol=1e-9)
    np.testing.assert_allclose(R2, R3, atol=0)


@given(q=unit_quaternions())
@fast
def test_mrp_to_rot_of_quat_to_mrp_equals_quat_to_rot(q):
    assume(q[0] > -1.0 + 1e-6)
    R = quat_to_rot(q)
    assert is_rotation(R)
    np.testing.assert_allclose(mrp_to_rot(quat_to_mrp(q)), R, atol=1e-9)


@given(theta=vectors)
@fast
def test_mrp_to_rot_returns_rotation(theta):
    assert is_rotation(mrp_to_rot(theta), tol=1e-9)


@given(theta=vectors)
@fast
def test_shadow_map_is_involution(theta):
    assume(np.linalg.norm(theta) > 1e-3)
    np.testing.assert_allclose(shadow(shadow(theta)), theta, rtol=1e-12, atol=1e-14)


@given(theta=vectors)
@fast
def test_shadow_map_gives_same_rotation(theta):
    assume(np.linalg.norm(theta) > 1e-3)
    np.testing.assert_allclose(mrp_to_rot(shadow(theta)), mrp_to_rot(theta), atol=1e-9)


@given(theta=vectors)
@fast
def test_shadow_map_inverts_norm_and_flips_direction(theta):
    n = np.linalg.norm(theta)
    assume(n > 1e-3)
    s = shadow(theta)
    assert np.linalg.norm(s) == pytest.approx(1.0 / n, rel=1e-12)
    assert s @ theta < 0.0


@given(q=unit_quaternions())
@fast
def test_shadow_map_of_mrp_is_mrp_of_negated_quaternion(q):
    """Υ(ϕ(q)) = ϕ(-q)."""
    assume(0.05 < abs(q[0]) < 0.95)
    np.testing.assert_allclose(shadow(quat_to_mrp(q)), quat_to_mrp_shadow(q), rtol=1e-10, atol=1e-12)


def test_shadow_map_undefined_at_zero():
    with pytest.raises(ValueError):
        shadow(np.zeros(3))


def test_mrp_undefined_at_minus_identity_quaternion():
    with pytest.raises(ValueError):
        quat_to_mrp(np.array([-1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        quat_to_mrp_shadow(np.array([1.0, 0.0, 0.0, 0.0]))


@given(q=unit_quaternions())
@fast
def test_mrp_norm_at_most_one_for_nonnegative_scalar_part(q):
    q = q if q[0] >= 0.0 else -q
    assert np.linalg.norm(quat_to_mrp(q)) <= 1.0 + 1e-12


@given(q=unit_quaternions())
@fast
def test_mrp_norm_is_tan_quarter_angle(q):
    """‖ϕ(q)‖ = tan(θ/4) with θ = 2 acos(q0) the angle of the quaternion."""
    assume(q[0] > -0.99)
    th = 2.0 * math.atan2(np.linalg.norm(q[1:]), q[0])
    assert np.linalg.norm(quat_to_mrp(q)) == pytest.approx(math.tan(th / 4.0), rel=1e-9, abs=1e-12)


@given(q=unit_quaternions())
@fast
def test_mrp_to_quat_inverts_quat_to_mrp(q):
    assume(q[0] > -1.0 + 1e-6)
    np.testing.assert_allclose(mrp_to_quat(quat_to_mrp(q)), q, atol=1e-9)


@given(theta=vectors)
@fast
def test_quat_to_mrp_inverts_mrp_to_quat(theta):
    q = mrp_to_quat(theta)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(quat_to_mrp(q), theta, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(quat_to_rot(q), mrp_to_rot(theta), atol=1e-10)


# ----------------------------------------------------------- quaternions


@given(q=unit_quaternions())
@fast
def test_rot_to_quat_round_trip_up_to_sign(q):
    p = rot_to_quat(quat_to_rot(q))
    assert p[0] >= 0.0
    assert np.linalg.norm(p) == pytest.approx(1.0, abs=1e-12)
    assert min(np.linalg.norm(p - q), np.linalg.norm(p + q)) < 1e-9


@given(q=unit_quaternions())
@fast
def test_quat_to_rot_of_rot_to_quat_is_identity_on_rotations(q):
    R = quat_to_rot(q)
    np.testing.assert_allclose(quat_to_rot(rot_to_quat(R)), R, atol=1e-12)


@given(a=unit_quaternions(), b=unit_quaternions())
@fast
def test_quaternion_product_composes_rotations(a, b):
    np.testing.assert_allclose(quat_to_rot(quat_multiply(a, b)), quat_to_rot(a) @ quat_to_rot(b), atol=1e-12)


def test_quat_to_rot_of_elementary_rotations():
    for axis, rot in ((0, rot_x), (1, rot_y), (2, rot_z)):
        a = 0.7
        q = np.zeros(4)
        q[0] = math.cos(a / 2)
        q[1 + axis] = math.sin(a / 2)
        np.testing.assert_allclose(quat_to_rot(q), rot(a), atol=1e-15)
        theta = q[1:] / (1 + q[0])
        np.testing.assert_allclose(mrp_to_rot(theta), rot(a), atol=1e-14)


# ------------------------------------------------------------- kinematics


@given(theta=mrps(max_norm=10.0))
@fast
def test_kinematics_matrix_transpose_maps_mrp_to_scaled_mrp(theta):
    """4 T(ϑ)ᵀ ϑ = (1+‖ϑ‖²) ϑ."""
    T = mrp_kinematics(theta)
    n2 = theta @ theta
    np.testing.assert_allclose(4.0 * T.T @ theta, (1.0 + n2) * theta, rtol=1e-12, atol=1e-12)


@given(theta=mrps(max_norm=10.0))
@fast
def test_kinematics_matrix_is_scaled_orthogonal(theta):
    """T(ϑ)ᵀT(ϑ) = (1+‖ϑ‖²)²/16 I."""
    T = mrp_kinematics(theta)
    n2 = theta @ theta
    scale = (1.0 + n2) ** 2 / 16.0
    np.testing.assert_allclose(T.T @ T, scale * np.eye(3), rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(T @ T.T, scale * np.eye(3), rtol=0, atol=1e-12 * scale)


def test_kinematics_matrix_at_zero_is_quarter_identity():
    np.testing.assert_array_equal(mrp_kinematics(np.zeros(3)), 0.25 * np.eye(3))


@given(
    q0=unit_quaternions(),
    seed=st.integers(0, 2**32 - 1),
    rate=st.floats(0.1, 5.0),
    t0=st.floats(0.0, 2.0),
    use_shadow=st.booleans(),
)
@settings(max_examples=80, deadline=None)
def test_kinematics_matrix_matches_finite_difference_along_rotating_body(q0, seed, rate, t0, use_shadow):
    """ϑ̇ = T(ϑ) ω for R(t) = R0 exp([ω]× t) (body rate ω), in either MRP set."""
    rng = np.random.default_rng(seed)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    omega = rate * axis
    R0 = quat_to_rot(q0)

    def R(t):
        return R0 @ expm_so3(omega * t)

    q_ref = rot_to_quat(R(t0))
    if use_shadow:
        q_ref = -q_ref
        assume(1.0 + q_ref[0] > 0.05)  # keep the shadow MRP moderate

    def theta(t):
        q = rot_to_quat(R(t))
        if q @ q_ref < 0.0:  # the sign continuous with q(t0)
            q = -q
        return quat_to_mrp(q)

    h = 1e-6
    fd = (theta(t0 + h) - theta(t0 - h)) / (2.0 * h)
    th = theta(t0)
    pred = mrp_kinematics(th) @ omega
    assert np.linalg.norm(pred) == pytest.approx((1.0 + th @ th) / 4.0 * rate, rel=1e-12)
    assert np.linalg.norm(fd - pred) <= 1e-6 * np.linalg.norm(pred)


# ------------------------------------------------------------- skew / vee


@given(x=vectors, s=vectors)
@fast
def test_skew_matrix_product_is_cross_product(x, s):
    np.testing.assert_allclose(skew(x) @ s, np.cross(x, s), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(skew(x).T, -skew(x))


@given(x=vectors)
@fast
def test_vee_inverts_skew(x):
    np.testing.assert_array_equal(vee(skew(x)), x)


@given(m=st.lists(coord, min_size=9, max_size=9))
@fast
def test_skew_of_vee_is_skew_part(m):
    M = np.array(m).reshape(3, 3)
    np.testing.assert_allclose(skew(vee(M)), 0.5 * (M - M.T), rtol=1e-12, atol=1e-12)


# -------------------------------------------------------------- Euler ZYX


@given(
    roll=st.floats(-math.pi + 1e-6, math.pi - 1e-6),
    pitch=st.floats(-math.radians(89.0), math.radians(89.0)),
    yaw=st.floats(-math.pi + 1e-6, math.pi - 1e-6),
)
@fast
def test_euler_zyx_round_trip_away_from_gimbal_lock(roll, pitch, yaw):
    R = euler_zyx_to_rot(roll, pitch, yaw)
    assert is_rotation(R)
    np.testing.assert_allclose(R, rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), atol=0)
    np.testing.assert_allclose(rot_to_euler_zyx(R), [roll, pitch, yaw], atol=1e-9)


@given(q=unit_quaternions())
@fast
def test_rot_to_euler_zyx_reconstructs_rotation(q):
    R = quat_to_rot(q)
    assume(abs(R[2, 0]) < 0.999)
    np.testing.assert_allclose(euler_zyx_to_rot(*rot_to_euler_zyx(R)), R, atol=1e-9)


def test_euler_zyx_body_z_axis_for_pure_roll_of_180_degrees():
    R = euler_zyx_to_rot(math.pi, 0.0, 0.0)
    np.testing.assert_allclose(R @ np.array([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0], atol=1e-15)


# ---------------------------------------------------------- orthonormalize


@given(q=unit_quaternions(), seed=st.integers(0, 2**32 - 1), eps=st.floats(0.0, 0.1))
@fast
def test_orthonormalize_of_perturbed_rotation_returns_nearby_rotation(q, seed, eps):
    R = quat_to_rot(q)
    P = np.random.default_rng(seed).standard_normal((3, 3))
    out = orthonormalize(R + eps * P)
    assert is_rotation(out)
    assert rotation_angle(out.T @ R) <= 3.0 * eps * np.linalg.norm(P, 2) + 1e-7


@given(q=unit_quaternions())
@fast
def test_orthonormalize_leaves_rotation_unchanged(q):
    R = quat_to_rot(q)
    np.testing.assert_allclose(orthonormalize(R), R, atol=1e-12)


@given(seed=st.integers(0, 2**32 - 1))
@fast
def test_orthonormalize_of_arbitrary_matrix_returns_rotation(seed):
    M = np.random.default_rng(seed).standard_normal((3, 3))
    assert is_rotation(orthonormalize(M))
    assert is_rotation(orthonormalize(-np.eye(3)))


@given(q=unit_quaternions())
@fast
def test_rotation_angle_of_quaternion_rotation(q):
    th = 2.0 * math.atan2(np.linalg.norm(q[1:]), abs(q[0]))
    assert rotation_angle(quat_to_rot(q)) == pytest.approx(th, abs=1e-6)


# --------------------------------------- vectorised forms equal the scalar ones row by row


@st.composite
def quaternion_rows(draw, max_rows=12):
    """(N, 4) unit quaternions (w, x, y, z), N ≥ 1, from a drawn seed, with the edge cases
    (identity, half turns about each axis, gimbal lock) among them when drawn."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    q = rng.standard_normal((draw(st.integers(1, max_rows)), 4))
    if draw(st.booleans()):
        s = math.sqrt(0.5)
        q = np.vstack(
            [q, [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [s, 0, s, 0], [s, 0, -s, 0]]
        )  # the last two: pitch ±90°
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@given(q=quaternion_rows())
@fast
def test_vectorised_rotation_functions_equal_the_scalar_ones_row_by_row(q):
    R = quat_to_rot_many(q)
    rpy = rot_to_euler_zyx_many(R)
    R_back = euler_zyx_to_rot_many(rpy)
    ang = rotation_angle_many(R)
    assert R.shape == (len(q), 3, 3) and rpy.shape == (len(q), 3) and ang.shape == (len(q),)
    for i in range(len(q)):
        np.testing.assert_allclose(R[i], quat_to_rot(q[i]), rtol=0, atol=1e-15)
        np.testing.assert_allclose(rpy[i], rot_to_euler_zyx(R[i]), rtol=0, atol=1e-15)
        np.testing.assert_allclose(R_back[i], euler_zyx_to_rot(*rpy[i]), rtol=0, atol=1e-15)
        assert ang[i] == pytest.approx(rotation_angle(R[i]), abs=1e-15)


@given(q=quaternion_rows(), seed=st.integers(0, 2**32 - 1))
@fast
def test_vectorised_euler_rates_are_the_derivative_of_the_scalar_euler_angles(q, seed):
    """Along Ṙ = R [ω]× (body rates), d/dt rot_to_euler_zyx(R) = euler_zyx_rates_many."""
    R0 = quat_to_rot_many(q)
    w = np.random.default_rng(seed).uniform(-3.0, 3.0, (len(q), 3))
    rates = euler_zyx_rates_many(rot_to_euler_zyx_many(R0), w)
    h = 1e-6
    for i in range(len(q)):
        if abs(R0[i, 2, 0]) > 0.95:  # near gimbal lock the rates blow up
            continue
        a = rot_to_euler_zyx(R0[i] @ exp_so3(-h * w[i]))
        b = rot_to_euler_zyx(R0[i] @ exp_so3(h * w[i]))
        fd = np.array([math.remainder(x, 2 * math.pi) for x in b - a]) / (2 * h)
        np.testing.assert_allclose(rates[i], fd, rtol=1e-5, atol=1e-5)


@given(a=st.lists(st.floats(-50.0, 50.0, allow_nan=False), min_size=1, max_size=20))
@fast
def test_wrap_angle_is_the_remainder_by_a_full_turn_in_minus_pi_to_pi(a):
    out = wrap_angle(a)
    for x, y in zip(a, out):
        assert -math.pi < y <= math.pi
        r = math.remainder(x, 2 * math.pi)
        assert abs(math.remainder(y - r, 2 * math.pi)) < 1e-12  # the same angle
        assert abs(y - r) < 1e-12 or abs(abs(y - r) - 2 * math.pi) < 1e-12
    assert wrap_angle(-math.pi) == math.pi and wrap_angle(math.pi) == math.pi
    np.testing.assert_allclose(wrap_angle([3 * np.pi / 2, -3 * np.pi / 2, 0.1]), [-np.pi / 2, np.pi / 2, 0.1])
