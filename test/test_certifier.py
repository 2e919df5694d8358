"""Bounds certifier (quad_mrp_control/core/law/certifier.py) and the trajectory
envelope it relies on (quad_mrp_control/core/reference/trajectory.py)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from quad_mrp_control.core.config import ConfigError, load_config
from quad_mrp_control.core.law.certifier import Condition, certify
from quad_mrp_control.core.law.rotation import vee
from quad_mrp_control.core.law.saturation import FAMILIES, Saturation
from quad_mrp_control.core.reference.trajectory import make_trajectory

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "config"
F = 2 * math.pi / 15


@pytest.fixture(scope="module")
def experiment():
    return load_config(CONFIG_DIR / "paper_experiment.yaml")


@pytest.fixture(scope="module")
def sim():
    return load_config(CONFIG_DIR / "paper_sim.yaml")


def failing_names(cert):
    return {c.name for c in cert.failing}


# ---------------------------------------------------------------------------
# the paper's figures (Table 1, experiment)
# ---------------------------------------------------------------------------
def test_experiment_config_holds_under_the_papers_reading_and_is_not_certified(experiment):
    """The paper's file declares the printed readings: they hold (the paper's figures), the
    sound ones refuse it, by name, and only the sound ones make a certificate."""
    cert = certify(experiment)
    assert cert.reading == "paper" and cert.holds is True
    assert cert.failing == []
    assert all(c.holds for c in cert.conditions)
    assert cert.certified is False
    refused = {c.name for c in cert.sound_failing}
    assert {"51a", "allocation_upper", "allocation_lower"} <= refused
    assert cert.verdict.startswith(
        "PAPER'S READING HOLDS: paper's reading: holds; sound reading: refused by 51a"
    )
    assert "allocation_upper" not in [c.name for c in cert.conditions]  # the paper checks each axis alone


def test_experiment_thrust_bound_is_9_01_N(experiment):
    """(40) with Table 1 and Ka12 = Ka3 = f²: m(g + √3(Mv+Mζ) + √2 f²) = 9.01 N."""
    cert = certify(experiment)
    assert round(cert.thrust_max, 2) == 9.01
    m, g = 0.46, 9.81
    assert cert.thrust_max == pytest.approx(m * (g + math.sqrt(3) * 5.5 + math.sqrt(2) * F**2), rel=1e-12)


def test_experiment_torque_bounds_are_the_papers(experiment):
    cert = certify(experiment)
    assert cert.lambda_ddot == "printed"
    assert tuple(round(x, 2) for x in cert.torque_max) == (0.49, 0.57, 0.73)


def test_experiment_lemma5_constants(experiment):
    lam = certify(experiment).lambdas
    assert lam["Lambda_u_ddot"] == pytest.approx(52.70, abs=0.005)
    assert lam["Lambda_omega"] == pytest.approx(6.9, abs=0.05)
    assert lam["Lambda_omega_dot"] == pytest.approx(91.0, abs=1.0)
    # Λω = (3Λu̇² + Kω²)^½ with the slow yaw Kω = 2π/90
    assert lam["Lambda_omega"] == pytest.approx(
        math.sqrt(3 * lam["Lambda_u_dot"] ** 2 + (2 * math.pi / 90) ** 2), rel=1e-12
    )
    # ι = (1 + (1+δ)²) Mϑ/4 + Mω + Mϵ
    assert lam["iota"] == pytest.approx([(1 + 1.06**2) * 0.3 / 4 + 0.05 + 0.02] * 3, rel=1e-12)
    # the denominator D = g - Ka3 - σv(Mv) - σζ(Mζ)
    assert lam["D"] == pytest.approx(9.81 - F**2 - 4 * math.tanh(1) - 1.5 * math.tanh(1), rel=1e-12)


def test_torque_bound_formula_60(experiment):
    cert = certify(experiment)
    lam = cert.lambdas
    J = np.asarray(experiment.vehicle.inertia)
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        expected = (
            J[i] * lam["Lambda_omega_dot"]
            + 0.5 * abs(J[k] - J[j]) * lam["Lambda_omega"] ** 2
            + lam["iota"][i]
        )
        assert cert.torque_max[i] == pytest.approx(expected, rel=1e-12)
        assert cert.condition(("51a", "51b", "51c")[i]).lhs == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("how", ["argument", "config"])
def test_complete_lambda_ddot_raises_the_torque_bounds(experiment, how):
    """The complete reading adds the omitted term kv kp σ'v σ'p ṽ̇ of üp (≤ kv kp (αv +
    σv(Mv)/2) = 13.78), and bounds ‖ωd‖, ‖ω̇d‖ by the derived components (the printed Λω,
    Λω̇ omit the twist of Rs in ωd3 and the −2 x3 term of (43), docs/per_axis_bounds.md):
    Λω 6.91 -> 8.12 rad/s, Λω̇ 91.8 -> 175 rad/s², and Table 1 no longer certifies on the
    experiment's actuators ((0.70, 0.84, 1.18) N m against (0.55, 0.65, 0.80))."""
    from quad_mrp_control.core.law.axis_bounds import omega_d_component_bounds

    printed = certify(experiment)
    if how == "argument":
        cert = certify(experiment, lambda_ddot="complete")
    else:
        cert = certify(experiment.with_(controller={"lambda_ddot": "complete"}))
    assert cert.lambda_ddot == "complete"
    sv = Saturation(4.0, "tanh")
    extra = 6.0 * 0.75 * (sv.alpha + sv.sigma_M / 2)
    assert extra == pytest.approx(13.78, abs=0.005)
    lam, lp = cert.lambdas, printed.lambdas
    assert (lam["Lambda_u_ddot"] - lp["Lambda_u_ddot"]) == pytest.approx(extra / lp["D"], rel=1e-12)
    comp = omega_d_component_bounds(experiment, cert.envelope, lam)
    assert lam["Lambda_omega"] == pytest.approx(
        math.hypot(comp["derived_omega_12"], comp["derived_omega_i"][2])
    )
    assert lam["Lambda_omega_dot"] == pytest.approx(
        math.hypot(comp["derived_omega_dot_12"], comp["derived_omega_dot_i"][2])
    )
    assert lam["Lambda_omega"] == pytest.approx(8.12, abs=0.01)
    assert lam["Lambda_omega_dot"] == pytest.approx(175.4, abs=0.1)
    assert lam["printed_Lambda_omega_dot"] > lp["Lambda_omega_dot"]  # Λü's extra term alone
    np.testing.assert_allclose(cert.torque_max, (0.701, 0.839, 1.180), atol=0.002)
    assert all(c > p for c, p in zip(cert.torque_max, printed.torque_max))
    assert cert.thrust_max == printed.thrust_max
    assert {c.name for c in cert.failing} == {"51a", "51b", "51c"}


