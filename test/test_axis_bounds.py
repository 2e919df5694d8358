"""Per-component bounds on ωd and ω̇d (quad_mrp_control/core/law/axis_bounds.py;
derivation in docs/per_axis_bounds.md).

The identities the derivation rests on are checked against the package's own
``desired_attitude_floats``; the bounds are checked against worst cases searched over
the envelope (random states of the position loop of any size, trajectory derivatives and
reference rates inside the envelope, then a local hill climb per component) and against
the core closed loop's logs. Every search has a fixed seed; the tightness found
(max sampled / bound) is printed (``pytest -s``) and recorded as a property.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.law.axis_bounds import (
    _max_cross,
    _max_rate_product,
    _mix,
    omega_d_component_bounds,
    per_axis_torque_bounds,
    thrust_tilt_bound,
)
from quad_mrp_control.core.law.certifier import lemma5_constants
from quad_mrp_control.core.law.desired_attitude import desired_attitude_floats
from quad_mrp_control.core.law.position import position_floats
from quad_mrp_control.core.law.rotation import exp_so3, rot_z
from quad_mrp_control.core.law.saturation import Saturation
from quad_mrp_control.core.reference.trajectory import certified_envelope
from quad_mrp_control.core.sim.closed_loop import simulate

pytestmark = pytest.mark.core  # plain values, no ROS

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
MODES = ("exact", "paper")
E3 = np.array([0.0, 0.0, 1.0])
# a synthetic envelope well beyond the shipped trajectories' (fast yaw, large jerk/snap)
SYNTHETIC = {"K_a12": 1.0, "K_a3": 0.5, "K_j": 2.0, "K_s": 5.0, "K_omega": 3.0, "K_omega_dot": 20.0}


def _load(name: str):
    return load_config(CONFIG_DIR / f"{name}.yaml")


@pytest.fixture(scope="module")
def configs():
    exp, sim = _load("paper_experiment"), _load("paper_sim")
    return {"paper_experiment": exp, "paper_sim": sim, "synthetic": exp.with_(envelope=SYNTHETIC)}


def _bounds(cfg, mode, **kw):
    env = certified_envelope(cfg)
    lam = lemma5_constants(cfg, env)
    return env, lam, omega_d_component_bounds(cfg, env, lam, yaw_rate=mode, **kw)


# ---------------------------------------------------------------------------
# evaluating ωd, ω̇d with the package's own functions at a parametrised point
# ---------------------------------------------------------------------------
def _ball(x, K):
    """x squashed into the ball of radius K (any x ∈ Rⁿ)."""
    r = float(np.linalg.norm(x))
    return np.zeros_like(x) if r == 0.0 else x * (K * math.tanh(r) / r)


class Point:
    """ωd, ω̇d and the position-loop terms at ``theta`` (an unconstrained vector): the
    saturations' arguments ``kv z2``, ``kp p̃``, ``kζ ζ`` (any size, in units of the
    levels), p̈d, pd⁽³⁾, pd⁽⁴⁾ squashed into Ka12, Ka3, Kj, Ks, and the reference: a yaw
    ψ with ωr, ω̇r inside Kω, Kω̇ (pure yaw; with ``reference_tilt`` > 0 also a tilt of
    Rr e3 up to it and ωr, ω̇r in the whole balls)."""

    DIM = 30

    def __init__(self, cfg, env, reference_tilt: float = 0.0):
        c = cfg.controller
        self.cfg, self.env, self.tilt = cfg, env, reference_tilt
        self.sp, self.sv, self.sz = (Saturation(m, c.saturation) for m in (c.M_p, c.M_v, c.M_zeta))

    def evaluate(self, th, exact: bool):
        c, env = self.cfg.controller, self.env
        s, q, r = th[0:3] * c.M_v, th[3:6] * c.M_p, th[6:9] * c.M_zeta  # kv z2, kp p̃, kζ ζ
        p_err = q / c.k_p
        v_err = s / c.k_v - np.array([self.sp.scalar(x) for x in q])  # z2 = ṽ + σp(kp p̃)
        zeta = r / c.k_zeta
        a12 = _ball(th[9:11], env.K_a12)
        acc = [a12[0], a12[1], env.K_a3 * math.tanh(th[11])]
        jerk, snap = _ball(th[12:15], env.K_j), _ball(th[15:18], env.K_s)
        z = [0.0, 0.0, 0.0]
        pos = position_floats(
            p_err.tolist(), v_err.tolist(), zeta.tolist(), z, z, acc, jerk.tolist(), snap.tolist(),
            c.k_p, c.k_v, c.k_zeta, self.sp, self.sv, self.sz, self.cfg.vehicle.mass, self.cfg.vehicle.gravity,
        )  # fmt: skip
        if self.tilt == 0.0:
            R_r = rot_z(th[18])
            w_r = np.array([0.0, 0.0, env.K_omega * math.tanh(th[19])])
            w_r_dot = np.array([0.0, 0.0, env.K_omega_dot * math.tanh(th[20])])
        else:
            tilt = self.tilt * 0.5 * (1.0 + math.tanh(th[21]))
            R_r = rot_z(th[18]) @ exp_so3(np.array([tilt, 0.0, 0.0])) @ rot_z(th[22])
            w_r, w_r_dot = _ball(th[23:26], env.K_omega), _ball(th[26:29], env.K_omega_dot)
        R_d, w_d, w_d_dot = desired_attitude_floats(
            pos.u_p,
            pos.u_p_dot,
            pos.u_p_ddot,
            R_r.tolist(),
            w_r.tolist(),
            w_r_dot.tolist(),
            exact_yaw_rate=exact,
        )
        return pos, np.array(w_d), np.array(w_d_dot)

    def objectives(self, th, exact: bool) -> np.ndarray:
        """(|ωd1|, |ωd2|, |ωd3|, |ω̇d1|, |ω̇d2|, |ω̇d3|)."""
        _, w, wd = self.evaluate(th, exact)
        return np.abs(np.concatenate([w, wd]))


def _search(point: Point, exact: bool, seed: int, n_random: int = 1500, n_climb: int = 150) -> np.ndarray:
    """Worst |ωd,i|, |ω̇d,i| found: random points (mixed scales), then a hill climb from the
    best point of each component (Gaussian steps, shrinking)."""
    rng = np.random.default_rng(seed)
    best = np.zeros(6)
    best_th = [None] * 6
    for _ in range(n_random):
        th = rng.normal(size=Point.DIM) * rng.choice([0.3, 1.0, 3.0, 30.0], size=Point.DIM)
        obj = point.objectives(th, exact)
        for i in np.flatnonzero(obj > best):
            best[i], best_th[i] = obj[i], th
    for i in range(6):
        th, val, step = best_th[i], best[i], 0.5
        if th is None:  # never nonzero (Kω̇ = 0 and ω̇d3 = ω̇r3)
            continue
        for k in range(n_climb):
            cand = th + rng.normal(size=Point.DIM) * step
            v = point.objectives(cand, exact)[i]
            if v > val:
                th, val = cand, v
            elif k % 30 == 29:
                step *= 0.5
        best[i] = val
    return best


def _report(record_property, label, found, comp):
    bound = np.array(comp["Lambda_omega_i"] + comp["Lambda_omega_dot_i"])
    ratio = np.divide(found, bound, out=np.zeros(6), where=bound > 0)
    record_property(label, {"found": found.round(4).tolist(), "bound": bound.round(4).tolist()})
    print(f"\n{label}: max sampled / bound, (ωd1, ωd2, ωd3, ω̇d1, ω̇d2, ω̇d3) = {ratio.round(3).tolist()}")
    print(f"    found {found.round(3).tolist()}\n    bound {bound.round(3).tolist()}")
    return bound


# ---------------------------------------------------------------------------
# the identities the derivation uses (against desired_attitude_floats)
# ---------------------------------------------------------------------------
def _random_inputs(rng, tilted: bool):
    u = rng.normal(size=3)
    u[2] = abs(u[2]) + 0.3
    R_r = exp_so3(rng.normal(size=3) * 0.6) if tilted else rot_z(rng.uniform(-math.pi, math.pi))
    if R_r[2, 2] < 0.0:
        R_r = R_r @ exp_so3(np.array([math.pi, 0.0, 0.0]))  # Assumption 2
    w_r = rng.normal(size=3) if tilted else np.array([0.0, 0.0, rng.normal()])
    w_r_dot = rng.normal(size=3) if tilted else np.array([0.0, 0.0, rng.normal()])
    return u, rng.normal(size=3), rng.normal(size=3), R_r, w_r, w_r_dot


@pytest.mark.parametrize("tilted", [False, True], ids=["pure_yaw", "tilted_reference"])
def test_exact_yaw_rate_is_the_reference_rate_plus_the_twist_of_rs(tilted):
    """ωd3 = ωr3 + [α·(b×ḃ) − b·(α×α̇)]/(1 + cos θ), b = Rr e3, and its derivative
    ω̇d3 = ω̇r3 + Ṅ/(1 + cos θ) − N ċ/(1 + cos θ)² with
    Ṅ = α̇·((b + α)×ḃ) + α·(b×b̈) − b·(α×α̈), α×α̈ = Rd((−y2, y1) − 2 x3 (ωd1, ωd2), 0)."""
    rng = np.random.default_rng(13)
    for _ in range(300):
        u, ud, udd, R_r, w_r, w_r_dot = _random_inputs(rng, tilted)
        R_d, w, wd = (np.array(x) for x in desired_attitude_floats(u, ud, udd, R_r, w_r, w_r_dot))
        n = np.linalg.norm(u)
        a = u / n
        a_dot = (ud - a * (a @ ud)) / n
        b, b_dot = R_r[:, 2], R_r @ np.cross(w_r, E3)
        b_ddot = R_r @ (np.cross(w_r, np.cross(w_r, E3)) + np.cross(w_r_dot, E3))
        c, c_dot = a @ b, a_dot @ b + a @ b_dot
        x, y = R_d.T @ ud / n, R_d.T @ udd / n
        N = a @ np.cross(b, b_dot) - b @ np.cross(a, a_dot)
        assert w[2] == pytest.approx(w_r[2] + N / (1 + c), abs=1e-10)
        a_x_add = R_d @ np.array([-y[1] - 2 * x[2] * w[0], y[0] - 2 * x[2] * w[1], 0.0])
        N_dot = a_dot @ np.cross(b + a, b_dot) + a @ np.cross(b, b_ddot) - b @ a_x_add
        assert wd[2] == pytest.approx(w_r_dot[2] + N_dot / (1 + c) - N * c_dot / (1 + c) ** 2, abs=1e-9)


@pytest.mark.parametrize("exact", [True, False], ids=["exact", "paper"])
def test_roll_pitch_accelerations_are_y_plus_the_rate_terms(exact):
    """The corrected (43): (ω̇d1, ω̇d2) = (−y2, y1) + ωd3 (ωd2, −ωd1) − 2 x3 (ωd1, ωd2), with
    the ωd3 the code uses; and ‖(ωd1, ωd2)‖ = ‖α̇‖ = ‖(I − ααᵀ)u̇p‖/‖up‖."""
    rng = np.random.default_rng(14)
    for _ in range(300):
        u, ud, udd, R_r, w_r, w_r_dot = _random_inputs(rng, tilted=True)
        R_d, w, wd = (np.array(v) for v in desired_attitude_floats(u, ud, udd, R_r, w_r, w_r_dot, exact))
        n = np.linalg.norm(u)
        x, y = R_d.T @ ud / n, R_d.T @ udd / n
        expect = np.array([-y[1], y[0]]) + w[2] * np.array([w[1], -w[0]]) - 2 * x[2] * w[:2]
        np.testing.assert_allclose(wd[:2], expect, atol=1e-10)
        a = u / n
        assert math.hypot(w[0], w[1]) == pytest.approx(np.linalg.norm(ud - a * (a @ ud)) / n, rel=1e-12)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    t=st.floats(0.0, 5.0),
    K=st.floats(0.0, 20.0),
    U=st.floats(0.01, 20.0),
    frac=st.floats(0.0, 1.0),
)
def test_closed_form_maxima_match_a_dense_search(t, K, U, frac):
    """The two maximisations of the derivation (over a² + b² ≤ U², a ≤ a_max) against a grid;
    the closed forms are maxima of the same functions, so never below the grid."""
    a_max = frac * U
    phi = np.linspace(0.0, math.asin(min(1.0, a_max / U)), 4001)
    a, b = U * np.sin(phi), U * np.cos(phi)
    grid_cross = float(np.max(2 * t * a * b + t * t * a * a))
    grid_rate = float(np.max(a * np.sqrt((K + t * a) ** 2 + 4 * b * b)))
    tol = 1e-9 * (1.0 + U * U * (1 + t * t) + K * U)
    assert _max_cross(t, U, a_max) >= grid_cross - tol
    assert _max_cross(t, U, a_max) <= grid_cross * (1 + 1e-5) + tol
    assert _max_rate_product(K, t, U, a_max) >= grid_rate - tol
    assert _max_rate_product(K, t, U, a_max) <= grid_rate * (1 + 1e-5) + tol


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    v_par=st.floats(0.0, 10.0),
    v_perp=st.floats(0.0, 10.0),
    angle=st.floats(0.0, math.pi),
    gamma=st.floats(0.0, 1.0),
    psi=st.floats(-math.pi, math.pi),
    x=st.floats(-1.0, 1.0),
)
def test_mixing_bound_covers_a_rotated_component(v_par, v_perp, angle, gamma, psi, x):
    """|u·v| ≤ _mix(v_par, v_perp, angle) for u within the angle of e3, |v3| ≤ v_par,
    ‖(v1, v2)‖ ≤ v_perp (the step of (60) with R̃ ≠ I)."""
    g = gamma * angle
    u = np.array([math.sin(g) * math.cos(psi), math.sin(g) * math.sin(psi), math.cos(g)])
    v = np.array([v_perp * math.cos(psi + x), v_perp * math.sin(psi + x), v_par * (1 if x >= 0 else -1)])
    assert abs(u @ v) <= _mix(v_par, v_perp, angle) * (1 + 1e-12) + 1e-12


# ---------------------------------------------------------------------------
# the bounds: their form and the numbers of Table 1
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["paper_experiment", "paper_sim", "synthetic"])
def test_component_bounds_never_exceed_the_whole_vector_bounds(configs, name, mode):
    env, lam, b = _bounds(configs[name], mode)
    assert all(0.0 <= x <= lam["Lambda_omega"] for x in b["Lambda_omega_i"])
    assert all(0.0 <= x <= lam["Lambda_omega_dot"] for x in b["Lambda_omega_dot_i"])
    assert b["Lambda_omega_12"] <= lam["Lambda_omega"]
    assert b["Lambda_omega_i"][0] == b["Lambda_omega_i"][1] == b["Lambda_omega_12"]
    capped = [d > w for d, w in zip(b["derived_omega_i"], b["Lambda_omega_i"])]
    assert tuple(capped) == b["capped_omega"]


def test_roll_pitch_rate_exceeds_lambda_u_dot_but_not_sqrt3_lambda_u_dot(configs):
    """Λu̇ bounds each *world* component of u̇p/‖up‖; (ωd1, ωd2) = ‖(I − ααᵀ)u̇p‖/‖up‖ is in
    Rd's axes, so ‖(ωd1, ωd2)‖ ≤ Λu̇ does not follow: a state found by search (tilt 33°,
    σζ saturated on x and y) reaches 4.04 > Λu̇ = 3.99; √3 Λu̇ (Lemma 5's norm) holds."""
    cfg = configs["paper_experiment"]
    c, env = cfg.controller, certified_envelope(cfg)
    lam = lemma5_constants(cfg, env)
    acc, jerk = [-0.124, 0.124, -0.1754], [-0.0614, 0.0614, 0.0568]
    assert math.hypot(acc[0], acc[1]) <= env.K_a12 and abs(acc[2]) <= env.K_a3
    assert np.linalg.norm(jerk) <= env.K_j
    sats = [Saturation(m, c.saturation) for m in (c.M_p, c.M_v, c.M_zeta)]
    z = [0.0, 0.0, 0.0]
    pos = position_floats(
        [-1.0207, 1.0207, 1.4484], [0.4539, -0.4539, -0.2308], [-136.6, 138.5, 90.1], z, z, acc, jerk,
        [0.0, 0.0, 0.0], c.k_p, c.k_v, c.k_zeta, *sats, cfg.vehicle.mass, cfg.vehicle.gravity,
    )  # fmt: skip
    _, w, _ = desired_attitude_floats(pos.u_p, pos.u_p_dot, pos.u_p_ddot, rot_z(0.3).tolist(), z, z)
    w12 = math.hypot(w[0], w[1])
    assert w12 > 1.01 * lam["Lambda_u_dot"]
    assert w12 <= math.sqrt(3) * lam["Lambda_u_dot"]
    assert w12 <= omega_d_component_bounds(cfg, env, lam)["Lambda_omega_12"]


@pytest.mark.parametrize("name", ["paper_experiment", "paper_sim", "synthetic"])
def test_paper_yaw_rate_third_components_are_the_reference_bounds(configs, name):
    """yaw_rate: paper takes ωd3 = e3ᵀωr and ω̇d3 = e3ᵀω̇r: their bounds are Kω and Kω̇."""
    env, _, b = _bounds(configs[name], "paper")
    assert b["Lambda_omega_i"][2] == env.K_omega
    assert b["Lambda_omega_dot_i"][2] == env.K_omega_dot


def test_table1_numbers(configs):
    """docs/per_axis_bounds.md's table: whole vs per component at Table 1 (experiment)."""
    cfg = configs["paper_experiment"]
    env, lam, ex = _bounds(cfg, "exact")
    _, _, pa = _bounds(cfg, "paper")
    assert lam["Lambda_omega"] == pytest.approx(6.914, abs=1e-3)
    assert lam["Lambda_omega_dot"] == pytest.approx(91.767, abs=1e-3)
    assert math.degrees(thrust_tilt_bound(cfg, env)) == pytest.approx(62.53, abs=0.01)
    assert pa["derived_omega_i"] == pytest.approx((6.913, 6.913, 0.0698), abs=1e-3)
    assert pa["derived_omega_dot_i"] == pytest.approx((139.08, 139.08, 0.0), abs=0.01)
    assert ex["derived_omega_i"] == pytest.approx((6.913, 6.913, 4.268), abs=1e-3)
    assert ex["derived_omega_dot_i"] == pytest.approx((141.56, 141.56, 94.57), abs=0.01)
    # the paper's ι (printed), whatever the certifier's default reading
    c, J = cfg.controller, cfg.vehicle.inertia
    iota = (
        (1 + (1 + c.delta) ** 2) * np.broadcast_to(np.asarray(c.M_theta, float), 3) / 4 + c.M_omega + c.M_eps
    )
    assert iota[2] == pytest.approx(0.2293, abs=1e-4)
    # (51c)'s left side with R̃ = I: 0.731 → 0.245 (paper), no gain (exact, tilt 62.5°)
    yaw_pa = per_axis_torque_bounds(cfg, pa, lam, iota=tuple(iota))[2]
    assert yaw_pa == pytest.approx(0.5 * abs(J[1] - J[0]) * pa["Lambda_omega_12"] ** 2 + iota[2], rel=1e-12)
    assert yaw_pa == pytest.approx(0.245, abs=1e-3)
    assert per_axis_torque_bounds(cfg, ex, lam, iota=tuple(iota))[2] == pytest.approx(0.731, abs=1e-3)
    # any attitude error (the global statement): Lemma 5's (60) again
    whole = per_axis_torque_bounds(cfg, pa, lam, attitude_error=math.pi, iota=tuple(iota))
    lemma5 = [
        J[i] * lam["Lambda_omega_dot"] + 0.5 * abs(J[k] - J[j]) * lam["Lambda_omega"] ** 2 + iota[i]
        for i, (j, k) in enumerate([(1, 2), (0, 2), (0, 1)])
    ]
    assert whole == pytest.approx(lemma5, rel=1e-9)
    assert whole == pytest.approx((0.492, 0.569, 0.731), abs=1e-3)


def test_no_bound_where_lemma5_has_none(configs):
    """D = g − Ka3 − σv(Mv) − σζ(Mζ) ≤ 0 (Ka3 close to g): Lemma 5 gives nothing, nor
    does the per-component derivation."""
    cfg = configs["paper_experiment"]
    env = certified_envelope(cfg).__class__(**{**certified_envelope(cfg).as_dict(), "K_a3": 6.0})
    lam = lemma5_constants(cfg, env)
    assert lam["D"] <= 0.0
    b = omega_d_component_bounds(cfg, env, lam)
    assert all(math.isinf(x) for x in b["Lambda_omega_i"] + b["Lambda_omega_dot_i"])


def test_a_smaller_tilt_shrinks_only_the_exact_yaw_bounds(configs):
    cfg = configs["paper_experiment"]
    _, _, full = _bounds(cfg, "exact")
    _, _, small = _bounds(cfg, "exact", tilt_max=math.radians(10.0))
    assert small["Lambda_omega_dot_i"][2] < 0.15 * full["Lambda_omega_dot_i"][2]
    assert small["Lambda_omega_i"][2] < 0.2 * full["Lambda_omega_i"][2]


# ---------------------------------------------------------------------------
# worst cases searched over the envelope
# ---------------------------------------------------------------------------
def test_thrust_tilt_bound_covers_and_is_approached_by_the_saturated_loop(configs):
    cfg = configs["paper_experiment"]
    env = certified_envelope(cfg)
    point, bound = Point(cfg, env), thrust_tilt_bound(cfg, env)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(2000):
        th = rng.normal(size=Point.DIM) * rng.choice([0.3, 1.0, 3.0, 30.0], size=Point.DIM)
        u = np.array(point.evaluate(th, True)[0].u_p)
        worst = max(worst, math.acos(u[2] / np.linalg.norm(u)))
    assert worst <= bound
    th = np.zeros(Point.DIM)
    th[[0, 1, 6, 7]] = 50.0  # σv, σζ saturated along x and y (up's x, y components ≈ −(Mv + Mζ))
    th[9], th[10], th[11] = -50.0, -50.0, -50.0  # p̈d along −(1, 1), p̈d3 = −Ka3
    th[2], th[8] = 50.0, 50.0  # and along z: up3 → g − Mv − Mζ − Ka3
    u = np.array(point.evaluate(th, True)[0].u_p)
    assert math.acos(u[2] / np.linalg.norm(u)) == pytest.approx(bound, rel=2e-3)


@pytest.mark.parametrize("name", ["paper_experiment", "paper_sim", "synthetic"])
def test_lemma5_premises_hold_at_the_worst_cases_found(configs, name):
    """|u̇p,i|/‖up‖ ≤ Λu̇ and |üp,i|/‖up‖ ≤ Λü (world components): the premises of Lemma 5
    that every bound here rests on (printed Λü, the smaller reading)."""
    cfg = configs[name]
    env = certified_envelope(cfg)
    lam = lemma5_constants(cfg, env, "printed")
    point = Point(cfg, env)
    rng = np.random.default_rng(5)
    worst = np.zeros(2)
    for _ in range(1500):
        th = rng.normal(size=Point.DIM) * rng.choice([0.3, 1.0, 3.0, 30.0], size=Point.DIM)
        pos = point.evaluate(th, True)[0]
        n = math.sqrt(sum(x * x for x in pos.u_p))
        worst = np.maximum(worst, [max(map(abs, pos.u_p_dot)) / n, max(map(abs, pos.u_p_ddot)) / n])
    assert worst[0] <= lam["Lambda_u_dot"]
    assert worst[1] <= lam["Lambda_u_ddot"]
    print(
        f"\n{name}: premises, max sampled / bound = {(worst / [lam['Lambda_u_dot'], lam['Lambda_u_ddot']]).round(3)}"
    )


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["paper_experiment", "paper_sim", "synthetic"])
def test_worst_cases_found_stay_within_the_component_bounds(configs, name, mode, record_property):
    cfg = configs[name]
    env, _, comp = _bounds(cfg, mode)
    seed = {"paper_experiment": 1, "paper_sim": 2, "synthetic": 3}[name] + (10 if mode == "exact" else 0)
    found = _search(Point(cfg, env), mode == "exact", seed=seed)
    bound = _report(record_property, f"{name}/{mode}", found, comp)
    assert np.all(found <= bound)


