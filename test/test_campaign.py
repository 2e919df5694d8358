"""A campaign's runs without the engine (quad_mrp_control/core/batch/campaign.py): initial
conditions from one seed each, uniform on SO(3), the hard cases, and the record of a run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIG_DIR

from quad_mrp_control.core import load_config
from quad_mrp_control.core.batch.campaign import HARD_CASES, Thresholds, initial_condition, run_record

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CFG = load_config(CONFIG_DIR / "paper_sim.yaml")


def test_a_run_is_a_function_of_its_seed_alone():
    a, b = initial_condition(7, CFG, disturbances=True), initial_condition(7, CFG, disturbances=True)
    for f in ("attitude_error", "rate", "offset", "force_disturbance", "torque_disturbance"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    c = initial_condition(8, CFG)
    assert not np.array_equal(a.attitude_error, c.attitude_error)
    off = initial_condition(7, CFG, disturbances=False)  # the options change no other draw
    assert np.array_equal(off.rate, a.rate) and np.array_equal(off.offset, a.offset)
    assert not off.force_disturbance.any() and not off.torque_disturbance.any()


def test_attitudes_are_uniform_on_so3():
    """The angle of a uniform rotation has the CDF (θ - sin θ)/π: Kolmogorov-Smirnov."""
    angles = np.sort([initial_condition(s, CFG).angle for s in range(4000)])
    cdf = (angles - np.sin(angles)) / math.pi
    emp = np.arange(1, angles.size + 1) / angles.size
    assert np.max(np.abs(emp - cdf)) < 1.63 / math.sqrt(angles.size)  # 1 % level
    for s in range(50):
        R = initial_condition(s, CFG).attitude_error
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_rates_and_offsets_are_uniform_in_their_balls():
    ics = [initial_condition(s, CFG, max_rate=2.0, max_offset=0.5) for s in range(4000)]
    r = np.array([np.linalg.norm(ic.rate) for ic in ics]) / 2.0
    o = np.array([np.linalg.norm(ic.offset) for ic in ics]) / 0.5
    assert r.max() <= 1.0 and o.max() <= 1.0
    for u in (np.sort(r**3), np.sort(o**3)):  # uniform in the ball: (radius/R)³ is uniform
        assert np.max(np.abs(np.arange(1, u.size + 1) / u.size - u)) < 1.63 / math.sqrt(u.size)


@pytest.mark.parametrize("case", range(len(HARD_CASES)))
def test_hard_cases_start_at_their_angle_about_their_axis(case):
    axis, angle = HARD_CASES[case]
    ic = initial_condition(3, CFG, hard_case=case)
    assert ic.angle == pytest.approx(angle, abs=1e-7)  # acos near π: √eps
    assert abs(float(ic.axis @ axis)) == pytest.approx(1.0, abs=1e-6)  # ±: a half turn has both


def test_disturbances_stay_inside_the_capacities_the_certifier_assumes():
    c, m = CFG.controller, CFG.vehicle.mass
    for s in range(500):
        ic = initial_condition(s, CFG, disturbances=True)
        assert np.max(np.abs(ic.torque_disturbance)) <= c.d_Mtheta
        assert np.linalg.norm(ic.force_disturbance) <= m * c.b_Mp + 1e-15


def _series(theta0: float, turn: float, converge: bool = True):
    """An attitude error turning by ``turn`` rad (about one axis) at a constant rate over
    5 s, then resting 5 s: towards zero the short way (``turn`` = θ0), or away from it
    through 180° the long way (``turn`` = 2π - θ0); the position error decays from 1 m
    (or stays, ``converge``)."""
    t = np.linspace(0.0, 10.0, 1001)
    w = np.where(t < 5.0, turn / 5.0, 0.0)
    way = 1.0 if turn <= math.pi else -1.0
    ang = theta0 - way * np.clip(t, 0, 5.0) * turn / 5.0  # the MRP of the error:
    theta = np.zeros((t.size, 3))
    theta[:, 0] = np.tan(np.abs(np.remainder(ang + math.pi, 2 * math.pi) - math.pi) / 4.0)
    pe = np.zeros((t.size, 3))
    pe[:, 0] = np.exp(-t) if converge else 1.0
    omega = np.zeros((t.size, 3))
    omega[:, 0] = w
    return t, pe, theta, omega


def _record(t, pe, theta, omega, theta0, **kw):
    n = t.size
    return run_record(t, pe, theta, omega, np.full(n, 4.0), np.zeros((n, 3)), np.zeros(n), np.zeros(n),
                      theta0, 9.0, (0.5, 0.5, 0.7), **kw)  # fmt: skip


def test_a_recovery_the_short_way_has_unwinding_one_and_converges_when_both_errors_settle():
    theta0 = math.radians(170.0)
    rec = _record(*_series(theta0, theta0), theta0)
    assert rec["unwinding"] == pytest.approx(1.0, rel=1e-3)
    # inside both: ‖p̃‖ < 0.08 from ln(1/0.08) s, ‖ϑ̃‖ = tan(angle/4) < 0.03 near the turn's end
    t_in = max(math.log(1 / 0.08), 5.0 * (1.0 - 4.0 * math.atan(0.03) / theta0))
    assert rec["converged"] and rec["t_converge"] == pytest.approx(t_in, abs=0.011)
    assert not rec["bound_violation"] and not rec["non_finite"]


def test_a_recovery_the_long_way_shows_as_unwinding():
    theta0 = math.radians(170.0)
    rec = _record(*_series(theta0, 2 * math.pi - theta0), theta0)
    assert rec["unwinding"] == pytest.approx((2 * math.pi - theta0) / theta0, rel=3e-3)  # π between samples
    assert rec["passed_180"] and rec["peak_error_angle"] == pytest.approx(math.pi, abs=0.01)
    short = _record(*_series(theta0, theta0), theta0)
    assert not short["passed_180"] and short["peak_error_angle"] == pytest.approx(theta0, abs=1e-9)


def test_the_unwinding_follows_the_error_angle_to_arrival_not_the_rates_or_what_comes_after():
    """The angle's total variation until it is within 10°: rates that do not change it (the
    error's axis turning, Rd moving) and anything after arrival (noise, the integral's
    wobble) leave it at 1; a detour before arrival (an initial rate turning the error away
    by 20° first) adds twice its height; the true angle is used when given."""
    theta0 = math.radians(120.0)
    t, pe, theta, omega = _series(theta0, theta0)
    omega[:, 1] += 2.0  # a rate about another axis all along
    ang = 4.0 * np.arctan(np.linalg.norm(theta, axis=1))
    late = t > 6.0
    ang_noisy = ang + np.where(late, np.random.default_rng(0).normal(0.0, 0.05, t.size), 0.0)
    assert _record(t, pe, theta, omega, theta0)["unwinding"] == pytest.approx(1.0, rel=1e-9)
    assert _record(t, pe, theta, omega, theta0, error_angle=np.abs(ang_noisy))["unwinding"] == pytest.approx(
        1.0, rel=1e-9
    )
    up = theta0 + np.radians(20.0)  # away by 20° in 0.5 s, then all the way down by 5 s
    detour = np.interp(t, [0.0, 0.5, 5.0, 10.0], [theta0, up, 0.0, 0.0])
    rec = _record(t, pe, theta, omega, theta0, error_angle=detour)
    assert rec["unwinding"] == pytest.approx((theta0 + 2 * np.radians(20.0)) / theta0, rel=1e-3)


def test_a_run_that_does_not_settle_or_is_not_finite_is_not_converged():
    theta0 = 1.0
    assert not _record(*_series(theta0, theta0, converge=False), theta0)["converged"]
    t, pe, theta, omega = _series(theta0, theta0)
    pe[500, 1] = math.nan
    rec = _record(t, pe, theta, omega, theta0)
    assert rec["non_finite"] and not rec["converged"] and rec["bound_violation"]
    assert not _record(*_series(theta0, theta0), theta0, thresholds=Thresholds(position=1e-6))["converged"]


def test_a_thrust_at_or_past_the_certified_bound_is_a_violation():
    t, pe, theta, omega = _series(1.0, 1.0)
    n = t.size
    thrust = np.full(n, 4.0)
    thrust[10] = 9.0  # the bound (40) is strict
    rec = run_record(t, pe, theta, omega, thrust, np.zeros((n, 3)), np.zeros(n), np.zeros(n), 1.0, 9.0,
                     (0.5, 0.5, 0.7))  # fmt: skip
    assert rec["bound_violation"] and rec["peak_thrust"] == 9.0


def test_a_campaign_ends_with_a_code_naming_what_stopped_it():
    from quad_mrp_control.core.batch.campaign import EXIT_CLUSTER_LOST, Ending

    assert Ending().exit_code == 0 and Ending().label == "complete"
    assert Ending("interrupted", 2).exit_code == 130 and Ending("interrupted", 2).label == "SIGINT"
    assert Ending("interrupted", 15).exit_code == 143 and Ending("interrupted", 15).label == "SIGTERM"
    assert Ending("cluster_lost", why="x").exit_code == EXIT_CLUSTER_LOST == 3
    assert Ending("error", why="ValueError: x").exit_code == 1


def test_a_stopped_campaign_is_partial_unless_every_run_finished():
    from quad_mrp_control.core.batch.campaign import Ending, end_fields, end_line, ending_of

    term = Ending("interrupted", 15)
    assert ending_of(term, 2500, 10_000) == term
    assert ending_of(term, 10_000, 10_000) == Ending()  # the signal came after the last chunk
    f = end_fields(term, 2500, 10_000, 1, 4)
    assert f == {"partial": True, "ended": "SIGTERM", "ended_why": None, "runs": 2500, "runs_asked": 10_000,
                 "chunks_done": 1, "chunks": 4}  # fmt: skip
    assert end_fields(Ending(), 4, 4, 2, 2)["partial"] is False
    assert end_line(term, 2500, 10_000) == (
        "interrupted by SIGTERM: 2500 of 10000 runs finished and written (partial), exit 143"
    )
    lost = Ending("cluster_lost", why="no worker on the scheduler tcp://h:8786 for 60 s")
    assert end_line(lost, 0, 8) == (
        "the Dask cluster was lost (no worker on the scheduler tcp://h:8786 for 60 s): 0 of 8 runs "
        "finished and written (partial), exit 3"
    )
    assert end_line(Ending(), 8, 8) is None


def test_local_workers_are_capped_at_one_a_cpu_with_one_warning():
    from quad_mrp_control.core.batch.campaign import capped_workers

    assert capped_workers(2, 2) == (2, None) and capped_workers(1, 8) == (1, None)
    n, warning = capped_workers(64, 2)
    assert (
        n == 2 and warning == "--workers 64: this machine has 2 usable CPUs; starting 2 workers (one a CPU)"
    )
    assert capped_workers(3, 1) == (
        1,
        "--workers 3: this machine has 1 usable CPU; starting 1 worker (one a CPU)",
    )