def test_sim_config_is_certified_with_larger_torque_bounds(sim, experiment):
    cs, ce = certify(sim), certify(experiment)
    assert cs.holds and cs.reading == "paper", [c.name for c in cs.failing]
    assert cs.envelope.K_omega == pytest.approx(1.1 * math.pi**2, rel=1e-12)
    assert cs.envelope.K_omega_dot == pytest.approx(
        math.pi * (1.1 * math.pi) ** 2 * 4 / (3 * math.sqrt(3)), rel=1e-12
    )
    assert all(s > e + 0.2 for s, e in zip(cs.torque_max, ce.torque_max))
    assert cs.lambdas["Lambda_omega"] > 12.0
    assert round(cs.thrust_max, 2) == 9.01  # the yaw turn does not change (40)


def test_hover_config_holds_under_the_papers_reading():
    cert = certify(load_config(CONFIG_DIR / "hover.yaml"))
    assert cert.holds and cert.reading == "paper", [c.name for c in cert.failing]


def test_a_1_g_hover_is_refused_by_the_allocation():
    """The paper's per-axis rotor sufficiency passes a 1 g vehicle whose rotors cannot make the
    torques (60) at the thrust it can command: the sound reading refuses it, by name."""
    cfg = load_config(CONFIG_DIR / "hover.yaml")
    light = cfg.with_(vehicle={"mass": 1e-3})
    cert = certify(light)
    assert not cert.certified
    assert {"allocation_upper", "allocation_lower"} <= {c.name for c in cert.sound_failing}
    sound = certify(light.with_(controller={"lambda_ddot": "complete", "iota": "sound"}))
    assert sound.reading == "sound" and not sound.holds
    low = sound.condition("allocation_lower")
    assert low.rhs < 0 and "controller.thrust_min" in low.description