@pytest.mark.parametrize("mode", MODES)
def test_worst_cases_found_with_a_tilted_reference_stay_within_the_bounds(configs, mode, record_property):
    """A reference whose Rr e3 tilts up to 30° (allowed by Assumption 2; the package's
    trajectories are pure yaw, a reference_buffer one need not be), with ωr, ω̇r in the
    whole balls Kω, Kω̇: the general form of the bounds (reference_tilt)."""
    cfg = configs["synthetic"]
    tilt = math.radians(30.0)
    env, _, comp = _bounds(cfg, mode, reference_tilt=tilt)
    found = _search(Point(cfg, env, reference_tilt=tilt), mode == "exact", seed=21, n_random=1000)
    bound = _report(record_property, f"tilted30/{mode}", found, comp)
    assert np.all(found <= bound)


@settings(derandomize=True, max_examples=150, deadline=None)
@given(
    th=st.lists(st.floats(-40.0, 40.0, allow_nan=False), min_size=Point.DIM, max_size=Point.DIM),
    exact=st.booleans(),
)
def test_any_state_and_reference_stay_within_the_experiment_bounds(th, exact):
    cfg = _load("paper_experiment")
    env, _, comp = _bounds(cfg, "exact" if exact else "paper")
    obj = Point(cfg, env).objectives(np.array(th), exact)
    assert np.all(obj <= np.array(comp["Lambda_omega_i"] + comp["Lambda_omega_dot_i"]))


