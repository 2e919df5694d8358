"""The plant is not the model: factors, centre-of-mass offset, drag and wind
(core/sim/plant.py), in the scalar simulator and in the batch engine."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_mrp_control.core import load_config
from quad_mrp_control.core.batch.dynamics import BatchQuadrotor
from quad_mrp_control.core.config import Config, ConfigError
from quad_mrp_control.core.law.allocation import Allocation
from quad_mrp_control.core.sim.dynamics import Quadrotor
from quad_mrp_control.core.sim.plant import GUST_MIN_SPEED, Plant, Wind, gust_pole, plant_matrix
from quad_mrp_control.core.sim.stepper import SimStepper

ROOT = Path(__file__).resolve().parents[1]
HOVER = load_config(ROOT / "config" / "hover.yaml")
QUIET = {"noise": False, "initial_rpy_deg": (0.0, 0.0, 0.0), "initial_position": (0.0, 0.0, 0.0)}


def quiet(cfg: Config = HOVER, lag: bool = False, **plant) -> Config:
    return cfg.with_(simulation={**QUIET, "rotor_lag": lag}, plant=plant)


def test_a_config_without_a_plant_section_flies_the_model():
    p = Plant.of(HOVER)
    v = HOVER.vehicle
    assert p.mass == v.mass and p.inertia == tuple(v.inertia)
    np.testing.assert_array_equal(p.matrix, Allocation.of(v).matrix)
    assert p.rotor_time_constant == v.rotor_time_constant
    assert not p.aero and p.air() is None


@settings(max_examples=60, deadline=None)
@given(
    c=st.tuples(*[st.floats(-0.05, 0.05)] * 3),
    f=st.tuples(*[st.floats(0.5, 1.5)] * 4),
    r=st.tuples(*[st.floats(0.0, 4.0)] * 4),
)
def test_the_plant_wrench_is_the_rotors_actual_thrusts_about_the_centre_of_mass(c, f, r):
    cfg = HOVER.with_(plant={"com_offset": c, "rotor_thrust_factor": f})
    A = plant_matrix(Allocation.of(cfg.vehicle), cfg.plant)
    actual = np.asarray(f) * np.asarray(r)  # what each rotor makes
    model = Allocation.of(cfg.vehicle).matrix @ actual
    want = model.copy()
    T = actual.sum()
    want[1:] -= np.cross(c, [0.0, 0.0, T])  # Σ (r_i - c) × Ti e3
    np.testing.assert_allclose(A @ np.asarray(r), want, rtol=1e-12, atol=1e-12)


def test_arm_and_yaw_factors_scale_the_torques():
    cfg = HOVER.with_(plant={"arm_length_factor": 1.5, "yaw_coefficient_factor": (2.0, 2.0, 2.0, 2.0)})
    A, M = plant_matrix(Allocation.of(cfg.vehicle), cfg.plant), Allocation.of(cfg.vehicle).matrix
    np.testing.assert_allclose(A[0], M[0])
    np.testing.assert_allclose(A[1:3], 1.5 * M[1:3])
    np.testing.assert_allclose(A[3], 2.0 * M[3])


def test_a_heavier_plant_falls_under_the_models_hover_thrust():
    cfg = quiet(mass_factor=1.25)
    quad = Quadrotor.from_config(cfg)
    v = cfg.vehicle
    hover = np.full(4, v.mass * v.gravity / 4)  # what the model needs
    for _ in range(100):
        quad.step(0.01, rotor_cmd=hover)
    t = 1.0
    a = -v.gravity * (1 - 1 / 1.25)
    assert quad.state.v[2] == pytest.approx(a * t, rel=1e-9)
    assert quad.m == pytest.approx(1.25 * v.mass)


def test_the_plants_inertia_and_motor_lag_are_its_own():
    cfg = quiet(lag=True, inertia_factor=(1.1, 0.9, 1.33), rotor_time_constant_factor=2.0)
    quad = Quadrotor.from_config(cfg)
    np.testing.assert_allclose(quad.J, np.asarray(cfg.vehicle.inertia) * (1.1, 0.9, 1.33))
    assert quad.tau_r == pytest.approx(2.0 * cfg.vehicle.rotor_time_constant)


def terminal_speed(cfg: Config, force: float, wrench: bool) -> float:
    cfg = cfg.with_(simulation={"force_disturbance": (force, 0.0, 0.0)})
    quad = Quadrotor.from_config(cfg)
    v = cfg.vehicle
    for _ in range(3000):  # 30 s
        if wrench:
            quad.step(0.01, wrench=(v.mass * v.gravity, np.zeros(3)))
        else:
            quad.step(0.01, rotor_cmd=np.full(4, v.mass * v.gravity / 4))
    return float(quad.state.v[0])


def test_parasitic_drag_is_quadratic_in_the_airspeed():
    c, F = 0.2, 0.45
    got = terminal_speed(quiet(parasitic_drag=(c, 0.0, 0.0)), F, wrench=True)
    m = HOVER.vehicle.mass
    # m v̇ = F - c v²: v = √(F/c) tanh(t √(F c) / m), t = 30 s
    assert got == pytest.approx(math.sqrt(F / c) * math.tanh(30.0 * math.sqrt(F * c) / m), rel=1e-7)


@pytest.mark.parametrize("wrench", [False, True])
def test_rotor_drag_is_linear_in_the_airspeed_and_the_rotor_speeds(wrench):
    k, F = 0.02, 0.3
    cfg = quiet(rotor_drag=k)
    v = cfg.vehicle
    S = 4 * math.sqrt(v.mass * v.gravity / 4)  # Σ √Ti at hover (the rotors as reset for a wrench)
    # m v̇ = F - k S v: v = F/(k S) (1 - exp(-t k S / m)), t = 30 s
    want = F / (k * S) * (1 - math.exp(-30.0 * k * S / v.mass))
    assert terminal_speed(cfg, F, wrench) == pytest.approx(want, rel=1e-7)


def test_the_wind_pushes_a_vehicle_at_rest_along_it():
    c = (0.1, 0.2, 0.3)
    wind = (2.0, -1.0, 0.5)
    cfg = quiet(parasitic_drag=c, wind=wind)
    quad = Quadrotor.from_config(cfg)
    v = cfg.vehicle
    quad.step(1e-4, wrench=(v.mass * v.gravity, np.zeros(3)))
    w = np.asarray(wind)
    want = np.asarray(c) * np.linalg.norm(w) * w / v.mass  # level: body axes are world axes
    np.testing.assert_allclose(quad.state.v / 1e-4, want, rtol=1e-3)


def test_drag_acts_in_the_body_frame():
    # rolled 90°: body y is world z; a world-z airspeed meets the body-y coefficient
    cfg = quiet(parasitic_drag=(0.0, 0.4, 0.0), wind=(0.0, 0.0, 1.0))
    cfg = cfg.with_(simulation={"initial_rpy_deg": (90.0, 0.0, 0.0)})
    quad = Quadrotor.from_config(cfg)
    quad.step(1e-4, wrench=(0.0, np.zeros(3)))
    a = quad.state.v / 1e-4
    assert a[2] == pytest.approx(-cfg.vehicle.gravity + 0.4 / cfg.vehicle.mass, rel=1e-3)
    assert abs(a[0]) < 1e-9 and abs(a[1]) < 1e-9


def test_wind_and_gust_without_drag_are_refused_by_name():
    for name, value in (("wind", (1.0, 0.0, 0.0)), ("gust_intensity", (0.0, 0.3, 0.0))):
        with pytest.raises(ConfigError, match=f"plant.{name}.*parasitic_drag or plant.rotor_drag"):
            HOVER.with_(plant={name: value})


def test_the_gust_is_first_order_with_its_variance_and_correlation_time():
    sigma, L, dt = (0.5, 1.0, 0.2), 4.0, 0.01
    air = Wind((3.0, 0.0, 0.0), sigma, L, seed=11)
    g = np.array([air.advance(dt) for _ in range(200_000)]) - (3.0, 0.0, 0.0)
    a = gust_pole(L, (3.0, 0.0, 0.0), dt)
    assert a == pytest.approx(math.exp(-dt * 3.0 / L))
    np.testing.assert_allclose(g.std(axis=0), sigma, rtol=0.05)
    for i in range(3):
        rho = np.corrcoef(g[:-1, i], g[1:, i])[0, 1]
        assert rho == pytest.approx(a, abs=0.01)


def test_still_air_carries_the_gust_at_the_floor_speed():
    assert gust_pole(5.0, (0.0, 0.0, 0.0), 0.01) == pytest.approx(math.exp(-0.01 * GUST_MIN_SPEED / 5.0))


def test_the_gust_is_its_own_stream_and_repeats_by_seed():
    cfg = quiet(parasitic_drag=(0.1, 0.1, 0.1), gust_intensity=(0.4, 0.4, 0.1), gust_seed=3)
    runs = []
    for _ in range(2):
        quad = Quadrotor.from_config(cfg)
        for _ in range(50):
            quad.step(0.01, rotor_cmd=np.full(4, 1.0))
        runs.append(quad.state.p.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    other = Quadrotor.from_config(cfg.with_(plant={"gust_seed": 4}))
    for _ in range(50):
        other.step(0.01, rotor_cmd=np.full(4, 1.0))
    assert not np.array_equal(other.state.p, runs[0])


PLANTS = [
    {},
    {"mass_factor": 1.2, "inertia_factor": (1.3, 0.8, 1.1), "com_offset": (0.01, -0.02, 0.0)},
    {
        "rotor_thrust_factor": (0.9, 1.0, 1.05, 1.1),
        "parasitic_drag": (0.02, 0.03, 0.05),
        "rotor_drag": 0.01,
        "wind": (1.0, -0.5, 0.0),
        "gust_intensity": (0.5, 0.5, 0.2),
        "gust_seed": 5,
    },
]


@pytest.mark.parametrize("lag", [False, True])
@pytest.mark.parametrize("motor_model", ["thrust", "rotor_speed"])
@pytest.mark.parametrize("drag", [False, True])
def test_each_vehicle_of_a_batch_flies_its_own_plant_as_the_scalar_simulator(lag, motor_model, drag):
    base = HOVER.with_(
        vehicle={"motor_model": motor_model},
        simulation={**QUIET, "rotor_lag": lag, "initial_rpy_deg": (20.0, -10.0, 30.0)},
    )
    plants = PLANTS if drag else PLANTS[:2]
    cfgs = [base.with_(plant=p) for p in plants]
    batch = BatchQuadrotor.from_config(base, len(cfgs), plants=[Plant.of(c) for c in cfgs])
    scalars = [Quadrotor.from_config(c) for c in cfgs]
    rng = np.random.default_rng(0)
    for _ in range(40):
        cmd = rng.uniform(0.5, 2.0, (len(cfgs), 4))
        batch.step(0.01, rotor_cmd=cmd)
        for i, q in enumerate(scalars):
            q.step(0.01, rotor_cmd=cmd[i])
    s = batch.state
    for i, q in enumerate(scalars):
        for name in ("p", "v", "q", "w", "rotors"):
            np.testing.assert_array_equal(
                getattr(s, name)[i], getattr(q.state, name), err_msg=f"{name} of {i}"
            )


def test_a_batch_refuses_a_lag_on_for_some_vehicles_only():
    with pytest.raises(ValueError, match="rotor_time_constant"):
        BatchQuadrotor(0.5, (1e-3, 1e-3, 2e-3), 2, rotor_time_constant=[0.0, 0.02])


def test_exp_rk4_refuses_drag():
    cfg = quiet(parasitic_drag=(0.1, 0.1, 0.1))
    batch = BatchQuadrotor.from_config(cfg, 2, integrator="exp-rk4")
    with pytest.raises(ValueError, match="exp-rk4"):
        batch.step(0.01, rotor_cmd=np.ones(4))


def test_the_simulator_node_steps_the_plant():
    cfg = quiet(mass_factor=0.8, parasitic_drag=(0.05, 0.05, 0.05))
    stepper = SimStepper.from_config(cfg)
    assert stepper.quad.m == pytest.approx(0.8 * cfg.vehicle.mass)
    assert stepper.quad.rotor_drag == 0.0 and stepper.quad.parasitic_drag == (0.05, 0.05, 0.05)


def test_the_changes_name_only_what_differs_from_the_model():
    from quad_mrp_control.core.sim.plant import describe, plant_changes

    assert plant_changes(HOVER.plant) == {} and describe(HOVER.plant) == "the model"
    cfg = HOVER.with_(plant={"mass_factor": 1.1, "gust_seed": 3})  # no gust: its seed says nothing
    assert plant_changes(cfg.plant) == {"plant.mass_factor": 1.1}
    cfg = quiet(parasitic_drag=(0.1, 0.0, 0.0), gust_intensity=(0.2, 0.0, 0.0), gust_seed=3)
    assert (
        describe(cfg.plant) == "parasitic_drag [0.1, 0.0, 0.0], gust_intensity [0.2, 0.0, 0.0], gust_seed 3"
    )