def test_certificate_lists_every_condition_once_with_both_sides(experiment):
    cert = certify(experiment)
    names = [c.name for c in cert.conditions]
    assert len(names) == len(set(names))
    for needed in (
        "10a",
        "10b",
        "10c",
        "10d",
        "10e",
        "22a",
        "22b",
        "22c",
        "22d_vertical",
        "22d_thrust",
        "40_thrust",
        "51a",
        "51b",
        "51c",
        "eps_capacity",
        "zeta_capacity",
        "lemma5_denominator",
        "envelope",
    ):
        assert needed in names
        c = cert.condition(needed)
        assert isinstance(c, Condition) and c.name == needed
        assert math.isfinite(c.lhs) and math.isfinite(c.rhs) and isinstance(c.holds, bool)
    with pytest.raises(KeyError):
        cert.condition("no_such_condition")
    assert cert.holds == all(c.holds for c in cert.conditions)
    assert cert.certified == (cert.holds and cert.reading == "sound")


def test_condition_with_a_non_finite_side_does_not_hold():
    assert not Condition("x", float("nan"), 1.0, "<", "").holds
    assert not Condition("x", 0.0, float("inf"), "<", "").holds
    assert not Condition("x", 1.0, 1.0, "<", "").holds
    assert Condition("x", 1.0, 1.0, "<=", "").holds


@pytest.mark.parametrize("family", FAMILIES)
def test_every_saturation_family_gets_finite_bounds(experiment, family):
    cert = certify(experiment.with_(controller={"saturation": family}))
    assert math.isfinite(cert.thrust_max) and all(math.isfinite(x) for x in cert.torque_max)
    assert cert.condition("22b").rhs == pytest.approx(Saturation(4.0, family).sigma_M)


# ---------------------------------------------------------------------------
# each condition can be broken and is then reported by name
# ---------------------------------------------------------------------------
BIG_ACTUATORS = {
    "thrust_max": 20.0,
    "rotor_thrust_max": (6.0,) * 4,
    "torque_max": (5.0,) * 3,
    "arm_length": 1.0,
    "yaw_coefficients": (1.0,) * 4,
}

# name → (with_ arguments, expected failing set or None for "name among others")
BREAKERS = {
    "22b_M_zeta": ("22b", {"controller": {"M_zeta": 1.6}}, {"22b"}),
    "22b_b_Mp": ("22b", {"controller": {"b_Mp": 0.1}}, {"22b"}),
    "22c": ("22c", {"controller": {"k_v": 5.0}}, {"22c"}),
    # the vertical part of (22d), which the paper's 'max' would hide, fails alone
    "22d_vertical": ("22d_vertical", {"envelope": {"K_a3": 4.5}, "vehicle": BIG_ACTUATORS}, {"22d_vertical"}),
    # (22d)'s thrust part and (40) are the same inequality rearranged
    "22d_thrust": ("22d_thrust", {"vehicle": {"thrust_max": 9.0}}, {"22d_thrust", "40_thrust"}),
    "51a": ("51a", {"vehicle": {"torque_max": (0.48, 0.65, 0.80)}}, {"51a"}),
    "51b": ("51b", {"vehicle": {"torque_max": (0.55, 0.56, 0.80)}}, {"51b"}),
    "51c": ("51c", {"vehicle": {"torque_max": (0.55, 0.65, 0.72)}}, {"51c"}),
    # ι grows on every axis: the tight 51a goes too
    "51c_M_theta": ("51c", {"controller": {"M_theta": 0.45}}, {"51a", "51c"}),
    # 10a is implied by 22b and 22d_vertical, so it cannot fail alone
    "10a": ("10a", {"envelope": {"K_a3": 9.8}, "vehicle": BIG_ACTUATORS}, None),
    "eps_capacity_d": ("eps_capacity", {"controller": {"d_Mtheta": 0.025}}, {"eps_capacity"}),
    "eps_capacity_M": ("eps_capacity", {"controller": {"M_eps": 0.015}}, {"eps_capacity"}),
    "40_thrust": ("40_thrust", {"vehicle": {"thrust_max": 9.0}}, {"22d_thrust", "40_thrust"}),
    "envelope": ("envelope", {"envelope": {"K_j": 0.05}}, {"envelope"}),
    "rotor_yaw": ("rotor_yaw", {"vehicle": {"yaw_coefficients": (0.1,) * 4}}, {"rotor_yaw"}),
}


