"""The real-vehicle parameter files of config/vehicles/: each loads, its vehicle can
hover with the thrust-to-weight ratio its sources give, its actuator limits are within what its
rotors can give (Allocation.sufficiency), and every vehicle number carries a cited source.

Their controller sections are the tuner's (docs/tuning.md): certified with the readings
that are bounds; Table 1's gains are refused on every one."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.law.allocation import Allocation

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

VEHICLES = Path(__file__).resolve().parents[1] / "config" / "vehicles"

# Thrust-to-weight ratio sum(Ti,max)/(m g) each file's sources support (see the files' comments):
# AR.Drone 2.0: Paparazzi's 4 x 1.55 N over 0.40 (Paparazzi) to 0.46 kg (the paper) = 1.37-1.58;
# Crazyflie 2.1: firmware THRUST_MAX 4 x 0.12 N over 29 g = 1.69, Bitcraze's bench 58 g over 27-29 g
# = 2.0-2.15; X500: PX4 gz model 4 x 8.549 N over 2.064 kg = 1.69.
THRUST_TO_WEIGHT = {
    "ar_drone_2": (1.30, 1.60),
    "crazyflie_2_1": (1.60, 2.20),
    "x500": (1.60, 1.80),
}
FILES = sorted(THRUST_TO_WEIGHT)
# vehicle keys that are properties of the vehicle (thrust_max, torque_max: derived from the rotors)
MEASURED = ("mass", "inertia", "arm_length", "yaw_coefficients", "rotor_thrust_max", "rotor_time_constant")


def test_every_vehicle_file_is_listed():
    assert sorted(p.stem for p in VEHICLES.glob("*.yaml")) == FILES


@pytest.fixture(params=FILES)
def vehicle_file(request):
    return VEHICLES / f"{request.param}.yaml"


def test_loads(vehicle_file):
    cfg = load_config(vehicle_file)
    assert cfg.trajectory.type == "paper"
    assert cfg.simulation.initial_rpy_deg == (0.0, 0.0, 0.0)
    assert cfg.simulation.odom_latency == pytest.approx(0.01)
    assert cfg.simulation.control_rate == 100.0 and cfg.simulation.physics_rate == 1000.0
    assert cfg.vehicle.motor_model == "rotor_speed"


def test_starts_on_the_trajectory(vehicle_file):
    t = load_config(vehicle_file).trajectory
    p0 = load_config(vehicle_file).simulation.initial_position
    assert p0 == pytest.approx((t.radius, 0.0, t.z_bar - t.radius))  # pd(0) of the paper trajectory


def test_trajectory_well_inside_the_thrust_margin(vehicle_file):
    cfg = load_config(vehicle_file)
    v, t = cfg.vehicle, cfg.trajectory
    margin = sum(v.rotor_thrust_max) / v.mass - v.gravity  # m/s² left above hover
    accel = 2**0.5 * t.radius * t.frequency**2  # horizontal and vertical r f², combined
    assert accel < 0.1 * margin


def test_hovers_with_the_sourced_thrust_to_weight(vehicle_file):
    v = load_config(vehicle_file).vehicle
    weight = v.mass * v.gravity
    ratio = sum(v.rotor_thrust_max) / weight
    assert ratio > 1.0  # the rotors can hold it up
    lo, hi = THRUST_TO_WEIGHT[vehicle_file.stem]
    assert lo <= ratio <= hi
    assert weight < v.thrust_max <= sum(v.rotor_thrust_max)


def test_rotor_sufficiency_holds(vehicle_file):
    v = load_config(vehicle_file).vehicle
    relations = Allocation.of(v).sufficiency(v.thrust_max, v.torque_max)
    assert [name.split(":")[0] for name, _, _ in relations] == [
        "rotor_thrust",
        "rotor_roll",
        "rotor_pitch",
        "rotor_yaw",
    ]
    for name, lhs, rhs in relations:  # lhs <= rhs, with the certifier's tolerance
        assert lhs <= rhs * (1 + 1e-12), name
        assert lhs > 0.9 * rhs, name  # the limits are the rotors' capacity, not arbitrarily low


def test_arm_length_is_the_distance_to_the_body_axes(vehicle_file):
    v = load_config(vehicle_file).vehicle
    # an X frame: L = (center-to-rotor distance)/√2, here 3 cm (Crazyflie) to 0.25 m (X500)
    assert 0.02 < v.arm_length < 0.2
    assert 0.002 < min(v.yaw_coefficients) and max(v.yaw_coefficients) < 0.05  # real propellers


def _sources_and_vehicle_lines(path: Path):
    """The [tags] the file's header defines, and the (key, value, comment) lines of ``vehicle:``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    tags = {m.group(1) for line in lines if (m := re.match(r"#\s*\[([\w-]+)\]\s", line))}
    out, indent = [], None
    for line in lines:
        if indent is None:
            if line.strip() == "vehicle:":
                indent = len(line) - len(line.lstrip())
            continue
        if line.strip() and len(line) - len(line.lstrip()) <= indent:
            break  # the next section
        code, _, comment = line.partition("#")
        if code.strip():
            key, _, value = code.strip().partition(":")
            out.append((key, value.strip(), comment.strip()))
    return tags, out


