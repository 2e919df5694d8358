"""The reference buffer interpolates sampled points into a full Reference; check_points
rejects malformed points and envelope violations with a ReferenceError naming the field."""

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.law.rotation import cross, exp_so3, rot_x, rot_z, skew, vee
from quad_mrp_control.core.reference.reference_buffer import (
    MIN_KNOT_SPACING,
    ReferenceBuffer,
    ReferenceError,
    ReferencePoints,
    check_points,
)
from quad_mrp_control.core.reference.trajectory import (
    Envelope,
    LissajousTrajectory,
    Reference,
    Yaw,
    certified_envelope,
    make_trajectory,
)

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CFG = load_config("config/paper_sim.yaml")
PAPER = make_trajectory(CFG)
FIELDS = ("position", "velocity", "acceleration", "rotation", "angular_velocity", "angular_acceleration")
QUANTITIES = (
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "snap",
    "rotation",
    "angular_velocity",
    "angular_acceleration",
)
# A fast circle-like path: large higher derivatives, so truncation error beats round-off.
FAST = LissajousTrajectory(
    [0.0, 0.0, 1.5], [1.0, 1.0, 0.5], [6.0, 6.0, 4.0], [math.pi / 2, 0.0, 0.0], Yaw("constant")
)


def points(traj, ts) -> ReferencePoints:
    rs = [traj.sample(t) for t in ts]
    return ReferencePoints(np.asarray(ts, float), *[np.array([getattr(r, f) for r in rs]) for f in FIELDS])


def buffer_of(pts: ReferencePoints) -> ReferenceBuffer:
    b = ReferenceBuffer()
    b.insert(pts)
    return b


def max_errors(buf, traj, ts) -> dict:
    """Largest error of each quantity (rotation: angle of Rexactᵀ R, rad) over ``ts``."""
    err = dict.fromkeys(QUANTITIES, 0.0)
    for t in ts:
        r, e = buf.sample(t), traj.sample(t)
        for k in QUANTITIES:
            d = vee(e.rotation.T @ r.rotation) if k == "rotation" else getattr(r, k) - getattr(e, k)
            err[k] = max(err[k], float(np.linalg.norm(d)))
    return err


def same_reference(a: Reference, b: Reference, atol=0.0):
    return all(
        np.allclose(getattr(a, k), getattr(b, k), rtol=0.0, atol=atol) for k in Reference.__dataclass_fields__
    )


class Tumble:
    """R(t) = Rz(αt) Rx(βt): the rotation axis moves, ω = Rx(βt)ᵀ α e3 + β e1 (body)."""

    alpha, beta = 1.5, 2.0

    def sample(self, t):
        Rx, e1, e3, z = rot_x(self.beta * t), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.zeros(3)
        w = self.alpha * Rx.T @ e3 + self.beta * e1
        wd = -self.alpha * self.beta * cross(e1, Rx.T @ e3)
        return Reference(z, z, z, z, z, rot_z(self.alpha * t) @ Rx, w, wd)


# -- interpolation accuracy ------------------------------------------------------

# Measured maxima (seeds 0–3): 50 Hz: p 5e-15 m, v 3.2e-13 m/s, a 5.4e-11 m/s², j 2.5e-8 m/s³,
# s 7.6e-6 m/s⁴, R 7.6e-7 rad, ω 0.013 rad/s, ω̇ 0.091 rad/s²; 100 Hz: p 4.6e-15, v 8e-13,
# a 2.4e-10, j 2.4e-7, s 1.5e-4, R 4.7e-8, ω 0.0032, ω̇ 0.023. Position to snap are at the
# round-off floor of the knot data (the paper path is slow); R, ω, ω̇ are truncation (yaw turn).
PAPER_BOUNDS = {
    50: dict(
        position=1.5e-14,
        velocity=1e-12,
        acceleration=1.5e-10,
        jerk=7.5e-8,
        snap=2.5e-5,
        rotation=2e-6,
        angular_velocity=0.03,
        angular_acceleration=0.25,
    ),
    100: dict(
        position=1.5e-14,
        velocity=2.5e-12,
        acceleration=7.5e-10,
        jerk=7.5e-7,
        snap=4.5e-4,
        rotation=1.2e-7,
        angular_velocity=0.008,
        angular_acceleration=0.06,
    ),
}