@pytest.mark.parametrize("case", list(BREAKERS))
def test_breaking_one_condition_is_reported_by_name(experiment, case):
    name, changes, expected = BREAKERS[case]
    cfg = experiment.with_(**changes)
    cert = certify(cfg)
    assert cert.certified is False
    assert name in failing_names(cert)
    assert not cert.condition(name).holds
    if expected is not None:
        assert failing_names(cert) == expected


def test_22a_is_refused_by_the_config_and_reported_by_the_certifier(experiment):
    with pytest.raises(ConfigError) as info:
        experiment.with_(controller={"M_v": 1.0})
    assert info.value.key == "controller.M_v" and "22a" in info.value.rule
    for M_v in (1.0, 0.9):
        bad = dataclasses.replace(experiment, controller=dataclasses.replace(experiment.controller, M_v=M_v))
        cert = certify(bad)
        assert cert.certified is False
        assert "22a" in failing_names(cert)
        c = cert.condition("22a")
        assert (c.lhs, c.rhs) == (1.0, M_v)


def test_22b_is_tight_for_table_1(experiment):
    """Table 1 satisfies (22b) with a margin of only 0.2 %: 3.04 < 3.0464."""
    c = certify(experiment).condition("22b")
    assert c.holds and c.lhs == pytest.approx(3.04) and c.rhs == pytest.approx(4 * math.tanh(1))


def test_modelled_disturbance_beyond_the_integral_capacity_is_reported(sim):
    big = sim.with_(simulation={"force_disturbance": (0.0, 0.0, 0.46 * 1.6)})
    assert "zeta_capacity" in failing_names(certify(big))
    big = sim.with_(simulation={"torque_disturbance": (0.0, 0.0, 0.0175)})
    assert "d_Mtheta_covers_model" in failing_names(certify(big))


# ---------------------------------------------------------------------------
# trajectory envelopes
# ---------------------------------------------------------------------------
def test_paper_trajectory_envelope_closed_form(sim):
    env = make_trajectory(sim).envelope()
    assert env.K_a12 == pytest.approx(F**2, rel=1e-12)
    assert env.K_a3 == pytest.approx(F**2, rel=1e-12)
    assert env.K_j == pytest.approx(math.sqrt(2) * F**3, rel=1e-12)
    assert env.K_s == pytest.approx(math.sqrt(2) * F**4, rel=1e-12)
    assert env.K_omega == pytest.approx(1.1 * math.pi**2, rel=1e-12)


def _lissajous(sim, yaw):
    return sim.with_(
        trajectory={
            "type": "lissajous",
            "center": (0.0, 0.0, 2.0),
            "amplitude": (1.2, 0.8, 0.4),
            "angular_frequency": (0.6, 0.9, 1.3),
            "phase": (0.3, 0.0, 1.1),
            **yaw,
        }
    )


ENVELOPE_CASES = {
    "paper_tanh_turn": lambda sim: sim,
    "paper_rate": lambda sim: load_config(CONFIG_DIR / "paper_experiment.yaml"),
    "hover_constant": lambda sim: load_config(CONFIG_DIR / "hover.yaml"),
    "hover_tanh_turn": lambda sim: load_config(CONFIG_DIR / "hover.yaml").with_(
        trajectory={"yaw_profile": "tanh_turn", "yaw_turn_time": 20.0, "yaw_turn_gain": 2.0}
    ),
    "lissajous_rate": lambda sim: _lissajous(sim, {"yaw_profile": "rate", "yaw_rate": -0.4}),
    "lissajous_tanh_turn": lambda sim: _lissajous(sim, {"yaw_profile": "tanh_turn"}),
}


def _sampled_norms(traj, t):
    a12, a3, j, s, w, wd = (np.empty(t.size) for _ in range(6))
    for i, ti in enumerate(t):
        r = traj.sample(ti)
        a12[i] = math.hypot(r.acceleration[0], r.acceleration[1])
        a3[i] = abs(r.acceleration[2])
        j[i] = np.linalg.norm(r.jerk)
        s[i] = np.linalg.norm(r.snap)
        w[i] = np.linalg.norm(r.angular_velocity)
        wd[i] = np.linalg.norm(r.angular_acceleration)
    return dict(K_a12=a12, K_a3=a3, K_j=j, K_s=s, K_omega=w, K_omega_dot=wd)