def test_every_vehicle_number_cites_a_source(vehicle_file):
    tags, lines = _sources_and_vehicle_lines(vehicle_file)
    assert {"derived", "std"} <= tags and len(tags) >= 3
    keys = {key for key, _, _ in lines}
    assert {
        "mass",
        "inertia",
        "arm_length",
        "yaw_coefficients",
        "rotor_thrust_max",
        "thrust_max",
        "torque_max",
        "rotor_time_constant",
        "motor_model",
    } <= keys
    for key, value, comment in lines:
        if not re.search(r"\d", value):
            continue
        cited = set(re.findall(r"\[([\w-]+)\]", comment))
        assert cited, f"{vehicle_file.name}: vehicle.{key} has no [source] in its comment"
        assert cited <= tags, f"{vehicle_file.name}: vehicle.{key} cites {cited - tags}, not in the header"
        if key in MEASURED:  # a vehicle property: a public source, not only our arithmetic
            assert cited - {"derived", "std"}, f"{vehicle_file.name}: vehicle.{key} cites no external source"


# -- the tuned gains (quad_mrp_control.tune, docs/tuning.md) ------------------------------
@pytest.mark.parametrize("name", FILES)
def test_the_tuned_gains_certify_with_the_readings_that_are_bounds_and_no_drift(name):
    from quad_mrp_control.core.law.certifier import certify
    from quad_mrp_control.core.tuning import _drifting

    cfg = load_config(VEHICLES / f"{name}.yaml")
    c = cfg.controller
    assert (c.lambda_ddot, c.iota, c.attitude_integral, c.thrust) == ("complete", "sound", "mrp", "projected")
    cert = certify(cfg)
    assert cert.certified, [f.name for f in cert.failing]
    assert not _drifting(cert)
    assert cert.condition("margin_roll_phase").rhs >= 30.0


@pytest.mark.parametrize("name", FILES)
def test_table_1_does_not_certify_on_the_vehicle(name):
    """The paper's gains on the vehicle: refused (thrust (40) on the AR.Drone, the torques
    (51) on all, the margins where the lag and latency take the phase)."""
    from quad_mrp_control.core.law.certifier import certify

    cfg = load_config(VEHICLES / f"{name}.yaml")
    table1 = load_config(VEHICLES.parent / "paper_experiment.yaml").controller
    failing = {f.name for f in certify(cfg.with_(controller=vars_of(table1))).failing}
    assert "51c" in failing, failing


def vars_of(section) -> dict:
    import dataclasses

    return {f.name: getattr(section, f.name) for f in dataclasses.fields(section)}


@pytest.mark.parametrize("name", FILES)
def test_the_files_own_flight_tracks_within_its_certified_bounds(name):
    """From rest on the trajectory start, the vehicle's motor model and lag, 10 ms latency,
    noise: the tracking RMS of the last 10 s below 5 cm (the README's nominal column), the
    commands inside the certified bounds and no rotor command clipped."""
    import numpy as np

    from quad_mrp_control.core.law.certifier import certify
    from quad_mrp_control.core.sim.closed_loop import simulate

    cfg = load_config(VEHICLES / f"{name}.yaml")
    assert cfg.simulation.odom_latency == 0.01
    log = simulate(cfg)
    e = np.linalg.norm(log["p_err"], axis=1)
    assert np.isfinite(e).all()
    last = log["t"] >= cfg.simulation.duration - 10.0
    assert np.sqrt(np.mean(e[last] ** 2)) < 0.05
    cert = certify(cfg)
    assert np.all(log["thrust"] < cert.thrust_max)
    assert np.all(np.abs(log["torque"]) <= np.asarray(cert.torque_max))
    assert not np.any(log["rotor_saturated"])