@pytest.mark.parametrize("rate", [50, 100])
def test_interpolation_error_against_the_paper_trajectory_is_small(rate):
    buf = buffer_of(points(PAPER, np.linspace(0.0, 45.0, 45 * rate + 1)))
    rng = np.random.default_rng(rate)
    ts = np.concatenate((rng.uniform(0, 45, 1000), rng.uniform(29, 31, 300)))  # and the yaw turn
    err = max_errors(buf, PAPER, ts)
    for k, bound in PAPER_BOUNDS[rate].items():
        assert err[k] <= bound, (k, err[k], bound)


def test_interpolation_error_shrinks_with_denser_sampling():
    rng = np.random.default_rng(1)
    ts = rng.uniform(0, 5, 600)
    coarse, fine = (
        max_errors(buffer_of(points(FAST, np.linspace(0, 5, 5 * r + 1))), FAST, ts) for r in (25, 100)
    )
    # quintic Hermite: the k-th derivative converges as h^(6-k) (ratios 4096, 1024, 256, 64, 16)
    for k, ratio in dict(position=1000, velocity=250, acceleration=60, jerk=20, snap=6).items():
        assert coarse[k] / fine[k] > ratio, (k, coarse[k], fine[k])
    ts = rng.uniform(29, 31, 400)
    coarse, fine = (
        max_errors(buffer_of(points(PAPER, np.linspace(28, 32, 4 * r + 1))), PAPER, ts) for r in (25, 100)
    )
    # rotation h⁴ or better (256), linear ω and ω̇ h² (16)
    for k, ratio in dict(rotation=100, angular_velocity=10, angular_acceleration=10).items():
        assert coarse[k] / fine[k] > ratio, (k, coarse[k], fine[k])


def test_rotation_with_a_moving_axis_converges_fast_and_matches_the_knot_rates():
    tumble, errs, d = Tumble(), [], 1e-6
    for h in (0.1, 0.05):
        ts = np.arange(0.0, 0.5 + 1e-9, h)
        buf = buffer_of(points(tumble, ts))
        errs.append(max_errors(buf, tumble, np.linspace(0, 0.5, 301))["rotation"])
        for t1 in ts[1:-1]:  # Ṙ = R[ω]× from both sides of each knot, though the axis turns
            w = tumble.sample(t1).angular_velocity
            R0, Rm, Rp = (buf.sample(t).rotation for t in (t1, t1 - d, t1 + d))
            assert np.allclose(vee(R0.T @ (R0 - Rm)) / d, w, atol=2e-5)
            assert np.allclose(vee(R0.T @ (Rp - R0)) / d, w, atol=2e-5)
    assert errs[0] < 1e-6 and errs[0] / errs[1] > 16  # O(h⁵) measured (1.5e-7, 4.7e-9)


@pytest.mark.parametrize("angle", [0.3, 2.0, 3.0, math.pi - 1e-7])
def test_rotation_between_far_apart_knots_follows_the_short_geodesic(angle):
    n = np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93])  # keeps e3ᵀ R e3 > 0
    phi, z = angle * n, np.zeros((2, 3))
    pts = ReferencePoints(
        np.array([0.0, 2.0]), z, z, z, np.array([np.eye(3), exp_so3(phi)]), np.array([phi, phi]) / 2.0, z
    )
    buf = buffer_of(pts)
    for s in (0.25, 0.5, 0.9):
        assert np.allclose(buf.sample(2.0 * s).rotation, exp_so3(s * phi), atol=1e-9)


# -- Hermite properties ---------------------------------------------------------------