@pytest.mark.parametrize("case", list(ENVELOPE_CASES))
def test_envelope_bounds_densely_sampled_trajectory(sim, case):
    cfg = ENVELOPE_CASES[case](sim)
    traj = make_trajectory(cfg)
    env = traj.envelope().as_dict()
    t = np.arange(60001) * 1e-3  # 0 … 60 s at 1 ms
    norms = _sampled_norms(traj, t)
    for key, vals in norms.items():
        assert vals.max() <= env[key] + 1e-9, (case, key, vals.max(), env[key])
    if case.startswith("paper"):
        # the paper's bounds are attained (tight)
        for key in ("K_a12", "K_a3", "K_j", "K_s"):
            assert norms[key].max() >= env[key] * (1 - 1e-6), key
    if "tanh_turn" in case:
        assert norms["K_omega"].max() >= env["K_omega"] * (1 - 1e-6)
        assert norms["K_omega_dot"].max() >= env["K_omega_dot"] * (1 - 1e-4)


# ---------------------------------------------------------------------------
# trajectory derivatives against central differences
# ---------------------------------------------------------------------------
DERIV_CASES = ["paper_tanh_turn", "paper_rate", "lissajous_rate", "lissajous_tanh_turn"]


@pytest.mark.parametrize("case", DERIV_CASES)
def test_trajectory_derivatives_match_central_differences(sim, case):
    traj = make_trajectory(ENVELOPE_CASES[case](sim))
    h = 1e-4
    times = np.concatenate((np.linspace(0.0, 60.0, 41), np.linspace(29.0, 31.0, 41)))
    pairs = (
        ("position", "velocity"),
        ("velocity", "acceleration"),
        ("acceleration", "jerk"),
        ("jerk", "snap"),
        ("angular_velocity", "angular_acceleration"),
    )
    for t in times:
        r, rp, rm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
        for base, deriv in pairs:
            fd = (getattr(rp, base) - getattr(rm, base)) / (2 * h)
            exact = getattr(r, deriv)
            assert np.linalg.norm(fd - exact) <= 1e-6 * max(np.linalg.norm(exact), 1e-2), (t, deriv)
        # ωr is the body rate of Rr: Ṙr = Rr[ωr]×
        fd_w = vee(r.rotation.T @ (rp.rotation - rm.rotation) / (2 * h))
        assert np.linalg.norm(fd_w - r.angular_velocity) <= 1e-6 * max(
            np.linalg.norm(r.angular_velocity), 1e-2
        ), t
        # Assumption 2: e3ᵀ Rr e3 ≥ 0
        assert r.rotation[2, 2] >= 0.0


def test_paper_yaw_turn_makes_one_full_turn(sim):
    traj = make_trajectory(sim)
    psi0 = traj.yaw.sample(0.0)[0]
    psi60 = traj.yaw.sample(60.0)[0]
    assert psi0 == pytest.approx(0.0, abs=1e-12)
    assert psi60 == pytest.approx(-2 * math.pi, abs=1e-12)
    assert traj.sample(30.0).angular_velocity[2] == pytest.approx(-1.1 * math.pi**2)


def test_paper_trajectory_matches_the_formula(sim):
    traj = make_trajectory(sim)
    for t in (0.0, 3.3, 17.0):
        p = traj.sample(t).position
        np.testing.assert_allclose(p, [math.cos(F * t), math.sin(F * t), 4.5 - math.cos(F * t)], atol=1e-14)


def _T(v):
    a, b, c = v
    r2 = v @ v
    skew = np.array([[0, -c, b], [c, 0, -a], [-b, a, 0]])
    return 0.25 * ((1 - r2) * np.eye(3) + 2 * np.outer(v, v) + 2 * skew)  # (4)


