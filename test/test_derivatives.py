"""Closed-form derivatives of the position loop and of the desired attitude.

``u̇p`` and ``üp`` (44) from ``position_law`` and ``ωd``, ``ω̇d`` (42)–(43,
corrected) from ``desired_attitude`` are compared with central finite
differences along a *nominal* translational closed loop (R = Rd exactly, no
disturbance), the loop the closed forms assume:

    ṗ = v,   v̇ = up - g e3,   ζ̇ = σv(kv z2)   (PositionOutput.zeta_dot).

The loop is integrated with RK4 over a window that contains the paper's yaw
turn (t = 30 s), started at t0 = 28.5 s from a large, partly saturated error.
At each sample time t the two neighbouring states x(t ± h), h = 1e-4 s, are
produced by one RK4 step of ±h of the same nominal vector field from x(t)
(local error O(h⁵) ≈ 1e-20). The stencil is therefore a stencil of the
nominal flow itself, which is what the closed forms differentiate, and the
step of the long run (5 ms) only decides *which* states are visited; the
5 ms step keeps the runtime low (``position_law`` costs ~0.1 ms a call).
Central differences are accurate to O(h²) ≈ 1e-8 relative here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.law.desired_attitude import DesiredAttitudeError, desired_attitude
from quad_mrp_control.core.law.position import position_law
from quad_mrp_control.core.law.rotation import E3, rot_x, rot_z, vee
from quad_mrp_control.core.law.saturation import FAMILIES, Saturation
from quad_mrp_control.core.reference.trajectory import make_trajectory

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

ROOT = Path(__file__).resolve().parents[1]
PAPER_SIM = ROOT / "config" / "paper_sim.yaml"

H_FD = 1e-4  # finite-difference half-width, s
H_RUN = 5e-3  # RK4 step of the long run, s
REL_TOL = 1e-4  # required relative agreement
FLOOR = 1e-2  # below this norm a quantity is "tiny": the tolerance becomes absolute


# ---------------------------------------------------------------------------
# the nominal translational closed loop
# ---------------------------------------------------------------------------
class NominalLoop:
    """(p, v, ζ) under the position law with R = Rd and no disturbance."""

    def __init__(self, cfg):
        self.cfg = cfg
        c = cfg.controller
        self.sats = tuple(Saturation(M, c.saturation) for M in (c.M_p, c.M_v, c.M_zeta))
        self.traj = make_trajectory(cfg)
        self.g = cfg.vehicle.gravity

    def law(self, t, x):
        c = self.cfg.controller
        r = self.traj.sample(t)
        out = position_law(
            x[:3],
            x[3:6],
            x[6:],
            r.position,
            r.velocity,
            r.acceleration,
            r.jerk,
            r.snap,
            c.k_p,
            c.k_v,
            c.k_zeta,
            *self.sats,
            self.cfg.vehicle.mass,
            self.g,
        )
        return out, r

    def f(self, t, x):
        out, _ = self.law(t, x)
        return np.concatenate((x[3:6], out.u_p - self.g * E3, out.zeta_dot))

    def rk4(self, t, x, h):
        k1 = self.f(t, x)
        k2 = self.f(t + h / 2, x + h / 2 * k1)
        k3 = self.f(t + h / 2, x + h / 2 * k2)
        k4 = self.f(t + h, x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def initial_state(self, t0, dp=(1.5, -0.8, 0.6), dv=(0.5, 0.3, -0.4), zeta=(0.3, -0.2, 0.1)):
        r = self.traj.sample(t0)
        return np.concatenate(
            (r.position + np.asarray(dp), r.velocity + np.asarray(dv), np.asarray(zeta, float))
        )


def _desired(out, r, exact=True):
    return desired_attitude(
        out.u_p,
        out.u_p_dot,
        out.u_p_ddot,
        r.rotation,
        r.angular_velocity,
        r.angular_acceleration,
        exact_yaw_rate=exact,
    )


def collect_samples(cfg, t0, t1, sample_every):
    """Run the nominal loop from t0 to t1; at every ``sample_every`` s return the
    closed forms at t and the quantities at t ± H_FD (from ±H_FD RK4 steps)."""
    loop = NominalLoop(cfg)
    x = loop.initial_state(t0)
    n = int(round((t1 - t0) / H_RUN))
    every = int(round(sample_every / H_RUN))
    samples = []
    for k in range(n + 1):
        t = t0 + k * H_RUN
        if k % every == 0:
            o, r = loop.law(t, x)
            op, rp = loop.law(t + H_FD, loop.rk4(t, x, H_FD))
            om, rm = loop.law(t - H_FD, loop.rk4(t, x, -H_FD))
            samples.append(
                dict(
                    t=t,
                    o=o,
                    op=op,
                    om=om,
                    r=r,
                    rp=rp,
                    rm=rm,
                    D=_desired(o, r),
                    Dp=_desired(op, rp),
                    Dm=_desired(om, rm),
                )
            )
        if k < n:
            x = loop.rk4(t, x, H_RUN)
    return samples


def rel_err(closed, fd):
    closed, fd = np.asarray(closed), np.asarray(fd)
    return float(np.linalg.norm(closed - fd) / max(np.linalg.norm(closed), FLOOR))


def lissajous_cfg():
    return load_config(PAPER_SIM).with_(
        trajectory={
            "type": "lissajous",
            "center": (0.0, 0.0, 2.0),
            "amplitude": (1.2, 0.8, 0.4),
            "angular_frequency": (0.6, 0.9, 1.3),
            "phase": (0.3, 0.0, 1.1),
            "yaw_profile": "rate",
            "yaw0": 0.4,
            "yaw_rate": 0.5,
        }
    )


@pytest.fixture(scope="module")
def paper_run():
    """Paper trajectory (yaw turn at 30 s), tanh, 28.5 → 31.5 s, sampled every 50 ms."""
    return collect_samples(load_config(PAPER_SIM), 28.5, 31.5, 0.05)


@pytest.fixture(scope="module")
def lissajous_run():
    return collect_samples(lissajous_cfg(), 0.0, 3.0, 0.1)


@pytest.fixture(scope="module", params=FAMILIES)
def family_run(request):
    """Every saturation family on the paper trajectory, across the yaw turn."""
    cfg = load_config(PAPER_SIM).with_(controller={"saturation": request.param})
    assert cfg.controller.saturation == request.param
    return request.param, collect_samples(cfg, 28.5, 30.5, 0.1)


def _runs(paper_run, lissajous_run):
    return {"paper": paper_run, "lissajous": lissajous_run}


# ---------------------------------------------------------------------------
# the run really exercises what it should
# ---------------------------------------------------------------------------
def test_nominal_run_crosses_the_yaw_turn_with_a_saturated_transient(paper_run):
    ts = np.array([s["t"] for s in paper_run])
    assert ts[0] == pytest.approx(28.5) and ts[-1] == pytest.approx(31.5)
    assert np.any((ts > 29.0) & (ts < 31.0))
    # the yaw rate of the reference peaks at the turn (1.1π² ≈ 10.9 rad/s)
    wr = np.array([abs(s["r"].angular_velocity[2]) for s in paper_run])
    assert wr.max() > 10.0
    # at the start the position error saturates σp (|kp p̃1| = 1.125 > Mp = 1)
    s0 = paper_run[0]["o"]
    assert np.max(np.abs(s0.sigma_p)) > 0.6
    # u̇p and üp are far from tiny at the start (so the relative check is meaningful)
    assert np.linalg.norm(s0.u_p_dot) > 1.0 and np.linalg.norm(s0.u_p_ddot) > 1.0


# ---------------------------------------------------------------------------
# u̇p, üp
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["paper", "lissajous"])
def test_u_p_dot_matches_central_difference_of_u_p(which, paper_run, lissajous_run):
    worst = max(
        rel_err(s["o"].u_p_dot, (s["op"].u_p - s["om"].u_p) / (2 * H_FD))
        for s in _runs(paper_run, lissajous_run)[which]
    )
    assert worst <= REL_TOL


@pytest.mark.parametrize("which", ["paper", "lissajous"])
def test_u_p_ddot_matches_central_difference_of_u_p_dot(which, paper_run, lissajous_run):
    worst = max(
        rel_err(s["o"].u_p_ddot, (s["op"].u_p_dot - s["om"].u_p_dot) / (2 * H_FD))
        for s in _runs(paper_run, lissajous_run)[which]
    )
    assert worst <= REL_TOL


def test_zeta_dot_is_sigma_v_of_kv_z2(paper_run):
    for s in paper_run[:5]:
        o = s["o"]
        np.testing.assert_allclose(o.zeta_dot, o.sigma_v, rtol=0, atol=0)
        np.testing.assert_allclose(o.thrust, 0.46 * np.linalg.norm(o.u_p), rtol=1e-14)


# ---------------------------------------------------------------------------
# Rd, ωd, ω̇d
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["paper", "lissajous"])
def test_desired_attitude_is_a_rotation_with_thrust_axis_along_u_p(which, paper_run, lissajous_run):
    for s in _runs(paper_run, lissajous_run)[which]:
        Rd = s["D"][0]
        u = s["o"].u_p
        assert np.linalg.norm(Rd.T @ Rd - np.eye(3)) < 1e-12
        assert np.linalg.det(Rd) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(Rd @ E3, u / np.linalg.norm(u), atol=1e-12)


@pytest.mark.parametrize("which", ["paper", "lissajous"])
def test_omega_d_matches_finite_difference_of_R_d(which, paper_run, lissajous_run):
    """ωd = vee(Rdᵀ(Rd(t+h) - Rd(t-h))/(2h)): covers the derivative of the
    Rodrigues factor Rs as well as of Rr (so Ṙd = Rd[ωd]× holds)."""
    worst = 0.0
    for s in _runs(paper_run, lissajous_run)[which]:
        Rd, Rp, Rm = s["D"][0], s["Dp"][0], s["Dm"][0]
        fd = vee(Rd.T @ (Rp - Rm) / (2 * H_FD))
        worst = max(worst, rel_err(s["D"][1], fd))
    assert worst <= REL_TOL


@pytest.mark.parametrize("which", ["paper", "lissajous"])
def test_omega_d_dot_matches_finite_difference_of_omega_d(which, paper_run, lissajous_run):
    worst = max(
        rel_err(s["D"][2], (s["Dp"][1] - s["Dm"][1]) / (2 * H_FD))
        for s in _runs(paper_run, lissajous_run)[which]
    )
    assert worst <= REL_TOL


def test_R_d_derivative_is_skew_in_the_body_frame(paper_run):
    """Rdᵀ Ṙd (by finite differences) is skew-symmetric: the vee above loses nothing."""
    for s in paper_run:
        Rd, Rp, Rm = s["D"][0], s["Dp"][0], s["Dm"][0]
        S = Rd.T @ (Rp - Rm) / (2 * H_FD)
        assert np.linalg.norm(S + S.T) <= 1e-5 * max(np.linalg.norm(S), 1.0)


# ---------------------------------------------------------------------------
# every saturation family
# ---------------------------------------------------------------------------
def test_every_saturation_family_gives_exact_derivatives(family_run):
    family, samples = family_run
    for s in samples:
        assert rel_err(s["o"].u_p_dot, (s["op"].u_p - s["om"].u_p) / (2 * H_FD)) <= REL_TOL, family
        assert rel_err(s["o"].u_p_ddot, (s["op"].u_p_dot - s["om"].u_p_dot) / (2 * H_FD)) <= REL_TOL, family
        Rd, Rp, Rm = s["D"][0], s["Dp"][0], s["Dm"][0]
        assert rel_err(s["D"][1], vee(Rd.T @ (Rp - Rm) / (2 * H_FD))) <= REL_TOL, family
        assert rel_err(s["D"][2], (s["Dp"][1] - s["Dm"][1]) / (2 * H_FD)) <= REL_TOL, family


def test_saturation_families_give_different_control_laws(family_run):
    """The replaced config really switches the family (σv differs at the start)."""
    family, samples = family_run
    tanh = Saturation(4.0, "tanh")
    other = Saturation(4.0, family)
    s = np.array([1.0, 3.0, 8.0])
    if family == "tanh":
        np.testing.assert_allclose(other(s), tanh(s))
    else:
        assert np.max(np.abs(other(s) - tanh(s))) > 1e-2
    assert Saturation(4.0, family).family == family


# ---------------------------------------------------------------------------
# the yaw (third) component: exact twist of Rs vs the paper's printed ωr3
# ---------------------------------------------------------------------------
TILT = math.radians(30.0)
CONE_RATE = -0.8  # rad/s, the thrust axis precesses about e3 at 30° tilt
YAW_RATE = 0.7  # rad/s, ωr = (0, 0, 0.7)
N_UP = 10.0


def _coning(t):
    """up precessing about e3 at constant tilt, Rr = Rz(ωr3 t)."""
    s, c, W = math.sin(TILT), math.cos(TILT), CONE_RATE
    u = N_UP * np.array([s * math.cos(W * t), s * math.sin(W * t), c])
    ud = N_UP * W * np.array([-s * math.sin(W * t), s * math.cos(W * t), 0.0])
    udd = -N_UP * W * W * np.array([s * math.cos(W * t), s * math.sin(W * t), 0.0])
    return u, ud, udd, rot_z(YAW_RATE * t), np.array([0.0, 0.0, YAW_RATE]), np.zeros(3)


def _coning_desired(t, exact):
    return desired_attitude(*_coning(t), exact_yaw_rate=exact)


def test_exact_yaw_rate_includes_the_twist_of_the_tilted_moving_thrust_axis():
    """For Rs = Rz(φ)Ry(θ)Rz(-φ) the body z rate of Rs is (cos θ - 1) φ̇, so
    ωd3 = ωr3 + (cos θ - 1)Ω: 0.807 rad/s against ωr3 = 0.70 at 30° tilt."""
    t = 0.37
    _, w_exact, _ = _coning_desired(t, True)
    expected = YAW_RATE + (math.cos(TILT) - 1.0) * CONE_RATE
    assert expected == pytest.approx(0.807, abs=1e-3)
    assert w_exact[2] == pytest.approx(expected, abs=1e-12)
    # and it is the true rate of Rd
    Rd = _coning_desired(t, True)[0]
    fd = vee(Rd.T @ (_coning_desired(t + H_FD, True)[0] - _coning_desired(t - H_FD, True)[0]) / (2 * H_FD))
    np.testing.assert_allclose(w_exact, fd, rtol=0, atol=1e-7)


def test_paper_yaw_rate_option_is_omega_r3_and_misses_the_twist():
    t = 0.37
    Rd_p, w_paper, wd_paper = _coning_desired(t, False)
    Rd_e, w_exact, wd_exact = _coning_desired(t, True)
    np.testing.assert_allclose(Rd_p, Rd_e, atol=0)  # same Rd
    assert w_paper[2] == YAW_RATE  # printed (42): e3ᵀωr
    assert wd_paper[2] == 0.0  # printed: e3ᵀω̇r
    np.testing.assert_allclose(w_paper[:2], w_exact[:2], atol=0)  # first two are exact
    # a measurable difference: 0.807 vs 0.700 rad/s
    assert w_exact[2] - w_paper[2] == pytest.approx(0.107, abs=2e-3)
    # and the paper's form is not the rate of Rd
    fd = vee(
        Rd_p.T @ (_coning_desired(t + H_FD, False)[0] - _coning_desired(t - H_FD, False)[0]) / (2 * H_FD)
    )
    assert abs(fd[2] - w_paper[2]) > 0.1


def test_paper_yaw_rate_equals_omega_r3_along_the_closed_loop(paper_run):
    for s in paper_run:
        _, w, wd = _desired(s["o"], s["r"], exact=False)
        assert w[2] == s["r"].angular_velocity[2]
        assert wd[2] == s["r"].angular_acceleration[2]
        np.testing.assert_allclose(w[:2], s["D"][1][:2], atol=0)


def test_exact_and_paper_yaw_rates_coincide_with_the_thrust_axis_on_R_r_e3():
    """No tilt (up ∥ Rr e3, both moving together): the twist term vanishes."""
    Rr = rot_x(0.4) @ rot_z(0.3)
    wr = np.array([0.0, 0.0, 1.3])
    u = 7.0 * (Rr @ E3)
    ud = 7.0 * (Rr @ np.cross(wr, E3))  # = 0 for a pure body-z rate
    _, we, _ = desired_attitude(u, ud, np.zeros(3), Rr, wr, np.zeros(3), exact_yaw_rate=True)
    _, wp, _ = desired_attitude(u, ud, np.zeros(3), Rr, wr, np.zeros(3), exact_yaw_rate=False)
    np.testing.assert_allclose(we, wp, atol=1e-12)


def test_desired_attitude_refuses_thrust_opposite_to_R_r_e3():
    with pytest.raises(DesiredAttitudeError):
        desired_attitude(-E3 * 9.81, np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