def random_points(seed: int, n: int) -> ReferencePoints:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.05, 0.3, n)) + rng.uniform(-10, 10)
    yaw = np.cumsum(rng.uniform(-0.5, 0.5, n))
    tilt = rng.uniform(-0.6, 0.6, n)
    R = np.array([rot_z(y) @ rot_x(a) for y, a in zip(yaw, tilt)])
    return ReferencePoints(
        t,
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)),
        R,
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)),
    )


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12))
def test_hermite_matches_the_knots_and_is_continuous_across_them(seed, n):
    pts = random_points(seed, n)
    buf = buffer_of(pts)
    eps = 1e-9
    for i, t in enumerate(pts.t):
        r = buf.sample(t)
        for k in FIELDS:
            assert np.allclose(getattr(r, k), getattr(pts, k)[i], rtol=0, atol=1e-9), (k, i)
        if i > 0:  # limits from the left: p, v, a, R, ω, ω̇ continuous (not jerk, snap)
            lo = buf.sample(t - eps)
            for k, nxt in (("position", "velocity"), ("velocity", "acceleration"), ("acceleration", "jerk")):
                drift = 2 * eps * np.linalg.norm(getattr(lo, nxt)) + 1e-9
                assert np.linalg.norm(getattr(lo, k) - getattr(pts, k)[i]) <= drift, (k, i)
            for k in ("rotation", "angular_velocity", "angular_acceleration"):
                assert np.allclose(getattr(lo, k), getattr(pts, k)[i], rtol=0, atol=1e-6), (k, i)


def test_finite_differences_of_the_sampled_derivatives_match():
    buf = buffer_of(points(FAST, np.linspace(0, 5, 51)))
    pairs = (
        ("position", "velocity"),
        ("velocity", "acceleration"),
        ("acceleration", "jerk"),
        ("jerk", "snap"),
    )
    for t in np.linspace(0.03, 4.93, 50):  # inside segments (knots every 0.1 s)
        h = 1e-5
        lo, mid, hi = buf.sample(t - h), buf.sample(t), buf.sample(t + h)
        for f, df in pairs:
            fd = (getattr(hi, f) - getattr(lo, f)) / (2 * h)
            assert np.allclose(fd, getattr(mid, df), rtol=1e-6, atol=1e-5), (t, f)


def test_rotation_derivative_matches_the_angular_velocity_for_pure_yaw():
    buf = buffer_of(points(PAPER, np.linspace(28, 32, 201)))
    h = 1e-6
    for t in np.linspace(28.005, 31.995, 120):
        lo, mid, hi = buf.sample(t - h), buf.sample(t), buf.sample(t + h)
        dR = (hi.rotation - lo.rotation) / (2 * h)
        # ω is interpolated linearly, so it matches Ṙ only to the interpolation error
        assert np.allclose(dR, mid.rotation @ skew(mid.angular_velocity), atol=0.03)
        assert np.allclose(dR, mid.rotation @ skew(PAPER.sample(t).angular_velocity), atol=2e-4)


def test_sample_is_fast():
    buf = buffer_of(points(PAPER, np.linspace(0, 45, 4501)))
    ts = np.random.default_rng(0).uniform(0, 45, 500).tolist()
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for t in ts:
            buf.sample(t)
        best = min(best, (time.perf_counter() - t0) / len(ts))
    assert best < 100e-6


# -- buffer semantics -------------------------------------------------------------


def subset(pts: ReferencePoints, idx) -> ReferencePoints:
    return ReferencePoints(*[np.asarray(getattr(pts, f))[idx] for f in ReferencePoints.__dataclass_fields__])