def test_the_printed_iota_is_not_a_bound_and_the_sound_one_is(experiment):
    """|(T(ϑ̃)ᵀσϑ(kϑϑ̃))i| over ‖ϑ̃‖ ≤ 1 + δ, sampled: past the paper's (1 + (1+δ)²) Mϑ/4
    (T mixes the axes), inside (1 + (1+δ)²) ‖Mϑ‖/4 (columns of T have norm (1+‖ϑ̃‖²)/4),
    at equal levels and per axis."""
    from quad_mrp_control.core.law.certifier import iota_bound

    rng = np.random.default_rng(7)
    c = experiment.controller
    for levels in ((0.3, 0.3, 0.3), (0.3, 0.25, 0.05)):
        per = experiment.with_(controller={"M_theta": list(levels), "M_omega": 1e-9, "M_eps": 1e-9})
        M = np.asarray(levels)
        worst = np.zeros(3)
        for _ in range(20000):
            v = rng.normal(size=3)
            v *= (1 + c.delta) * rng.random() ** (1 / 3) / np.linalg.norm(v)
            s = M * np.tanh(rng.choice([1.0, 12.0, 1e4]) * v / M)  # σϑ(kϑ ϑ̃), per axis
            worst = np.maximum(worst, np.abs(_T(v).T @ s))
        printed = np.asarray(iota_bound(per.controller)) - 2e-9
        sound = np.asarray(iota_bound(per.with_(controller={"iota": "sound"}).controller)) - 2e-9
        assert np.all(worst <= sound), (worst, sound)
        assert np.any(worst > 1.5 * printed), (worst, printed)


def test_thrust_box_is_the_largest_commanded_thrust_and_below_40(experiment):
    """The sound reading's thrust bound is the exact maximum of m‖up‖ over the box (19) ranges
    in; (40) bounds it from above by the triangle inequality and √3."""
    snd = experiment.with_(controller={"lambda_ddot": "complete", "iota": "sound"})
    cert = certify(snd)
    c, env, m, g = snd.controller, cert.envelope, snd.vehicle.mass, snd.vehicle.gravity
    box = cert.condition("thrust_box")
    assert box.lhs == cert.thrust_max < certify(experiment).thrust_max
    S = c.M_v + c.M_zeta
    rng = np.random.default_rng(3)
    w = rng.uniform(-S, S, (20000, 3))
    w[:8] = np.array(list(itertools.product([-S, S], repeat=3)))
    a = rng.uniform(-1, 1, (20000, 3))
    a[:, :2] *= env.K_a12 / np.maximum(np.linalg.norm(a[:, :2], axis=1, keepdims=True), 1.0)
    a[:, 2] *= env.K_a3
    a[:8] = (env.K_a12 / math.sqrt(2), env.K_a12 / math.sqrt(2), env.K_a3)
    up = a + w + (0.0, 0.0, g)
    assert np.max(m * np.linalg.norm(up, axis=1)) <= cert.thrust_max * (1 + 1e-12)
    assert np.max(m * np.linalg.norm(up, axis=1)) == pytest.approx(cert.thrust_max, rel=2e-3)


def test_the_allocation_takes_the_least_thrust_of_the_thrust_law(experiment):
    """With the paper's thrust the law commands at least m(g − Ka3 − Mv − Mζ); with the projected
    one 0 (inverted) or controller.thrust_min: allocation_lower names the least thrust."""
    snd = experiment.with_(controller={"lambda_ddot": "complete", "iota": "sound"})
    c, m, g = snd.controller, snd.vehicle.mass, snd.vehicle.gravity
    env = certify(snd).envelope
    assert (
        f"T >= {m * (g - env.K_a3 - c.M_v - c.M_zeta):.4g} N"
        in certify(snd).condition("allocation_lower").description
    )
    proj = snd.with_(controller={"thrust": "projected"})
    low = certify(proj).condition("allocation_lower")
    assert "T >= 0 N" in low.description and "projected" in low.description
    floor = certify(proj.with_(controller={"thrust_min": 0.5})).condition("allocation_lower")
    assert "T >= 0.5 N" in floor.description and floor.rhs > low.rhs


def test_d_mtheta_per_axis_is_checked_per_axis(experiment):
    cfg = experiment.with_(controller={"d_Mtheta": [0.017, 0.017, 0.001]})
    cert = certify(cfg)
    assert cert.condition("eps_capacity").holds
    bad = certify(cfg.with_(controller={"M_eps": [0.02, 0.02, 0.0009]}))
    c = bad.condition("eps_capacity")
    assert not c.holds and (c.lhs, c.rhs) == (0.001, 0.0009) and "psi" in c.description
