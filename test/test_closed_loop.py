"""Closed loop, paper_sim (Section 6): recovery, flips, yaw turn, bounds, rejection.

The published law (config/paper_sim.yaml) and the remedy for its attitude
integral (config/paper_sim_remedy.yaml) run once each per test session.
Thresholds are the acceptance figures of the issue, except where the
published law cannot reach them: there the test asserts what the law does
(measured, see README) and the remedy is held to the acceptance figure.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quad_mrp_control.core import certify, load_config
from quad_mrp_control.core.sim.closed_loop import simulate
from quad_mrp_control.core.sim.dynamics import Quadrotor
from quad_mrp_control.scenario import summarize_log

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CONFIG = Path(__file__).resolve().parent.parent / "config"


@pytest.fixture(scope="module", params=["paper_sim", "paper_sim_remedy"])
def run(request):
    cfg = load_config(CONFIG / f"{request.param}.yaml")
    log = simulate(cfg)
    return request.param, cfg, log, summarize_log(cfg, log)


def test_scenario_holds_under_its_reading_and_is_long_enough(run):
    _, cfg, log, s = run
    assert s["holds"] and s["reading"] == "paper" and not s["certified"]
    assert log["t"][-1] >= 45.0
    assert list(cfg.simulation.flip_times) == [10.0, 20.0]


def test_attitude_recovered_from_upside_down_within_3s(run):
    _, cfg, log, s = run
    assert s["tracking"]["attitude_recovery"]["initial_error_deg"] > 170.0
    assert (
        s["tracking"]["attitude_recovery"]["time_s"] is not None
        and s["tracking"]["attitude_recovery"]["time_s"] <= 3.0
    )


def test_both_flips_roll_through_360_degrees_and_reconverge(run):
    _, cfg, log, _ = run
    t, D = log["t"], cfg.simulation.flip_duration
    dt = 1.0 / cfg.simulation.control_rate
    for tf in cfg.simulation.flip_times:
        during = (t >= tf) & (t < tf + D)
        assert np.all(log["mode"][during] == 1), "position loop bypassed during the flip"
        rolled = float(np.sum(log["w"][during, 0]) * dt)
        assert abs(rolled - 2 * math.pi) < 0.2, f"flip at {tf} s rolled {rolled:.3f} rad"
        after = (t >= tf + D + 8.0) & (t < tf + D + 8.5)
        assert np.all(np.degrees(log["att_err_angle"][after]) < 10.0)
    last = cfg.simulation.flip_times[-1] + D
    late = (t >= last + 7.0) & (t < 29.5)
    assert np.max(np.linalg.norm(log["p_err"][late], axis=1)) < 0.1


def test_yaw_turn_at_30s_is_tracked(run):
    _, _, log, _ = run
    t, ye = log["t"], np.degrees(np.abs(log["yaw_err"]))
    assert log["rpy_r"][np.searchsorted(t, 29.0), 2] == pytest.approx(0.0, abs=0.02)
    assert np.max(ye[(t >= 29.0) & (t < 34.0)]) < 8.0
    assert np.max(ye[t >= 34.0]) < 2.0


def test_thrust_and_torques_inside_certified_bounds_at_every_step(run):
    _, cfg, log, _ = run
    cert = certify(cfg)
    assert np.all(log["thrust"] > 0.0)
    assert np.all(log["thrust"] < cert.thrust_max)
    assert np.all(np.abs(log["torque"]) <= np.asarray(cert.torque_max))
    assert np.all(log["rotors"] >= 0.0)
    assert np.all(log["rotors"] <= np.asarray(cfg.vehicle.rotor_thrust_max))
    assert np.all(np.isfinite(log["torque"])) and np.all(np.isfinite(log["thrust"]))


def test_constant_disturbances_rejected_by_the_integrals(run):
    name, cfg, log, s = run
    t = log["t"]
    last5 = t >= t[-1] - 5.0
    zeta = log["sigma_zeta"][last5].mean(axis=0)
    dp_over_m = np.asarray(cfg.simulation.force_disturbance) / cfg.vehicle.mass
    if name == "paper_sim_remedy":
        # acceptance figure: mean ‖p̃‖ over the last 5 s below 2 cm
        assert s["tracking"]["position_error_m"]["mean_last_5s"] < 0.02
        assert s["tracking"]["attitude_error_mrp"]["mean_last_5s"] < 0.02
        # σζ carries the vertical force disturbance; horizontally it also
        # compensates the small residual tilt, so only z is compared
        assert zeta[2] == pytest.approx(dp_over_m[2], abs=0.1)
    else:
        # The published law settles with an attitude offset (its ϵ̃ integrates
        # the rate error and saturates after the upside-down start), which σζ
        # must compensate at its level: measured 2.8 cm / ‖ϑ̃‖ 0.028 here.
        assert s["tracking"]["position_error_m"]["mean_last_5s"] < 0.035
        assert s["tracking"]["attitude_error_mrp"]["mean_last_5s"] < 0.035
        assert np.max(np.abs(log["sigma_eps"][last5])) > 0.9 * cfg.controller.M_eps


def test_a_scenario_flip_faster_than_the_certificate_is_refused_before_it_runs():
    hover = load_config("config/hover.yaml").with_(simulation={"flip_times": [1.0], "flip_duration": 1.0})
    with pytest.raises(ValueError, match=r"simulation.flip_times: peak rate .* exceeds the certified Λω"):
        simulate(hover, duration=2.0)


def test_a_measurement_latency_holds_the_rotors_then_answers_late_and_costs_tracking():
    """simulation.odom_latency: nothing is commanded until the first measurement arrives
    (the rotors hold their initial thrust); a larger latency tracks worse (Table 1's
    attitude loop has little phase to spare: 0.044 / 0.107 / 0.168 peak ‖ϑ̃‖ at 0 / 10 /
    20 ms from this start, and the vehicle is lost at 50 ms); a run without
    it is the default's."""
    base = load_config(Path(__file__).resolve().parent.parent / "config" / "hover.yaml").with_(
        simulation={"noise": False, "initial_rpy_deg": [30.0, -20.0, 0.0]}
    )
    runs = {lat: simulate(base.with_(simulation={"odom_latency": lat}), 6.0) for lat in (0.0, 0.01, 0.02)}
    m, g = base.vehicle.mass, base.vehicle.gravity
    late = runs[0.02]
    assert (late["mode"][:2] == 1).all() and late["mode"][2] == 0
    np.testing.assert_allclose(late["rotors"][:2], m * g / 4, rtol=1e-12)
    np.testing.assert_allclose(late["thrust"][:2], m * g, rtol=1e-12)
    err = {lat: np.abs(log["theta_err"][50:200]).max() for lat, log in runs.items()}
    assert err[0.0] < err[0.01] < err[0.02]
    assert np.array_equal(runs[0.0]["p"], simulate(base, 6.0)["p"])