def test_insert_replaces_the_overlapping_window_and_keeps_the_rest():
    buf = buffer_of(points(PAPER, np.arange(0.0, 11.0)))
    window = random_points(3, 3)
    window = replace(window, t=np.array([3.5, 5.0, 6.5]))
    buf.insert(window)
    assert len(buf) == 11 - 3 + 3 and buf.span() == (0.0, 10.0)
    for t in (0.0, 1.0, 2.0, 3.0, 7.0, 8.0, 9.0, 10.0):  # kept
        assert np.allclose(buf.sample(t).position, PAPER.sample(t).position)
    for i, t in enumerate(window.t):  # replaced
        assert np.allclose(buf.sample(t).position, window.position[i])
    assert not np.allclose(buf.sample(4.0).position, PAPER.sample(4.0).position)
    buf.insert(points(PAPER, [20.0]))  # after the end: appended
    assert buf.span() == (0.0, 20.0) and len(buf) == 12


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-5, 15), st.floats(0.0, 6.0), st.integers(1, 6)), min_size=1, max_size=5),
    st.integers(2, 30),
)
def test_any_sequence_of_inserts_equals_a_fresh_buffer_of_the_merged_points(windows, max_points):
    """Only the segments touching inserted points are recomputed: that must not show."""
    buf, kept = ReferenceBuffer(max_points), None
    for k, (t0, width, n) in enumerate(windows):
        t = np.linspace(t0, t0 + width, n) if n > 1 else np.array([t0])
        if n > 1 and width / (n - 1) < 1e-3:
            continue
        new = replace(random_points(k, n), t=t)
        buf.insert(new)
        if kept is None:
            kept = new
        else:
            keep = (kept.t <= t[0] - MIN_KNOT_SPACING) | (kept.t >= t[-1] + MIN_KNOT_SPACING)
            merged = ReferencePoints(
                *[
                    np.concatenate((np.asarray(getattr(kept, f))[keep], getattr(new, f)))
                    for f in ReferencePoints.__dataclass_fields__
                ]
            )
            kept = subset(merged, np.argsort(merged.t))
        kept = subset(kept, slice(max(kept.t.size - max_points, 0), None))
    if kept is None:
        assert buf.empty()
        return
    fresh = buffer_of(kept)
    assert len(buf) == kept.t.size and buf.span() == (kept.t[0], kept.t[-1])
    for t in np.linspace(kept.t[0] - 1, kept.t[-1] + 1, 97):
        assert same_reference(buf.sample(t), fresh.sample(t), atol=1e-9), t


def test_knots_closer_than_the_minimum_spacing_are_one_knot_never_a_nan_segment():
    """Found by hypothesis: one-point windows at 0 and 1e-244 s made a segment whose dt⁵
    underflows, and every sample of it was NaN. Such a knot replaces the stored one, and
    a message with two knots that close is refused by field."""
    buf = ReferenceBuffer()
    buf.insert(replace(random_points(0, 1), t=np.array([0.0])))
    second = replace(random_points(1, 1), t=np.array([9.638292094936259e-245]))
    buf.insert(second)
    assert len(buf) == 1
    assert np.array_equal(buf.sample(0.0).position, second.position[0])
    buf.insert(replace(random_points(2, 1), t=np.array([2 * MIN_KNOT_SPACING])))
    assert len(buf) == 2 and np.isfinite(buf.sample(MIN_KNOT_SPACING).position).all()
    with pytest.raises(ReferenceError, match=r"t\[1\].*is not at least 1e-06 s after") as e:
        check_points(replace(random_points(3, 2), t=np.array([1.0, 1.0 + 1e-9])))
    assert e.value.field == "t"