# ---------------------------------------------------------------------------
# the closed loop
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, duration, overrides",
    [
        ("paper_sim", 45.0, {}),  # roll −179°, disturbances, two flips, the yaw turn
        ("paper_experiment", 20.0, {}),
        ("paper_experiment", 20.0, {"simulation": {"initial_rpy_deg": [-179.0, 0.0, 100.0]}}),
        (
            "paper_experiment",
            15.0,
            {"simulation": {"initial_rpy_deg": [-179.0, 0.0, 100.0]}, "controller": {"yaw_rate": "paper"}},
        ),
    ],  # fmt: skip
    ids=["sim", "experiment", "experiment_hard_start", "experiment_hard_start_paper_yaw"],
)
def test_closed_loop_rates_stay_within_the_component_bounds(name, duration, overrides, record_property):
    """The logged ωd, ω̇d of the core closed loop (law steps only: the flips command their
    own Rd, which the position loop does not produce)."""
    cfg = _load(name)
    if overrides:
        cfg = cfg.with_(**overrides)
    env, _, comp = _bounds(cfg, cfg.controller.yaw_rate)
    log = simulate(cfg, duration=duration)
    law = log["mode"] == 0
    assert law.mean() > (0.8 if cfg.simulation.flip_times else 0.95)
    found = np.concatenate([np.abs(log["omega_d"][law]).max(0), np.abs(log["omega_d_dot"][law]).max(0)])
    bound = _report(
        record_property, f"closed_loop/{name}{'/' + str(overrides) if overrides else ''}", found, comp
    )
    assert np.all(found <= bound)