HOVER = load_config(CONFIG / "hover.yaml").with_(simulation={"initial_rpy_deg": [30.0, -20.0, 0.0]})


@pytest.mark.parametrize("latency", [0.0, 0.02])
def test_a_rig_at_the_control_rate_flies_the_default_run(latency):
    """simulation.odom_rate = control_rate: a measurement on every control step's tick, as
    with odom_rate 0 (stamped with the tick's time, which rounds apart by an ulp)."""
    cfg = HOVER.with_(simulation={"odom_latency": latency})
    a, b = simulate(cfg, 3.0), simulate(cfg.with_(simulation={"odom_rate": 100.0}), 3.0)
    np.testing.assert_allclose(b["p"], a["p"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b["p_meas"], a["p_meas"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b["mode"], a["mode"])


def test_mocap_measurements_are_the_state_at_their_physics_ticks():
    """odom_rate 360 Hz, physics 1 kHz: measurement j at tick round(j 1000/360); the plant's
    step is split there. Replayed tick by tick with the logged commands, the vehicle passes
    through every logged true state and every measurement (noise off), so the split costs
    the integration nothing."""
    cfg = HOVER.with_(simulation={"noise": False, "odom_rate": 360.0, "odom_latency": 0.01})
    log = simulate(cfg, 1.0)
    quad = Quadrotor.from_config(cfg)
    at_tick = [quad.state.p.copy()]
    for k in range(len(log["t"]) - 1):
        for _ in range(10):
            quad.step(0.001, rotor_cmd=log["rotors"][k])
            at_tick.append(quad.state.p.copy())
    at_tick = np.array(at_tick)
    np.testing.assert_allclose(log["p"], at_tick[::10], rtol=0, atol=1e-12)
    ticks = np.round(np.arange(400) * 1000.0 / 360.0).astype(int)
    newest = [ticks[ticks <= 10 * k].max() for k in range(len(log["t"]))]  # taken by t_k
    np.testing.assert_allclose(log["p_meas"], at_tick[newest], rtol=0, atol=1e-12)


def test_a_rig_slower_than_the_control_holds_the_command_between_measurements():
    """odom_rate 50 Hz, control 100 Hz, latency 10 ms: measurement j (at 20j ms) arrives at
    control step 2j + 1, where the law runs on it; the even steps hold its command, as the
    controller node does between odometry messages; step 0 waits at the initial thrust."""
    cfg = HOVER.with_(simulation={"odom_rate": 50.0, "odom_latency": 0.01})
    log = simulate(cfg, 2.0)
    assert log["mode"][0] == 1 and (log["mode"][1:] == 0).all()
    np.testing.assert_array_equal(log["rotors"][2::2], log["rotors"][1:-1:2])
    assert np.all(np.any(log["rotors"][3::2] != log["rotors"][2:-1:2], axis=1))  # a new one each
    faster = simulate(cfg.with_(simulation={"odom_rate": 360.0}), 2.0)
    assert np.all(np.any(faster["rotors"][2:] != faster["rotors"][1:-1], axis=1))  # new every step


def test_with_a_mocap_rate_the_latency_need_not_be_whole_control_periods():
    """12.5 ms at 360 Hz (the config's rule still asks whole control periods: the core does
    not need them). Measurement 0 arrives at 12.5 ms: steps 0 and 1 hold the initial thrust,
    step 2 flies the newest that has arrived; more latency costs more tracking."""
    cfg = HOVER.with_(simulation={"noise": False, "odom_rate": 360.0})
    runs = {
        lat: simulate(replace(cfg, simulation=replace(cfg.simulation, odom_latency=lat)), 3.0)
        for lat in (0.0, 0.0125, 0.025)
    }
    late = runs[0.0125]
    assert (late["mode"][:2] == 1).all() and late["mode"][2] == 0
    m, g = cfg.vehicle.mass, cfg.vehicle.gravity
    np.testing.assert_allclose(late["thrust"][:2], m * g, rtol=1e-12)
    err = {lat: np.abs(log["theta_err"][50:200]).max() for lat, log in runs.items()}
    assert err[0.0] < err[0.0125] < err[0.025]
