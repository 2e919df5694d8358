"""The certificate's robust_* conditions (core/law/robust.py): the vehicle's declared
uncertainty and aerodynamics, checked by name, and what they claim, flown."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core import load_config, make_trajectory
from quad_mrp_control.core.config import ConfigError
from quad_mrp_control.core.law.certifier import certify
from quad_mrp_control.core.law.margins import loop_margins, plant_margins
from quad_mrp_control.core.law.robust import LEVEL_MARGIN, airspeed_max, drag_max, mass_headroom
from quad_mrp_control.core.sim.closed_loop import simulate

ROOT = Path(__file__).resolve().parents[1]
HOVER = load_config(ROOT / "config" / "hover.yaml")
PAPER = load_config(ROOT / "config" / "paper_experiment.yaml")


def robust(cert) -> dict:
    return {c.name: c for c in cert.conditions if c.name.startswith("robust_")}


@pytest.mark.parametrize("name", ["hover", "paper_sim", "paper_experiment"])
def test_a_vehicle_that_declares_nothing_gets_no_robust_condition(name):
    assert robust(certify(load_config(ROOT / "config" / f"{name}.yaml"))) == {}


def test_the_mass_error_is_a_steady_force_the_position_integral_must_hold():
    u = 0.1
    cert = certify(HOVER.with_(vehicle={"mass_uncertainty": u}))
    r = robust(cert)
    assert set(r) == {
        "robust_zeta",
        "robust_thrust",
        "robust_heavy_phase",
        "robust_heavy_delay",
        "robust_light_phase",
        "robust_light_delay",
    }
    g = HOVER.vehicle.gravity
    assert r["robust_zeta"].lhs == pytest.approx(u * g)  # a hover: Ka = 0, no dp, no drag
    assert r["robust_zeta"].rhs == pytest.approx(LEVEL_MARGIN * HOVER.controller.M_zeta)
    m = HOVER.vehicle.mass
    assert r["robust_thrust"].lhs == pytest.approx(m * (1 + u) * g)
    assert r["robust_thrust"].rhs == pytest.approx(cert.thrust_max)


def test_drag_at_the_top_airspeed_adds_to_the_force():
    declared = {"parasitic_drag_max": (0.01, 0.02, 0.03), "rotor_drag_max": 0.004, "wind_max": 2.0}
    cfg = PAPER.with_(vehicle=declared)
    V = airspeed_max(cfg)
    tp = cfg.trajectory
    assert V == pytest.approx(math.sqrt(2) * tp.radius * tp.frequency + 2.0)
    env = certify(cfg).envelope
    T = cfg.vehicle.mass * (cfg.vehicle.gravity + math.hypot(env.K_a12, env.K_a3))
    F = 0.03 * V**2 + 0.004 * 2 * math.sqrt(T) * V
    assert drag_max(cfg.vehicle, V, T) == pytest.approx(F)
    dp = max(abs(x) for x in cfg.simulation.force_disturbance)
    assert robust(certify(cfg))["robust_zeta"].lhs == pytest.approx((dp + F) / cfg.vehicle.mass)  # u = 0


def test_a_file_whose_integral_cannot_absorb_what_it_declares_is_refused_by_name():
    cfg = load_config(ROOT / "config" / "vehicles" / "crazyflie_2_1.yaml")
    assert certify(cfg).certified
    cert = certify(cfg.with_(vehicle={"mass_uncertainty": 0.1}))
    assert not cert.certified
    assert "robust_zeta" in [c.name for c in cert.failing]
    assert "mass ±10 %" in cert.condition("robust_zeta").description


@pytest.mark.parametrize("name", ["crazyflie_2_1", "x500", "ar_drone_2"])
def test_each_vehicle_file_declares_what_it_is_certified_for(name):
    cfg = load_config(ROOT / "config" / "vehicles" / f"{name}.yaml")
    v = cfg.vehicle
    assert v.mass_uncertainty > 0 and v.inertia_uncertainty > 0 and v.rotor_drag_max > 0 and v.wind_max > 0
    assert {"robust_zeta", "robust_thrust", "robust_heavy_phase", "robust_light_delay"} <= set(
        robust(certify(cfg))
    )
    assert v.mass_uncertainty < mass_headroom(cfg)  # inside what its thrust margin allows


def test_mass_headroom_is_where_the_least_levels_stop_fitting_the_thrust():
    """At the headroom the least Mζ (robust_zeta) and Mv (22b) make thrust_box reach the
    rotors' limit; below it they fit. A vehicle with more thrust has more headroom."""
    cfg = load_config(ROOT / "config" / "vehicles" / "crazyflie_2_1.yaml")
    u = mass_headroom(cfg)
    assert 0.0 < u < 0.5
    stronger = cfg.with_(vehicle={"rotor_thrust_max": [0.15] * 4, "thrust_max": 0.6})
    assert mass_headroom(stronger) > u + 0.05
    draggier = cfg.with_(vehicle={"wind_max": 1.0})
    assert mass_headroom(draggier) < u
    weak = cfg.with_(vehicle={"rotor_thrust_max": [0.075] * 4, "thrust_max": 0.3})  # T/W 1.05
    assert mass_headroom(weak) == 0.0


