"""Loop margins of the law linearised about hover (quad_mrp_control/core/law/margins.py):
closed forms, python-control as the reference, finite differences of the real law, the
certifier's margin_* conditions, and the simulator's onset of oscillation."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from quad_mrp_control import certify as certify_cli
from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.law.certifier import certify
from quad_mrp_control.core.law.controller import TrackingController, VehicleState
from quad_mrp_control.core.law.margins import (
    LOOPS,
    _plant,
    closed_loop_spectra,
    discrete_loops,
    frequency_margins,
    linear_law,
    loop_margins,
    margin_conditions,
    zoh,
)
from quad_mrp_control.core.law.rotation import exp_so3
from quad_mrp_control.core.reference.trajectory import Reference
from quad_mrp_control.core.sim.closed_loop import simulate

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "config").glob("*.yaml"))


@pytest.fixture(scope="module")
def table1():
    """Table 1 as the paper simulates it: τm 5 ms, 100 Hz, no latency."""
    return load_config(ROOT / "config" / "paper_sim.yaml")


def _margins(cfg):
    return {k: (m.phase_margin_deg, m.delay_margin_s) for k, m in loop_margins(cfg).items()}


# ---------------------------------------------------------------------------
# the margins of a frequency response: closed forms and python-control
# ---------------------------------------------------------------------------
def _pd_lag(kp, kd, J, tau, delay=0.0):
    """L(jω) = (kd s + kp) e^{−s delay} / (J s² (1 + τ s))."""

    def L(w):
        s = 1j * np.asarray(w, float)
        return (kd * s + kp) * np.exp(-s * delay) / (J * s**2 * (1 + tau * s))

    return L


@pytest.mark.parametrize("kp, kd, J, tau", [(0.762, 0.05, 2.24e-3, 0.0), (0.762, 0.05, 2.24e-3, 0.005),
                                            (0.762, 0.05, 2.24e-3, 0.04), (1.0, 1.0, 1.0, 0.2)])  # fmt: skip
def test_pd_double_integrator_with_lag_matches_its_closed_form(kp, kd, J, tau):
    """|L(jωc)| = 1 is the cubic J²τ² u³ + J² u² − kd² u − kp² = 0 in u = ωc² (for τ = 0 the
    quadratic's root u = (kd² + √(kd⁴ + 4 J² kp²))/(2 J²)); PM = atan(kd ωc/kp) − atan(τ ωc);
    the phase tends to −180° from above and never crosses it: no gain margin."""
    if tau == 0.0:
        u = (kd**2 + math.sqrt(kd**4 + 4 * J**2 * kp**2)) / (2 * J**2)
    else:
        roots = np.roots([J**2 * tau**2, J**2, -(kd**2), -(kp**2)])
        u = float(max(r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0))
    wc = math.sqrt(u)
    pm = math.degrees(math.atan(kd * wc / kp) - math.atan(tau * wc))
    m = frequency_margins(_pd_lag(kp, kd, J, tau), w_max=1e5)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-7)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    assert m.gain_margin == math.inf
    # python-control's polynomial method on the same rational loop
    s = control.tf("s")
    gm, pm_c, _, _, wc_c, _ = control.stability_margins((kd * s + kp) / (J * s**2 * (1 + tau * s)))
    assert pm_c == pytest.approx(pm, abs=1e-6) and wc_c == pytest.approx(wc, rel=1e-7)


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.03, 0.06])
def test_a_pure_delay_leaves_the_crossover_and_takes_its_phase(delay):
    """e^{−s d} keeps |L|, so ωc stays and PM drops by ωc d: DM = PM/ωc shrinks by d exactly;
    the exact exponential agrees with a 10th-order Padé model through python-control."""
    kp, kd, J, tau = 1.0, 1.0, 1.0, 0.05
    free = frequency_margins(_pd_lag(kp, kd, J, tau), w_max=1e4)
    m = frequency_margins(_pd_lag(kp, kd, J, tau, delay), w_max=1e4, delay=delay)
    assert m.crossover_rad_s == pytest.approx(free.crossover_rad_s, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(
        free.phase_margin_deg - math.degrees(free.crossover_rad_s * delay), abs=1e-7
    )
    assert m.delay_margin_s == pytest.approx(math.radians(m.phase_margin_deg) / m.crossover_rad_s, rel=1e-9)
    assert m.delay_margin_s == pytest.approx(free.delay_margin_s - delay, abs=1e-10)
    s = control.tf("s")
    L = (kd * s + kp) / (J * s**2 * (1 + tau * s))
    if delay:
        L = L * control.tf(*control.pade(delay, 10))
    _, pm_c, _, _, wc_c, _ = control.stability_margins(L)
    assert pm_c == pytest.approx(m.phase_margin_deg, abs=1e-4) and wc_c == pytest.approx(
        m.crossover_rad_s, rel=1e-6
    )


def test_gain_margin_of_an_integrator_and_double_lag_is_its_closed_form():
    """L = K/(s (1 + s)²): ∠L = −180° at ω = 1 where |L| = K/2, so GM = 2/K."""
    K = 0.5

    def L(w):
        s = 1j * np.asarray(w, float)
        return K / (s * (1 + s) ** 2)

    m = frequency_margins(L, w_max=1e3)
    assert m.gain_margin == pytest.approx(2 / K, rel=1e-9)
    s = control.tf("s")
    gm, pm, _, wpc, wc, _ = control.stability_margins(K / (s * (1 + s) ** 2))
    assert m.gain_margin == pytest.approx(gm, rel=1e-4)  # its z roots sit a hair off |z| = 1
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6) and m.crossover_rad_s == pytest.approx(
        wc, rel=1e-7
    )


# ---------------------------------------------------------------------------
# the discrete loops against python-control
# ---------------------------------------------------------------------------
def test_zero_order_hold_plant_equals_python_controls(table1):
    T = 1.0 / table1.simulation.control_rate
    for kind, J, sign in (("attitude", 2.24e-3, 1.0), ("horizontal", 2.9e-3, -1.0), ("vertical", 1.0, 1.0)):
        A, B, C = _plant(kind, J, 9.81, 0.005, sign)
        Ad, Bd = zoh(A, B, T)
        ref = control.sample_system(control.ss(A, B, C, np.zeros((len(C), 1))), T, "zoh")
        np.testing.assert_allclose(Ad, ref.A, atol=1e-13)
        np.testing.assert_allclose(Bd, ref.B, atol=1e-15)


@pytest.mark.parametrize("latency", [0.0, 0.02])
@pytest.mark.parametrize("loop", ["roll", "yaw", "vertical"])
def test_discrete_loop_margins_equal_python_controls(table1, loop, latency):
    """The loop built again from python-control objects (zoh plant, the controller as a
    discrete state space, z⁻ⁿ), margins by its polynomial method, closed-loop poles by
    feedback: the same numbers."""
    cfg = table1.with_(simulation={"odom_latency": latency})
    lp = discrete_loops(cfg)[loop]
    T, n = lp.T, lp.n
    Pd = control.ss(lp.Ad, lp.Bd, lp.C, np.zeros((len(lp.C), 1)), T)
    Kd = control.ss(np.eye(len(lp.Fc)) + T * lp.Fc, T * lp.Ec, lp.Cc, lp.Dc, T)
    L = -(control.tf([1], [1] + [0] * n, T) * control.ss2tf(Kd * Pd))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 'poly' may fall back to 'frd' and say so
        gm, pm, _, _, wc, _ = control.stability_margins(L)
    m = loop_margins(cfg)[loop]
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-5)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-7)
    assert m.gain_margin == pytest.approx(gm, rel=1e-4)  # its z roots sit a hair off |z| = 1
    poles = control.feedback(L, 1).poles()
    if loop != "vertical":  # the rate integral's neutral mode, at z = 1 (set aside by both)
        i = int(np.argmin(abs(poles - 1.0)))
        assert abs(poles[i] - 1.0) < 1e-6
        poles = np.delete(poles, i)
    assert m.spectral_radius == pytest.approx(max(abs(poles)), abs=1e-7)


@pytest.mark.parametrize("rate, pm_tol", [(100.0, 0.05), (50.0, 0.3), (25.0, 2.5)])
def test_half_period_delay_model_agrees_with_the_exact_discrete_loop(table1, rate, pm_tol):
    """The continuous roll loop with the hold as half a period of delay and the Euler
    integral as 1/s one half period later still: the discrete loop's phase margin within
    0.05° at 100 Hz (ωc T = 0.26), 0.3° at 50 Hz, 2.5° at 25 Hz (ωc T = 1)."""
    cfg = table1.with_(simulation={"control_rate": rate})
    law, T = linear_law(cfg), 1.0 / rate
    J, tm = cfg.vehicle.inertia[0], cfg.vehicle.rotor_time_constant
    a, b, e, k = law.a[0], law.b[0], law.e[0], law.eps_omega[0]

    def L(w):
        s = 1j * np.asarray(w, float)
        C = a + b * s + e * k * np.exp(-s * T / 2)  # ϵ̃ = kϑ ∫ω, one Euler step late
        return C * np.exp(-s * T / 2) / (J * s**2 * (1 + tm * s))

    cont = frequency_margins(L, w_max=1e4, delay=T)
    disc = loop_margins(cfg)["roll"]
    assert cont.phase_margin_deg == pytest.approx(disc.phase_margin_deg, abs=pm_tol)
    assert cont.crossover_rad_s == pytest.approx(disc.crossover_rad_s, rel=0.02)
    assert cont.delay_margin_s == pytest.approx(disc.delay_margin_s, rel=0.1)


# ---------------------------------------------------------------------------
# the linear law against finite differences of the real one
# ---------------------------------------------------------------------------
P0 = np.array([0.3, -0.2, 1.5])  # hover point (world ENU)


def _hover_reference():
    z = np.zeros(3)
    return Reference(P0.copy(), z, z, z, z, np.eye(3), z, z)


def _law_at(cfg, dp=(0, 0, 0), dv=(0, 0, 0), phi=(0, 0, 0), w=(0, 0, 0), zeta=(0, 0, 0), eps=(0, 0, 0)):
    """(u, ẋc) of the real law at a hover state: u = (τ1, τ2, τ3, T/m − g), ẋc = (ζ̇, ϵ̃̇)."""
    ctrl = TrackingController(cfg)
    ctrl.zeta, ctrl.eps = np.array(zeta, float), np.array(eps, float)
    state = VehicleState(
        P0 + np.array(dp, float), np.array(dv, float), exp_so3(np.array(phi, float)), np.array(w, float)
    )
    cmd = ctrl.update(0.0, state, _hover_reference())
    snap = ctrl.snapshot()
    u = np.concatenate((cmd.torque, [cmd.thrust / cfg.vehicle.mass - cfg.vehicle.gravity]))
    return u, np.asarray(snap.zeta_dot), np.asarray(snap.eps_dot)


def _derivative(cfg, field, i, h=1e-6):
    v = np.zeros(3)
    v[i] = h
    up, zp, ep = _law_at(cfg, **{field: v})
    um, zm, em = _law_at(cfg, **{field: -v})
    return (up - um) / (2 * h), (zp - zm) / (2 * h), (ep - em) / (2 * h)


@pytest.mark.parametrize(
    "controller",
    [
        {},
        {"attitude_integral": "rate_mrp", "c_eps": 0.5},
        {"attitude_integral": "mrp", "c_eps": 0.25, "saturation": "arctan"},
        {"saturation": "algebraic", "k_theta": [12.0, 14.0, 20.0], "k_omega": [0.05, 0.06, 0.08],
         "M_omega": [0.05, 0.07, 0.09]},
    ],
)  # fmt: skip
def test_linear_gains_are_the_finite_differences_of_the_law(table1, controller):
    """Every entry of the loops' controller matrices (Dc, Cc: ∂u/∂y, ∂u/∂xc; Ec, Fc: ∂ẋc/∂y,
    ∂ẋc/∂xc) is the central difference of TrackingController's torque, thrust and integral
    rates at hover: x with pitch, y with roll (the sign), z with the thrust, yaw alone."""
    cfg = table1.with_(controller=controller)
    law = linear_law(cfg)
    rel = dict(rel=1e-5, abs=1e-7)
    # horizontal axes: y = (p̃, ṽ, φ, ω), xc = (ζ, ϵ̃)
    for world, body, sign in ((0, 1, 1.0), (1, 0, -1.0)):
        Dc, Cc, Ec, Fc = law.horizontal_matrices(sign, body)
        for j, (field, i) in enumerate((("dp", world), ("dv", world), ("phi", body), ("w", body))):
            du, dz, de = _derivative(cfg, field, i)
            assert du[body] == pytest.approx(Dc[0, j], **rel), (world, field)
            assert dz[world] == pytest.approx(Ec[0, j], **rel), (world, field)
            assert de[body] == pytest.approx(Ec[1, j], **rel), (world, field)
        for j, (field, i) in enumerate((("zeta", world), ("eps", body))):
            du, dz, de = _derivative(cfg, field, i)
            assert du[body] == pytest.approx(Cc[0, j], **rel), (world, field)
            assert dz[world] == pytest.approx(Fc[0, j], **rel), (world, field)
            assert de[body] == pytest.approx(Fc[1, j], **rel), (world, field)
    # vertical: y = (p̃z, ṽz), xc = (ζz,), u = T/m − g
    Dc, Cc, Ec, Fc = law.vertical_matrices()
    for j, field in enumerate(("dp", "dv")):
        du, dz, _ = _derivative(cfg, field, 2)
        assert du[3] == pytest.approx(Dc[0, j], **rel) and dz[2] == pytest.approx(Ec[0, j], **rel)
    du, dz, _ = _derivative(cfg, "zeta", 2)
    assert du[3] == pytest.approx(Cc[0, 0], **rel) and dz[2] == pytest.approx(Fc[0, 0], **rel)
    # the attitude loops (Rd held): y = (φ, ω), xc = (ϵ̃,), every body axis
    for body in (0, 1, 2):
        Dc, Cc, Ec, _ = law.attitude_matrices(body)
        for j, field in enumerate(("phi", "w")):
            du, _, de = _derivative(cfg, field, body)
            assert du[body] == pytest.approx(Dc[0, j], **rel) and de[body] == pytest.approx(Ec[0, j], **rel)
        du, _, _ = _derivative(cfg, "eps", body)
        assert du[body] == pytest.approx(Cc[0, 0], **rel)


def test_table1_roll_loop_is_the_hand_derivation(table1):
    """J1 φ̈ = −(kϑ/16 φ + kω φ̇ + kϵ ϵ̃), ϵ̃ = kϑ ∫ω: 0.75, 0.05 and 0.001 × 12 for Table 1."""
    law = linear_law(table1)
    assert law.a == (0.75, 0.75, 0.75) and law.b == (0.05, 0.05, 0.05) and law.e == (0.001,) * 3
    assert law.eps_omega == (12.0,) * 3 and law.eps_phi == (0.0,) * 3
    assert law.up == pytest.approx((-6.0 * 0.75, -6.0, -0.5))  # −kv kp p̃ − kv ṽ − kζ ζ


# ---------------------------------------------------------------------------
# Table 1's numbers and the certifier
# ---------------------------------------------------------------------------
def test_table1_roll_loop_has_45_degrees_and_30_ms(table1):
    m = loop_margins(table1)
    assert m["roll"].phase_margin_deg == pytest.approx(44.6, abs=0.1)
    assert m["roll"].delay_margin_s == pytest.approx(0.0303, abs=0.0002)
    assert m["roll"].crossover_rad_s == pytest.approx(25.66, abs=0.01)
    assert list(m) == list(LOOPS)
    assert all(x.stable for x in m.values())


def test_every_margin_condition_is_in_the_certificate_by_name(table1):
    cert = certify(table1)
    names = [c.name for c in cert.conditions]
    expected = [f"margin_{loop}_{kind}" for loop in LOOPS for kind in ("phase", "delay")]
    assert [n for n in names if n.startswith("margin_")] == expected
    assert names.index("margin_vertical_delay") + 1 == names.index("rotor_thrust")  # before rotor sufficiency
    for c in cert.conditions:
        if c.name.startswith("margin_"):
            assert c.relation == "<=" and c.holds
            assert c.lhs == (30.0 if c.name.endswith("phase") else pytest.approx(0.01))
    assert cert.margins["roll"].phase_margin_deg == cert.condition("margin_roll_phase").rhs
    d = cert.as_dict()
    assert set(d["margins"]) == set(LOOPS)
    assert d["margins"]["roll"]["delay_margin_s"] == cert.condition("margin_roll_delay").rhs


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_config_certifies_with_its_margins(path, capsys):
    paper = "paper" in path.stem or path.stem == "hover"  # the paper's reading: exit 3
    assert certify_cli.main([str(path)]) == (3 if paper else 0)
    out = capsys.readouterr().out
    assert "loop margins" in out and ("PAPER'S READING HOLDS" if paper else "CERTIFIED") in out
    for loop in LOOPS:
        assert f"margin_{loop}_phase" in out and f"  {loop} " in out


def test_table1_with_a_40_ms_motor_lag_is_refused_by_margin_roll_phase(table1):
    cert = certify(table1.with_(vehicle={"rotor_time_constant": 0.04}))
    assert not cert.certified
    failing = {c.name for c in cert.failing}
    assert "margin_roll_phase" in failing
    assert failing <= {f"margin_{loop}_{k}" for loop in LOOPS for k in ("phase", "delay")}
    assert cert.margins["roll"].phase_margin_deg == pytest.approx(7.9, abs=0.2)


def test_an_unstable_loop_fails_both_conditions_saying_so(table1):
    cfg = table1.with_(simulation={"control_rate": 1000.0, "physics_rate": 1000.0, "odom_latency": 0.06})
    m = loop_margins(cfg)
    assert not m["roll"].stable and m["roll"].spectral_radius > 1.0
    assert m["roll"].phase_margin_deg == -math.inf and m["roll"].delay_margin_s == -math.inf
    assert math.isnan(m["roll"].gain_margin)
    conds = {c.name: c for c in margin_conditions(cfg, m)}
    for kind in ("phase", "delay"):
        c = conds[f"margin_roll_{kind}"]
        assert not c.holds and "UNSTABLE" in c.description
    assert conds["margin_vertical_phase"].holds  # the thrust path keeps its phase


def test_a_latency_longer_than_the_model_evaluates_fails_every_margin_condition(table1, capsys):
    cfg = table1.with_(simulation={"control_rate": 1000.0, "odom_latency": 0.081})
    cert = certify(cfg)
    margins = [c for c in cert.conditions if c.name.startswith("margin_")]
    assert len(margins) == 10 and not any(c.holds for c in margins)
    assert all("81 control periods, more than the 80" in c.description for c in margins)
    assert "not evaluated" in certify_cli.format_table(cert, cfg)


def test_min_delay_margin_defaults_to_latency_plus_one_period(table1):
    cfg = table1.with_(simulation={"odom_latency": 0.01})
    c = {x.name: x for x in margin_conditions(cfg)}
    assert c["margin_roll_delay"].lhs == pytest.approx(0.02)
    cfg = cfg.with_(controller={"min_delay_margin": 0.005, "min_phase_margin": 20.0})
    c = {x.name: x for x in margin_conditions(cfg)}
    assert c["margin_roll_delay"].lhs == 0.005 and c["margin_roll_phase"].lhs == 20.0


# ---------------------------------------------------------------------------
# the rate integral's memory mode
# ---------------------------------------------------------------------------
def test_rate_integral_memory_is_neutral_with_rd_held_and_drifts_with_the_position_loop(table1):
    """ϵ̃̇ = kϑ ω̃ with Rd held leaves an eigenvalue at exactly z = 1; with the position loop
    closed ϵ̃ also integrates ωd, which exceeds the rate of Rd by kv(φ − φd): the mode grows
    (docs/certifier.md). The mrp integral has no such mode; rate_mrp drifts unless cϵ/4 > kv."""
    spectra = closed_loop_spectra(table1)
    for loop in ("roll", "pitch", "yaw"):
        assert abs(spectra[loop][1] - 1.0) < 1e-12
    T = 1.0 / table1.simulation.control_rate
    drift = math.log(abs(spectra["horizontal_x"][1])) / T
    assert 0.12 < drift < 0.14
    assert spectra["vertical"][1] is None
    assert all(
        z is None
        for _, z in closed_loop_spectra(
            table1.with_(controller={"attitude_integral": "mrp", "c_eps": 0.25})
        ).values()
    )
    for c_eps, grows in ((0.5, True), (30.0, False)):  # cϵ/4 against kv σv'(0) = 6
        m = loop_margins(table1.with_(controller={"attitude_integral": "rate_mrp", "c_eps": c_eps}))
        assert (m["horizontal"].drift_rate_per_s > 0) == grows


def test_simulated_integral_grows_at_the_predicted_drift_rate(table1):
    """The nonlinear closed loop (100 Hz, τm 5 ms, noise off) from a 2 cm, 0.5° hover offset:
    ϵ̃2 grows as e^{rt} with the rate of the horizontal_x memory mode, within 10 %."""
    cfg = load_config(ROOT / "config" / "hover.yaml").with_(
        simulation={"noise": False, "initial_position": (0.02, 0.0, 1.5), "initial_rpy_deg": (0.0, 0.5, 0.0),
                    "duration": 20.0}
    )  # fmt: skip
    log = simulate(cfg)
    t, eps = log["t"], np.abs(log["eps"][:, 1])
    sel = (t > 8.0) & (t < 20.0)
    rate = np.polyfit(t[sel], np.log(eps[sel]), 1)[0]
    T = 1.0 / cfg.simulation.control_rate
    predicted = math.log(abs(closed_loop_spectra(cfg)["horizontal_x"][1])) / T
    assert rate == pytest.approx(predicted, rel=0.1)


# ---------------------------------------------------------------------------
# against the simulator: the delay margin predicts the latency that makes it oscillate
# ---------------------------------------------------------------------------
def _envelope_ratio(cfg, latency_ms: int) -> float:
    """Peak |ϑ̃| over the last 0.5 s of a 3 s run over its peak in 0.5–1 s."""
    log = simulate(cfg.with_(simulation={"odom_latency": latency_ms / 1000.0}))
    a, t = np.max(np.abs(log["theta_err"]), axis=1), log["t"]
    return float(a[t > 2.5].max() / a[(t > 0.5) & (t < 1.0)].max())


def test_delay_margin_brackets_the_latency_at_which_the_simulated_loop_oscillates():
    """At 1 kHz (latency steps of 1 ms), no noise, from a 0.5° offset on every axis (the
    saturations stay near their linear region): the attitude error decays with a latency of
    0.8 × the least predicted delay margin and grows with 1.2 ×. (Measured: it decays at
    32 ms, holds at 34 ms and grows from 36 ms; the prediction is 34.8 ms, roll.)"""
    cfg = load_config(ROOT / "config" / "hover.yaml").with_(
        simulation={"noise": False, "control_rate": 1000.0, "physics_rate": 1000.0, "duration": 3.0,
                    "initial_position": (0.0, 0.0, 1.5), "initial_rpy_deg": (0.5, 0.5, 0.5)}
    )  # fmt: skip
    m = loop_margins(cfg)
    dm = min(x.delay_margin_s for x in m.values())
    assert dm == m["roll"].delay_margin_s == pytest.approx(0.0348, abs=0.0005)
    assert _envelope_ratio(cfg, math.floor(0.8 * dm * 1000)) < 0.5
    assert _envelope_ratio(cfg, math.ceil(1.2 * dm * 1000)) > 2.0