def test_prune_drops_old_points_but_keeps_the_bracketing_one():
    buf = buffer_of(points(PAPER, np.arange(0.0, 11.0)))
    before = {t: buf.sample(t) for t in np.linspace(4.5, 12, 31)}
    buf.prune(4.5)
    assert buf.span() == (4.0, 10.0) and len(buf) == 7
    assert all(same_reference(buf.sample(t), r) for t, r in before.items())
    buf.prune(4.0)  # nothing older than 4.0
    assert len(buf) == 7
    buf.prune(100.0)  # past the end: the last segment stays
    assert buf.span() == (9.0, 10.0)
    assert same_reference(buf.sample(50.0), before[12.0])
    buf.clear()
    assert buf.empty() and buf.span() is None and len(buf) == 0
    with pytest.raises(LookupError):
        buf.sample(0.0)
    buf.insert(points(PAPER, [0.0, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        buf.sample(math.nan)


def test_hold_before_the_first_and_after_the_last_point_with_zero_derivatives():
    pts = points(PAPER, np.linspace(30.0, 31.0, 11))
    buf = buffer_of(pts)
    for t, i in ((0.0, 0), (29.999, 0), (31.001, -1), (1e6, -1)):
        r = buf.sample(t)
        assert np.array_equal(r.position, pts.position[i]) and np.array_equal(r.rotation, pts.rotation[i])
        for k in ("velocity", "acceleration", "jerk", "snap", "angular_velocity", "angular_acceleration"):
            assert not getattr(r, k).any(), (t, k)
    assert np.allclose(buf.sample(31.0).velocity, pts.velocity[-1])  # the last knot itself


def test_single_point_buffer_returns_the_point_from_its_time_on():
    pts = random_points(7, 1)
    buf = buffer_of(pts)
    for t in (pts.t[0], pts.t[0] + 0.5, pts.t[0] + 1e6):
        r = buf.sample(t)
        for k in FIELDS:
            assert np.array_equal(getattr(r, k), getattr(pts, k)[0])
        assert not r.jerk.any() and not r.snap.any()
    r = buf.sample(pts.t[0] - 1.0)
    assert np.array_equal(r.position, pts.position[0]) and not r.velocity.any()
    assert not r.angular_velocity.any()
    buf.prune(pts.t[0] + 10)
    assert len(buf) == 1


def test_samples_do_not_alias_the_buffer():
    pts = points(PAPER, np.linspace(0, 2, 3))
    buf = buffer_of(pts)
    for t in (-1.0, 0.5, 5.0):
        r = buf.sample(t)
        r.position[:] = 99.0
        r.rotation[:] = 99.0
    assert np.allclose(buf.sample(0.0).position, pts.position[0])
    assert np.allclose(buf.sample(5.0).rotation, pts.rotation[-1])


def test_insert_of_bad_points_raises_and_leaves_the_buffer_unchanged():
    pts = points(PAPER, np.linspace(0, 2, 3))
    buf = buffer_of(pts)
    bad = replace(pts, t=np.array([5.0, 6.0, 6.0]))
    with pytest.raises(ReferenceError):
        buf.insert(bad)
    assert buf.span() == (0.0, 2.0) and len(buf) == 3


# -- check_points ------------------------------------------------------------------


def paper_points(rate=50):
    return points(PAPER, np.linspace(0.0, 45.0, 45 * rate + 1))


def test_check_points_accepts_the_paper_trajectory_against_its_certified_envelope():
    for rate in (10, 50, 100):
        out = check_points(paper_points(rate), certified_envelope(CFG))
        assert out.t.dtype == float and out.rotation.shape == (45 * rate + 1, 3, 3)


def test_check_points_accepts_lists_and_returns_float_arrays():
    out = check_points(
        ReferencePoints(
            [1], [[0, 0, 1]], [[0, 0, 0]], [[0, 0, 0]], [np.eye(3).tolist()], [[0, 0, 0]], [[0, 0, 0]]
        )
    )
    assert out.position.dtype == float and out.position.shape == (1, 3)


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_check_points_rejects_non_finite_values_naming_field_and_index(field, value):
    pts = paper_points(10)
    arr = getattr(pts, field).copy()
    arr[7].flat[1] = value
    with pytest.raises(ReferenceError, match=rf"^{field}\[7\] = .* is not finite") as e:
        check_points(replace(pts, **{field: arr}))
    assert e.value.field == field and e.value.index == 7


@pytest.mark.parametrize("dt", [0.0, -0.05])
def test_check_points_rejects_times_that_do_not_increase(dt):
    pts = paper_points(10)
    t = pts.t.copy()
    t[12] = t[11] + dt
    with pytest.raises(ReferenceError, match=r"^t\[12\] = .* is not at least 1e-06 s after t\[11\]"):
        check_points(replace(pts, t=t))
    t = pts.t.copy()
    t[3] = math.nan
    with pytest.raises(ReferenceError, match=r"^t\[3\] = nan is not finite"):
        check_points(replace(pts, t=t))


@pytest.mark.parametrize(
    "bad, rule",
    [
        (1.01 * np.eye(3), r"not a rotation matrix: max\|RᵀR - I\| = 0.0201"),
        (exp_so3([0, 0, 0.3]) + 1e-5, r"not a rotation matrix: max\|RᵀR - I\|"),
        (np.diag([1.0, 1.0, -1.0]), r"not a rotation matrix: det = -1"),
        (rot_x(math.pi), r"violates Assumption 2: e3ᵀ Rr e3 = -1 < 0"),
        (rot_x(math.pi / 2 + 0.01), r"violates Assumption 2"),
    ],
)
def test_check_points_rejects_non_rotations_and_upside_down_references(bad, rule):
    pts = paper_points(10)
    R = pts.rotation.copy()
    R[5] = bad
    with pytest.raises(ReferenceError, match=rf"^rotation\[5\] .*{rule}") as e:
        check_points(replace(pts, rotation=R))
    assert e.value.field == "rotation" and e.value.index == 5
    R[5] = rot_x(math.pi / 2)  # e3ᵀ Rr e3 = 0 is allowed
    check_points(replace(pts, rotation=R))


def test_check_points_rejects_bad_shapes_and_empty_points():
    pts = paper_points(10)
    with pytest.raises(ReferenceError, match=r"^velocity has shape \(451, 2\), expected \(451, 3\)"):
        check_points(replace(pts, velocity=pts.velocity[:, :2]))
    with pytest.raises(ReferenceError, match=r"^rotation has shape \(450, 3, 3\)"):
        check_points(replace(pts, rotation=pts.rotation[:-1]))
    with pytest.raises(ReferenceError, match=r"^t has shape \(0,\), expected \(N,\) with N >= 1"):
        check_points(subset(pts, slice(0, 0)))
    with pytest.raises(ReferenceError, match=r"^position is not numeric"):
        check_points(replace(pts, position="abc"))


@pytest.mark.parametrize(
    "bound, field, what",
    [
        ("K_a12", "acceleration", "horizontal norm"),
        ("K_a3", "acceleration", r"vertical \|a3\|"),
        ("K_j", "jerk", "norm .* of the interpolant"),
        ("K_s", "snap", "norm .* of the interpolant"),
        ("K_omega", "angular_velocity", "norm"),
        ("K_omega_dot", "angular_acceleration", "norm"),
    ],
)
def test_check_points_rejects_each_envelope_bound_exceeded(bound, field, what):
    env = certified_envelope(CFG)
    tight = replace(env, **{bound: 0.8 * getattr(env, bound)})
    with pytest.raises(ReferenceError, match=rf"^{field}\[\d+\] {what} .*exceeds envelope {bound} = ") as e:
        check_points(paper_points(), tight)
    assert e.value.field == field and e.value.value > 0.8 * getattr(env, bound) * 1.05
    check_points(paper_points(), env)  # the true envelope passes


def test_envelope_comparison_allows_the_tolerance():
    one = ReferencePoints(
        [0.0], [[0, 0, 1]], [[0, 0, 0]], [[0.6, 0.8, 0]], [np.eye(3)], [[0, 0, 0]], [[0, 0, 0]]
    )
    env = Envelope(K_a12=1.0 / 1.04, K_a3=1.0, K_j=0.0, K_s=0.0, K_omega=0.0, K_omega_dot=0.0)
    check_points(one, env, tolerance=0.05)
    with pytest.raises(ReferenceError, match=r"^acceleration\[0\] horizontal norm 1 exceeds envelope K_a12"):
        check_points(one, env, tolerance=0.0)


def test_check_points_reports_knot_times_that_are_too_coarse_for_float_precision():
    """Epoch-sized times (1.7e9 s) quantize the knots by 0.24 µs: jerk blows up and is caught."""
    pts = paper_points(50)
    with pytest.raises(ReferenceError, match=r"^jerk\[\d+\]"):
        check_points(replace(pts, t=pts.t + 1.7e9), certified_envelope(CFG))


arrays = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=1, max_size=3),
    st.just(np.eye(3)[None]),
    st.just("x"),
    st.none(),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(arrays, min_size=7, max_size=7))
def test_check_points_raises_only_reference_errors(values):
    try:
        check_points(ReferencePoints(*values), certified_envelope(CFG))
    except ReferenceError:
        pass


# -- repeated windows ---------------------------------------------------------------


def test_known_prefix_counts_the_leading_points_stored_bit_for_bit():
    buf = buffer_of(points(PAPER, np.arange(0.0, 10.0, 0.5)))
    window = points(PAPER, np.arange(3.0, 12.0, 0.5))  # 3.0–9.5 known, 10.0– new
    assert buf.known_prefix(window) == 14
    assert buf.known_prefix(points(PAPER, [4.0, 4.5])) == 2  # all known
    changed = replace(window, position=window.position.copy())
    changed.position[5, 1] += 1e-12  # one bit off at index 5
    assert buf.known_prefix(changed) == 5
    assert buf.known_prefix(points(PAPER, [3.25, 4.0])) == 0  # starts off the knots
    assert buf.known_prefix(points(PAPER, [-1.0, 0.0])) == 0  # starts before the buffer
    assert ReferenceBuffer().known_prefix(window) == 0  # empty buffer
    assert buf.known_prefix(replace(window, position=window.position[:, :2])) == 0  # bad shape
    assert buf.known_prefix(replace(window, t=np.array([]))) == 0
    assert buf.known_prefix(replace(window, t="later")) == 0


def test_known_prefix_never_matches_nan_points():
    buf = buffer_of(points(PAPER, np.arange(0.0, 5.0, 0.5)))
    window = points(PAPER, np.arange(1.0, 3.0, 0.5))
    window.velocity[2, 0] = math.nan
    assert buf.known_prefix(window) == 2


# -- copies, merging into a copy, pruning while streaming ---------------------------------------


def assert_same_bits(a: Reference, b: Reference, where=""):
    for k in Reference.__dataclass_fields__:
        assert np.array_equal(getattr(a, k), getattr(b, k)), (where, k)


def test_merged_builds_a_new_buffer_and_leaves_the_original_as_it_was():
    """The controller's reference thread merges into a copy while the control thread samples
    the original: nothing it does to the copy (insert, prune) may show in the original."""
    pts = points(PAPER, np.arange(0.0, 11.0, 0.5))
    buf = buffer_of(pts)
    ts = np.linspace(-1.0, 12.0, 53)
    before = [buf.sample(t) for t in ts]
    window = points(PAPER, np.arange(3.0, 14.0, 0.5))
    window.position[:] += 1e-3  # a replanned window
    new = buf.merged(window)
    new.prune(6.2)
    new.copy().insert(points(PAPER, [20.0]))  # a copy's insert: not in `new`
    for t, r in zip(ts, before):
        assert_same_bits(buf.sample(t), r, t)
    assert len(buf) == pts.t.size and buf.span() == (0.0, 10.5)
    ref = buffer_of(pts)  # as Supervisor.on_reference does
    ref.insert(check_points(window))
    for t in np.linspace(6.2, 14.5, 41):
        assert_same_bits(new.sample(t), ref.sample(t), t)
    assert new.span() == (6.0, 13.5)
    same = buf.merged(points(PAPER, np.arange(2.0, 6.0, 0.5)))  # all known: nothing merged
    assert same is not buf and len(same) == len(buf)
    tight = replace(certified_envelope(CFG), K_a12=1e-6)
    with pytest.raises(ReferenceError, match="K_a12"):
        buf.merged(window, tight)
    assert len(buf) == pts.t.size


def test_streamed_windows_with_pruning_stay_bounded_and_sample_like_the_unpruned_buffer():
    """A planner streaming replanned windows (1 Hz, 3 s at 50 Hz ahead) for 300 s: pruned
    1 s behind the current time after each merge, the buffer stays at one window and the
    margin, and every sample from the current time on is the unpruned buffer's, bit for bit."""
    rate, window, keep, steps = 50, 3.0, 1.0, 300
    all_pts = points(PAPER, np.arange(0, int((steps + window) * rate) + 1) / rate)
    rng = np.random.default_rng(11)
    pruned, full = ReferenceBuffer(), ReferenceBuffer()
    sizes = []
    for k in range(steps):
        now = float(k)
        w = subset(all_pts, slice(k * rate, int((k + window) * rate) + 1))
        w = replace(w, position=w.position + rng.normal(scale=1e-3, size=w.position.shape))
        pruned = pruned.merged(w)
        pruned.prune(now - keep)
        full.insert(w)
        sizes.append(len(pruned))
        for t in now + np.array([0.0, 0.013, 0.5, 0.99, 2.5, window + 0.5]):
            assert_same_bits(pruned.sample(t), full.sample(t), (k, t))
    assert max(sizes) <= (window + keep) * rate + 2
    assert len(full) == int((steps - 1 + window) * rate) + 1  # the unpruned one grows