def test_the_margins_of_the_corners_are_the_models_at_factor_one():
    a, b = loop_margins(HOVER), plant_margins(HOVER, 1.0, 1.0)
    for loop in a:
        assert b[loop].phase_margin_deg == pytest.approx(a[loop].phase_margin_deg, rel=1e-12)
        assert b[loop].delay_margin_s == pytest.approx(a[loop].delay_margin_s, rel=1e-12)
    heavy = plant_margins(HOVER, 1.5, 1.5)
    assert heavy["roll"].crossover_rad_s < a["roll"].crossover_rad_s  # more inertia: a slower loop
    assert heavy["vertical"].crossover_rad_s < a["vertical"].crossover_rad_s  # less thrust per unit


def test_an_inertia_range_the_loops_cannot_take_is_refused_by_its_corner():
    cert = certify(HOVER.with_(vehicle={"inertia_uncertainty": 0.45}))
    failing = {c.name for c in cert.failing}
    assert failing and failing <= {
        "robust_heavy_phase",
        "robust_heavy_delay",
        "robust_light_phase",
        "robust_light_delay",
    }


@pytest.mark.parametrize("value", [0.5, -0.1, 1.0])
def test_an_uncertainty_of_half_or_more_is_refused(value):
    with pytest.raises(ConfigError, match="vehicle.mass_uncertainty"):
        HOVER.with_(vehicle={"mass_uncertainty": value})


def _steady_height_error(M_zeta: float, mass_factor: float) -> float:
    cfg = HOVER.with_(
        controller={"M_zeta": M_zeta},
        simulation={"noise": False, "initial_rpy_deg": (0.0, 0.0, 0.0), "initial_position": (0.0, 0.0, 1.5)},
        plant={"mass_factor": mass_factor},
    )
    log = simulate(cfg, duration=15.0)
    return float(np.mean(np.abs(log["p_err"][-200:, 2])))


def test_robust_zeta_is_what_a_heavier_vehicle_needs_to_hold_its_height():
    """hover.yaml declaring ±10 %: robust_zeta holds with Mζ = 1.5 and a vehicle 10 %
    heavier holds its height; with Mζ = 0.5 it is refused, and that vehicle sinks."""
    decl = {"mass_uncertainty": 0.1}
    assert certify(HOVER.with_(vehicle=decl)).condition("robust_zeta").holds
    assert not certify(HOVER.with_(vehicle=decl, controller={"M_zeta": 0.5})).condition("robust_zeta").holds
    assert _steady_height_error(1.5, 1.1) < 0.005
    assert _steady_height_error(0.5, 1.1) > 0.1


@settings(max_examples=40, deadline=None)
@given(
    r=st.floats(0.1, 3.0),
    f=st.floats(0.05, 2.0),
    A=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
    w=st.tuples(*[st.floats(0.0, 2.0)] * 3),
)
def test_the_top_speed_bounds_every_sampled_speed(r, f, A, w):
    paper = PAPER.with_(trajectory={"type": "paper", "radius": r, "frequency": f})
    liss = PAPER.with_(trajectory={"type": "lissajous", "amplitude": A, "angular_frequency": w})
    for cfg in (paper, liss):
        traj = make_trajectory(cfg)
        speeds = [np.linalg.norm(traj.sample(t).velocity) for t in np.linspace(0.0, 60.0, 2001)]
        assert max(speeds) <= traj.top_speed() * (1 + 1e-12) + 1e-12
    traj = make_trajectory(paper)
    tight = max(np.linalg.norm(traj.sample(t).velocity) for t in np.linspace(0, 2 * math.pi / f, 4001))
    assert tight == pytest.approx(traj.top_speed(), rel=1e-4)
