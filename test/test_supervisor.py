"""Every decision of the controller node, on the Supervisor with plain values and a fake clock:
reference windows, one command per stamp (disarm, failsafe), stamp checks and re-sync, finite
spikes, the dead clock, hold, tracking, failsafe hover and cut, flips, arm and disarm, reset,
re-configuration and the guard on the bounds. The node tests (test_controller_node.py) cover
the wiring, conversion and QoS."""

import re
from dataclasses import replace

import numpy as np
import pytest

from quad_mrp_control.core.config import LAWS, load_config
from quad_mrp_control.core.law.controller import InputError, VehicleState
from quad_mrp_control.core.law.laws import CONTROLLERS
from quad_mrp_control.core.law.se3 import SE3Controller
from quad_mrp_control.core.reference.reference_buffer import ReferenceBuffer, ReferenceError, ReferencePoints
from quad_mrp_control.core.reference.trajectory import make_trajectory
from quad_mrp_control.core.supervisor import Supervisor, SupervisorParams

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CFG = load_config("config/paper_sim.yaml")
TRAJ = make_trajectory(CFG)
FIELDS = ("position", "velocity", "acceleration", "rotation", "angular_velocity", "angular_acceleration")


def points(ts) -> ReferencePoints:
    rs = [TRAJ.sample(t) for t in ts]
    return ReferencePoints(np.asarray(ts, float), *[np.array([getattr(r, f) for r in rs]) for f in FIELDS])


def knots(t0, t1, h=0.02):
    return np.round(np.arange(t0, t1 + h / 2, h), 10)


@pytest.fixture
def sup():
    s = Supervisor(CFG)
    s.on_reference(points(knots(0.0, 4.0)))
    return s


def samples(buf, ts):
    return np.array([[*buf.sample(t).position, *buf.sample(t).jerk] for t in ts])


def test_a_window_that_repeats_the_buffer_changes_nothing(sup):
    before = (sup.buffer.span(), len(sup.buffer), samples(sup.buffer, np.linspace(0, 4, 77)))
    sup.on_reference(points(knots(1.0, 3.0)))
    assert (sup.buffer.span(), len(sup.buffer)) == before[:2]
    np.testing.assert_array_equal(samples(sup.buffer, np.linspace(0, 4, 77)), before[2])


def test_a_window_that_extends_the_buffer_equals_one_fresh_insert(sup):
    sup.on_reference(points(knots(3.0, 6.0)))
    fresh = ReferenceBuffer()
    fresh.insert(points(knots(0.0, 6.0)))
    assert sup.buffer.span() == fresh.span() and len(sup.buffer) == len(fresh)
    ts = np.linspace(0, 6, 301)
    np.testing.assert_allclose(samples(sup.buffer, ts), samples(fresh, ts), rtol=0, atol=1e-12)


def test_a_bad_point_after_the_repeated_part_is_rejected_and_changes_nothing(sup):
    window = points(knots(3.0, 5.0))
    window.acceleration[-3] = [50.0, 0.0, 0.0]  # far outside the envelope (Ka12)
    before = (sup.buffer.span(), len(sup.buffer))
    with pytest.raises(ReferenceError):
        sup.on_reference(window)
    assert (sup.buffer.span(), len(sup.buffer)) == before


def test_a_window_that_changes_stored_points_replaces_them(sup):
    ts = knots(2.0, 3.0)
    window = points(ts + 1e-9)  # a re-plan: 1 ns later, other bits
    window = ReferencePoints(ts, *[getattr(window, f) for f in FIELDS])
    assert sup.buffer.known_prefix(window) == 0
    sup.on_reference(window)
    assert sup.buffer.known_prefix(window) == ts.size  # now stored bit for bit
    assert sup.buffer.span() == (0.0, 4.0)


# -- one command per stamp ------------------------------------------------------------------
DT = 0.01  # s between odometry stamps
TIMEOUT = 0.2  # s: SupervisorParams.odom_timeout


def on_track(t) -> VehicleState:
    r = TRAJ.sample(t)
    return VehicleState(r.position.copy(), r.velocity.copy(), r.rotation.copy(), r.angular_velocity.copy())


class Recorder:
    """Drives a Supervisor as the node does (odometry received at its stamp, ticks, the
    call right after a disarm) and keeps every command it would publish."""

    def __init__(self, sup):
        self.sup, self.sent = sup, []

    def odom(self, t, now=None):
        cmd = self.sup.on_odometry(t, on_track(t), t if now is None else now)
        if cmd is not None:
            assert cmd.t == t  # the node stamps it with the odometry's stamp
            self.sent.append(cmd)
        return cmd

    def tick(self, now):
        cmd = self.sup.on_tick(now)
        if cmd is not None:
            self.sent.append(cmd)
        return cmd

    def disarm(self, now):
        self.sup.set_enabled(False)
        return self.tick(now)  # what the node's ~/enable calls

    def stamps_ns(self):
        return [round(c.t * 1e9) for c in self.sent]

    def assert_one_command_per_stamp(self):
        ns = self.stamps_ns()
        assert ns == sorted(set(ns)), f"stamps repeat or go back: {ns}"


def is_zero(cmd) -> bool:
    return cmd.thrust == 0.0 and not cmd.torque.any() and not np.asarray(cmd.rotor_thrusts).any()


@pytest.fixture
def flying(sup):
    sup.set_params(SupervisorParams(odom_timeout=TIMEOUT, cut_timeout=1.0))
    rec = Recorder(sup)
    for k in range(5):
        assert not is_zero(rec.odom(k * DT))
    assert sup.mode == "tracking"
    return rec


def test_disarm_with_the_odometry_flowing_answers_the_next_stamp_with_zero_and_repeats_none(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT  # the stamp just answered
    assert rec.disarm(now=k + 0.001) is None  # nothing now: stamp k is answered already
    assert sup.mode == "disarmed"
    assert rec.odom(k) is None  # stamp k again (a re-send): not answered again
    zero = rec.odom(k + DT)  # the next stamp: zero thrust
    assert zero is not None and zero.mode == "disarmed" and is_zero(zero)
    for j in range(2, 5):
        assert is_zero(rec.odom(k + j * DT))
    for now in (k + 4 * DT + 0.005, k + 4 * DT + TIMEOUT + 0.01, k + 4 * DT + 2.0):
        assert rec.tick(now) is None  # the last command is zero: nothing more
    rec.assert_one_command_per_stamp()
    assert [round(c.t * 1e9) for c in rec.sent if c.mode == "disarmed"] == [
        round((k + j * DT) * 1e9) for j in range(1, 5)
    ]


def test_disarm_after_the_odometry_stopped_sends_one_zero_at_a_stamp_not_answered(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    now = k + TIMEOUT + 0.05
    hover = rec.tick(now)  # the failsafe engages: hover thrust
    assert sup.mode == "failsafe_hover" and hover.thrust > 0
    zero = rec.disarm(now)  # the same clock value (sim time standing still)
    assert zero is not None and zero.mode == "disarmed" and is_zero(zero)
    assert round(zero.t * 1e9) == round(hover.t * 1e9) + 1  # 1 ns after the hover command
    assert rec.tick(now) is None and rec.tick(now + 0.02) is None and rec.tick(now + 1.5) is None
    rec.assert_one_command_per_stamp()


def test_disarm_whose_next_odometry_never_comes_sends_the_zero_after_odom_timeout(flying):
    rec = flying
    k = 4 * DT
    assert rec.disarm(now=k) is None  # the odometry flows: the next one answers
    assert rec.tick(k + TIMEOUT) is None  # not stale yet
    zero = rec.tick(k + TIMEOUT + 0.02)  # it did not come: the zero goes out
    assert zero is not None and is_zero(zero) and zero.t > k
    assert rec.tick(k + TIMEOUT + 0.04) is None
    rec.assert_one_command_per_stamp()


def test_failsafe_ticks_with_the_clock_standing_still_send_one_command_per_stamp(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    now = k + TIMEOUT + 0.01
    first = rec.tick(now)
    assert first is not None and sup.mode == "failsafe_hover"
    assert rec.tick(now) is None and rec.tick(now) is None  # 20 ms timers, the clock stays
    later = rec.tick(now + 0.02)
    assert later is not None and later.t > first.t
    cut = rec.tick(now + 1.5)
    assert sup.mode == "failsafe_cut" and is_zero(cut)
    assert rec.tick(now + 1.5) is None
    rec.assert_one_command_per_stamp()


def test_odometry_stamped_at_or_before_a_failsafe_command_is_taken_but_not_answered(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    hover = rec.tick(k + TIMEOUT + 0.05)
    s = hover.t  # k + 0.25
    assert rec.odom(s - 0.005, now=s + 0.01) is None  # before it: the sim would drop it as late
    assert sup.mode == "tracking"  # the state is taken: the failsafe ended
    assert rec.odom(s, now=s + 0.02) is None  # at it: a second command at that stamp
    assert sup.unanswered == 2
    nxt = rec.odom(s + DT, now=s + 0.03)
    assert nxt is not None and nxt.mode != "disarmed" and nxt.thrust > 0
    rec.assert_one_command_per_stamp()


# -- odometry stamps: a future stamp, a restarted source, ~/reset ------------------------------
def test_a_stamp_far_ahead_of_the_clock_is_rejected_and_does_not_lock_out_the_next(flying):
    rec, sup = flying, flying.sup
    with pytest.raises(InputError, match=r"header.stamp .* ahead of the node clock") as e:
        sup.on_odometry(2e9, on_track(0.05), 0.05)
    assert e.value.field == "header.stamp" and sup.rejected["odom.header.stamp"] == 1
    for k in range(5, 30):  # well past odom_timeout: still answered, tracking
        assert rec.odom(k * DT) is not None and sup.mode == "tracking"
    assert sup.rejected["odom.header.stamp"] == 1
    rec.assert_one_command_per_stamp()


def restart(rec, n, t0=-2.0, now0=0.06):
    """A restarted source: stamps from t0 again, received as the node clock goes on."""
    out = []
    for j in range(n):
        try:
            out.append(rec.odom(t0 + j * DT, now=now0 + j * DT))
        except InputError as e:
            assert e.field == "header.stamp" and "goes backwards" in str(e)
            out.append("rejected")
    return out


def test_a_restarted_source_is_resynced_after_resync_count_consistent_stamps(flying):
    rec, sup = flying, flying.sup
    n = sup.params.resync_count
    out = restart(rec, n + 3)
    assert out[: n - 1] == ["rejected"] * (n - 1)
    assert all(c is not None and c.mode == "tracking" for c in out[n - 1 :])
    assert sup.resyncs == 1 and "re-synced" in sup.last_resync
    assert sup.rejected["odom.header.stamp"] == n - 1
    assert all(np.isfinite(c.torque).all() for c in out[n - 1 :])


def test_backward_stamps_that_do_not_advance_with_the_clock_never_resync(flying):
    sup = flying.sup
    for j in range(20):  # 1 s per message while the clock moves 10 ms
        with pytest.raises(InputError, match="goes backwards"):
            sup.on_odometry(-30.0 + j * 1.0, on_track(0.0), 0.05 + j * DT)
    assert sup.resyncs == 0


def test_reset_clears_the_stamp_history(flying):
    rec, sup = flying, flying.sup
    with pytest.raises(InputError, match="goes backwards"):
        rec.odom(0.001, now=0.05)
    sup.reset()
    cmd = rec.odom(0.001, now=0.05)
    assert cmd is not None and cmd.mode == "tracking" and sup.resyncs == 0


# -- plausibility: finite spikes never reach the law ------------------------------------------
def spiked(t, field, value):
    s = on_track(t)
    if field == "twist.twist.angular":
        s.angular_velocity[:] = value
    elif field == "twist.twist.linear":
        s.velocity[:] = value
    else:
        s.position[:] = value
    return s


def law_state(sup):
    c = sup.ctrl
    return (c.zeta.copy(), c.eps.copy(), c.t_last, c.hybrid.m, c.hybrid.jumps)


@pytest.mark.parametrize(
    "field, value",
    [
        ("twist.twist.angular", [100.0, 0.0, 0.0]),
        ("twist.twist.angular", [1e300, 0.0, 0.0]),
        ("twist.twist.linear", [1e300, 0.0, 0.0]),
        ("pose.pose.position", [1e300, 0.0, 0.0]),
        ("pose.pose.position", [0.0, 0.0, 7.0]),  # 2 m from the last position within 10 ms
    ],
)
def test_a_finite_spike_is_rejected_by_field_and_leaves_the_law_untouched(flying, field, value):
    rec, sup = flying, flying.sup
    twin = Supervisor(CFG)
    twin.on_reference(points(knots(0.0, 4.0)))
    twin.set_params(sup.params)
    for k in range(5):
        twin.on_odometry(k * DT, on_track(k * DT), k * DT)
    before = law_state(sup)
    with pytest.raises(InputError) as e:
        sup.on_odometry(5 * DT, spiked(5 * DT, field, value), 5 * DT)
    assert e.value.field == field and field in str(e.value)
    assert sup.rejected[f"odom.{field}"] == 1
    for a, b in zip(law_state(sup), before):
        np.testing.assert_array_equal(a, b)
    cmd = rec.odom(6 * DT)  # the next one: as if the spike never came
    ref = twin.on_odometry(6 * DT, on_track(6 * DT), 6 * DT)
    np.testing.assert_array_equal(cmd.torque, ref.torque)
    assert cmd.thrust == ref.thrust


def test_a_real_position_jump_is_taken_once_max_speed_dt_covers_it(flying):
    sup = flying.sup
    p = on_track(0.04).position + [1.0, 0.0, 0.0]  # 1 m: needs dt ≥ (1 - 0.5)/30 s
    with pytest.raises(InputError, match="jumps"):
        sup.on_odometry(0.05, VehicleState(p, np.zeros(3), np.eye(3), np.zeros(3)), 0.05)
    assert sup.on_odometry(0.06, VehicleState(p, np.zeros(3), np.eye(3), np.zeros(3)), 0.06) is not None


def test_the_default_angular_rate_bound_is_a_multiple_of_the_certified_lambda_omega(flying):
    """4 Λω, or the rate the certified torque gives over a full turn from rest if larger
    (Table 1: (4π 0.49/2.24e-3)^½ = 52 rad/s against 4 Λω = 27.7)."""
    import math

    sup = flying.sup
    lam = sup.certificate.lambdas["Lambda_omega"]
    J, tau = sup.cfg.vehicle.inertia, sup.certificate.torque_max
    turn = max(math.sqrt(4 * math.pi * t / j) for t, j in zip(tau, J))
    assert sup.max_angular_rate == pytest.approx(max(4.0 * lam, turn))
    s = on_track(0.05)
    s.angular_velocity[:] = [1.5 * lam, 0.0, 0.0]  # beyond Λω, as on an upside-down start: taken
    assert sup.on_odometry(0.05, s, 0.05) is not None


# -- a dead clock: the steady (wall) time engages the failsafe --------------------------------
def test_a_dead_node_clock_fails_safe_on_the_steady_time_one_command_per_stamp(sup):
    sup.set_params(SupervisorParams(odom_timeout=TIMEOUT, cut_timeout=1.0, wall_timeout=0.5))
    rec = Recorder(sup)
    for k in range(5):
        rec.sent.append(sup.on_odometry(k * DT, on_track(k * DT), k * DT, steady=1000.0 + k * DT))
    now, st = 4 * DT, 1000.0 + 4 * DT  # the node clock stops here; the steady one goes on
    assert sup.on_tick(now, st + 0.4) is None
    hover = sup.on_tick(now, st + 0.51)
    assert hover is not None and sup.mode == "failsafe_hover" and hover.thrust > 0
    rec.sent.append(hover)
    assert round(hover.t * 1e9) == round(4 * DT * 1e9) + 1  # 1 ns after the last answer
    assert "wall time" in sup.failsafe_reason
    assert sup.on_tick(now, st + 0.6) is None and sup.on_tick(now, st + 1.0) is None
    cut = sup.on_tick(now, st + 1.52)
    assert cut is not None and sup.mode == "failsafe_cut" and is_zero(cut)
    rec.sent.append(cut)
    assert sup.on_tick(now, st + 3.0) is None
    rec.assert_one_command_per_stamp()
    back = sup.on_odometry(5 * DT, on_track(5 * DT), 5 * DT, steady=st + 4.0)
    assert back is not None and sup.mode == "tracking"


# -- safety parameters are bounded ------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, value",
    [
        ("odom_timeout", 1e300),
        ("odom_timeout", 2.0),
        ("odom_timeout", float("nan")),
        ("cut_timeout", 1e300),
        ("cut_timeout", 11.0),
        ("envelope_tolerance", 1e300),
        ("envelope_tolerance", 1.5),
        ("max_stamp_lead", 1e300),
        ("wall_timeout", 1e300),
        ("resync_count", 1),
        ("resync_count", 2.5),
        ("max_angular_rate", 1e300),
        ("max_speed", 1e300),
        ("max_position", 1e300),
        ("position_jump_margin", 1e300),
        ("position_jump_margin", -1.0),
    ],
)
def test_safety_parameters_out_of_their_range_are_refused_by_name(name, value):
    with pytest.raises(InputError, match=rf"^{name} must be .* got {re.escape(repr(value))}$") as e:
        Supervisor(CFG, SupervisorParams(**{name: value}))
    assert e.value.field == name


# -- every decision of the node, with plain values and a fake clock ------------------------------
HOVER = load_config("config/hover.yaml")
MG_HOVER = HOVER.vehicle.mass * HOVER.vehicle.gravity


def still(p, yaw=0.0, w=(0.0, 0.0, 0.0)) -> VehicleState:
    from quad_mrp_control.core.law.rotation import rot_z

    return VehicleState(np.asarray(p, float), np.zeros(3), rot_z(yaw), np.asarray(w, float))


def test_before_any_odometry_the_supervisor_waits_and_sends_nothing():
    sup = Supervisor(CFG)
    assert sup.mode == "waiting"
    assert sup.on_tick(10.0, steady=10.0) is None and sup.last_command is None


def test_starting_disarmed_answers_odometry_with_zero_until_armed():
    sup = Supervisor(HOVER, SupervisorParams(start_enabled=False))
    assert sup.mode == "disarmed"
    cmd = sup.on_odometry(0.0, still([0, 0, 1.0]), 0.0)
    assert sup.mode == "disarmed" and is_zero(cmd) and cmd.t == 0.0
    assert sup.set_enabled(True) == "armed"
    cmd = sup.on_odometry(0.01, still([0, 0, 1.0]), 0.01)
    assert sup.mode == "hold" and cmd.thrust == pytest.approx(MG_HOVER, rel=1e-9)


def test_hold_before_a_reference_pulls_back_to_the_first_pose_like_the_bare_law():
    from quad_mrp_control.core.law.controller import TrackingController
    from quad_mrp_control.core.supervisor import hold_reference

    sup = Supervisor(HOVER)
    p0, yaw0 = [0.3, -0.2, 1.0], 0.6
    first = sup.on_odometry(0.5, still(p0, yaw0), 0.5)
    assert sup.mode == "hold" and first.thrust == pytest.approx(MG_HOVER, rel=1e-9)
    np.testing.assert_allclose(first.torque, 0.0, atol=1e-9)
    law, held = TrackingController(HOVER), hold_reference(still(p0, yaw0))
    law.update(0.5, still(p0, yaw0), held)
    moved = still(np.add(p0, [0.2, 0.1, -0.1]), yaw0 + 0.4)  # displaced and turned
    cmd = sup.on_odometry(0.52, moved, 0.52)
    bare = law.update(0.52, moved, held)
    assert sup.mode == "hold" and cmd.thrust == bare.thrust > MG_HOVER  # below the held height
    np.testing.assert_array_equal(cmd.torque, bare.torque)


def test_a_reference_ends_the_hold_and_tracking_equals_the_bare_law_on_that_buffer(sup):
    from quad_mrp_control.core.law.controller import TrackingController

    law = TrackingController(CFG)
    for k in range(20):
        t = k * DT
        cmd = sup.on_odometry(t, on_track(t), t)
        bare = law.update(t, on_track(t), sup.buffer.sample(t))
        assert sup.mode == cmd.mode == "tracking"
        assert cmd.thrust == bare.thrust and np.array_equal(cmd.torque, bare.torque)
        np.testing.assert_array_equal(cmd.rotor_thrusts, bare.rotor_thrusts)


def test_a_closed_form_trajectory_is_sampled_exactly_instead_of_a_buffer():
    from quad_mrp_control.core.law.controller import TrackingController

    sup, law = Supervisor(CFG, trajectory=TRAJ), TrackingController(CFG)
    for k in range(10):
        t = k * DT
        cmd, bare = sup.on_odometry(t, on_track(t), t), law.update(t, on_track(t), TRAJ.sample(t))
        assert sup.mode == "tracking" and cmd.thrust == bare.thrust
        np.testing.assert_array_equal(cmd.torque, bare.torque)


def test_stale_odometry_engages_hover_then_cuts_after_cut_timeout_then_recovers(flying):
    rec, sup = flying, flying.sup  # odom_timeout 0.2 s, cut_timeout 1.0 s
    last = 4 * DT
    assert rec.tick(last + TIMEOUT) is None and sup.mode == "tracking"  # not older yet
    hover = rec.tick(last + TIMEOUT + 0.01)
    assert sup.mode == "failsafe_hover" and hover.mode == "failsafe_hover"
    assert hover.thrust == pytest.approx(CFG.vehicle.mass * CFG.vehicle.gravity, rel=1e-12)
    np.testing.assert_array_equal(hover.torque, 0.0)
    np.testing.assert_allclose(hover.rotor_thrusts, hover.thrust / 4, rtol=1e-9)
    assert hover.t == pytest.approx(last + TIMEOUT + 0.01) and "odometry is" in sup.failsafe_reason
    engaged = last + TIMEOUT + 0.01
    assert rec.tick(engaged + 1.0).mode == "failsafe_hover"  # cut_timeout not past
    cut = rec.tick(engaged + 1.01)
    assert sup.mode == "failsafe_cut" and is_zero(cut)
    rec.assert_one_command_per_stamp()
    t_back = engaged + 2.0
    zeta = sup.ctrl.zeta.copy()
    back = rec.odom(t_back)
    assert sup.mode == "tracking" and back.thrust > 0.0
    np.testing.assert_array_equal(sup.ctrl.zeta, zeta)  # no integration over the gap
    assert rec.tick(t_back + 0.01) is None  # fresh odometry: no failsafe command


def test_the_cut_failsafe_goes_to_zero_thrust_at_once(flying):
    rec, sup = flying, flying.sup
    sup.set_params(replace(sup.params, failsafe="cut"))
    cmd = rec.tick(4 * DT + TIMEOUT + 0.01)
    assert sup.mode == "failsafe_cut" and is_zero(cmd)


def test_a_flip_runs_the_attitude_loop_for_its_duration_then_tracking_resumes(flying):
    rec, sup = flying, flying.sup
    ok, msg = sup.request_flip()
    assert ok and "started" in msg
    assert sup.request_flip() == (False, "flip refused: a flip is already running or scheduled")
    D = CFG.simulation.flip_duration
    t0 = sup.flip.t0
    modes = [(k * DT, sup.mode) for k in range(5, 5 + int(round(D / DT)) + 3) if rec.odom(k * DT) is not None]
    assert all(m == "flip" for t, m in modes if t < t0 + D - 1e-9)
    assert all(m == "tracking" for t, m in modes if t >= t0 + D)
    assert sup.flips_done == 1 and sup.flip is None


def test_a_flip_scheduled_at_a_start_time_starts_at_the_first_odometry_at_or_after_it(flying):
    rec, sup = flying, flying.sup
    ok, msg = sup.request_flip(start=0.075)
    assert ok and "scheduled at t = 0.075" in msg
    assert not sup.request_flip(start=0.2)[0]  # one at a time
    modes = []
    for k in range(5, 10):
        rec.odom(k * DT)
        modes.append(sup.mode)
    assert modes == ["tracking"] * 3 + ["flip"] * 2  # from t = 0.08
    assert sup.flip.t0 == pytest.approx(0.075, abs=1e-12)


def test_a_flip_faster_than_the_certified_lambda_omega_is_refused():
    hover = HOVER.with_(simulation={"flip_duration": 1.0})  # 11.8 rad/s peak, Λω 6.7 rad/s
    sup = Supervisor(hover)
    sup.on_odometry(0.0, still([0, 0, 1.0]), 0.0)
    ok, msg = sup.request_flip()
    assert not ok and "Λω" in msg and sup.flip is None


@pytest.mark.parametrize("mode", ["waiting", "disarmed", "failsafe_hover"])
def test_a_flip_is_refused_unless_tracking_or_holding(flying, mode):
    rec, sup = flying, flying.sup
    if mode == "waiting":
        sup = Supervisor(CFG)
    elif mode == "disarmed":
        sup.set_enabled(False)
    else:
        rec.tick(4 * DT + TIMEOUT + 0.01)
    ok, msg = sup.request_flip()
    assert not ok and f"mode is '{mode}'" in msg


def test_disarm_cancels_a_flip_and_arming_again_clears_the_law(flying):
    rec, sup = flying, flying.sup
    sup.request_flip()
    rec.odom(5 * DT)
    assert sup.mode == "flip" and sup.ctrl.t_last is not None
    sup.set_enabled(False)
    assert sup.flip is None and sup.mode == "disarmed"
    assert is_zero(rec.odom(6 * DT))
    sup.set_enabled(True)
    assert sup.ctrl.t_last is None and not sup.ctrl.zeta.any() and sup.ctrl.hybrid.jumps == 0


def test_reset_clears_integrals_hybrid_state_and_retakes_the_hold():
    from quad_mrp_control.core.law.rotation import rot_x

    sup = Supervisor(HOVER)
    p0 = np.array([0.0, 0.0, 1.0])
    sup.on_odometry(0.0, still(p0), 0.0)
    for k, roll in enumerate((60.0, 130.0, 200.0, 200.0), start=1):  # through 180°: a jump
        s = VehicleState(p0 + [0.3, 0.0, -0.2], np.zeros(3), rot_x(np.radians(roll)), np.array([1.0, 0, 0]))
        sup.on_odometry(0.02 * k, s, 0.02 * k)
    c = sup.ctrl
    assert np.abs(c.zeta).max() > 0 and np.abs(c.eps).max() > 0 and c.hybrid.jumps >= 1
    sup.reset()
    assert not c.zeta.any() and not c.eps.any() and c.hybrid.jumps == 0 and c.hybrid.m == 1
    p1 = p0 + [0.5, 0.5, 0.0]
    cmd = sup.on_odometry(0.2, still(p1), 0.2)
    assert sup.mode == "hold" and cmd.thrust == pytest.approx(MG_HOVER, rel=1e-9)
    np.testing.assert_allclose(sup._hold.position, p1)


def test_reconfigure_keeps_the_law_state_and_continues_like_a_controller_never_swapped(flying):
    rec, sup = flying, flying.sup
    twin = Supervisor(CFG)
    twin.on_reference(points(knots(0.0, 4.0)))
    for k in range(5):
        twin.on_odometry(k * DT, on_track(k * DT), k * DT)
    sup.reconfigure(CFG.with_(controller={"k_p": CFG.controller.k_p}))  # same values, new objects
    a, b = rec.odom(5 * DT), twin.on_odometry(5 * DT, on_track(5 * DT), 5 * DT)
    assert a.thrust == b.thrust and np.array_equal(a.torque, b.torque)
    sup.reconfigure(CFG.with_(controller={"k_p": 2 * CFG.controller.k_p}))
    np.testing.assert_array_equal(sup.ctrl.zeta, twin.ctrl.zeta)
    assert sup.ctrl.t_last == twin.ctrl.t_last and sup.cfg.controller.k_p == 2 * CFG.controller.k_p


def test_the_guard_clips_past_the_certified_bounds_and_replaces_a_non_finite_command(flying, monkeypatch):
    rec, sup = flying, flying.sup
    cert = sup.certificate
    law = sup.ctrl.update

    def wild(scale):
        def update(t, state, ref):
            cmd = law(t, state, ref)
            act = replace(cmd.actuation, thrust=cmd.thrust * scale, torque=cmd.torque + scale)
            return replace(cmd, actuation=act)

        return update

    monkeypatch.setattr(sup.ctrl, "update", wild(1e3))
    cmd = rec.odom(5 * DT)
    assert cmd.thrust == cert.thrust_max and np.array_equal(np.abs(cmd.torque), cert.torque_max)
    assert sup.rejected["command_clipped"] == 1
    # the rotors fly the clipped wrench (allocated again, then held to their limits)
    alloc = sup.ctrl.allocation
    raw = alloc.rotors_from_wrench(cmd.thrust, cmd.torque)
    np.testing.assert_array_equal(cmd.rotor_thrusts, alloc.saturate(raw))
    assert cmd.rotor_saturated == bool(np.any(np.abs(alloc.saturate(raw) - raw) > 1e-12))
    monkeypatch.setattr(sup.ctrl, "update", wild(float("nan")))
    cmd = rec.odom(6 * DT)
    assert cmd.mode == "failsafe_hover" and np.isfinite(cmd.thrust) and not cmd.torque.any()
    assert sup.rejected["non_finite_command"] == 1


def test_a_stamp_that_is_not_finite_is_rejected_by_field(flying):
    with pytest.raises(InputError, match="header.stamp must be finite") as e:
        flying.sup.on_odometry(float("nan"), on_track(0.05), 0.05)
    assert e.value.field == "header.stamp" and flying.sup.rejected["odom.header.stamp"] == 1


def test_a_repeated_stamp_is_a_duplicate_answered_with_nothing(flying):
    sup = flying.sup
    assert sup.on_odometry(4 * DT, on_track(4 * DT), 4 * DT) is None
    assert sup.duplicates == 1 and not sup.rejected


def test_a_state_is_checked_once_and_a_bad_one_from_the_api_is_rejected_by_field(flying):
    from quad_mrp_control.core.law.controller import CheckedState, check_state

    good = check_state(on_track(0.05))
    assert isinstance(good, CheckedState) and check_state(good) is good  # not checked again
    bad = on_track(0.05)
    bad.position[1] = float("nan")
    with pytest.raises(InputError, match="state.position must be finite") as e:
        flying.sup.on_odometry(0.05, bad, 0.05)
    assert e.value.field == "state.position" and flying.sup.rejected["odom.state.position"] == 1


def test_unguarded_the_laws_commands_pass_as_they_are(flying, monkeypatch):
    """guard=False (a campaign's replay, as the batch engine): past the bounds is measured,
    not clipped; the node never builds one so."""
    sup = Supervisor(CFG, guard=False)
    sup.on_reference(points(knots(0.0, 4.0)))
    law = sup.ctrl.update

    def loud(t, state, ref):
        cmd = law(t, state, ref)
        return replace(cmd, actuation=replace(cmd.actuation, thrust=cmd.thrust * 100))

    monkeypatch.setattr(sup.ctrl, "update", loud)
    cmd = sup.on_odometry(0.0, on_track(0.0), 0.0)
    assert cmd.thrust > sup.certificate.thrust_max and not sup.rejected


def test_the_config_names_the_law_the_supervisor_runs():
    sup = Supervisor(CFG.with_(controller={"law": "se3"}))
    assert isinstance(sup.ctrl, SE3Controller)
    sup.on_reference(points(knots(0.0, 4.0)))
    cmd = sup.on_odometry(0.0, on_track(0.0), 0.0)
    assert sup.mode == "tracking" and cmd.terms.jumps == 0 and np.isfinite(cmd.thrust)
    assert set(CONTROLLERS) == set(LAWS)


def test_a_reconfigure_that_changes_the_law_starts_the_new_one_afresh():
    sup = Supervisor(CFG)
    sup.on_reference(points(knots(0.0, 4.0)))
    for k in range(3):
        sup.on_odometry(k * DT, on_track(k * DT), k * DT)
    sup.reconfigure(CFG.with_(controller={"law": "se3"}))
    assert isinstance(sup.ctrl, SE3Controller) and sup.ctrl.t_last is None
    cmd = sup.on_odometry(3 * DT, on_track(3 * DT), 3 * DT)
    assert sup.mode == "tracking" and np.isfinite(cmd.thrust)
    sup.reconfigure(CFG)
    assert not np.any(sup.ctrl.zeta) and sup.ctrl.t_last is None


# -- a change staged off the control thread, late and lost odometry ------------------------------
def test_a_staged_change_is_swapped_in_at_the_next_odometry_and_flies_as_reconfigure():
    """What the parameter thread stages (the law built there) is what the next step flies:
    the same commands as a reconfigure between the same two steps, the law's state carried."""
    a, b = Supervisor(CFG), Supervisor(CFG)
    for s in (a, b):
        s.on_reference(points(knots(0.0, 4.0)))
    for k in range(5):
        for s in (a, b):
            s.on_odometry(k * DT, on_track(k * DT), k * DT)
    new = CFG.with_(controller={"k_p": 2 * CFG.controller.k_p})
    a.stage(SupervisorParams(odom_timeout=0.3), new)
    assert a.staged and a.cfg.controller.k_p == CFG.controller.k_p  # nothing swapped yet
    b.reconfigure(new)
    b.set_params(SupervisorParams(odom_timeout=0.3))
    for k in range(5, 10):
        ca, cb = (s.on_odometry(k * DT, on_track(k * DT), k * DT) for s in (a, b))
        assert ca.thrust == cb.thrust and np.array_equal(ca.torque, cb.torque)
    assert not a.staged and a.cfg is new and a.params.odom_timeout == 0.3


def test_a_second_staged_change_replaces_the_first_and_the_tick_swaps_it_in():
    sup = Supervisor(CFG)
    sup.stage(SupervisorParams(odom_timeout=0.3))
    sup.stage(SupervisorParams(odom_timeout=0.4))
    assert sup.on_tick(0.0) is None and not sup.staged and sup.params.odom_timeout == 0.4


def test_a_bad_staged_parameter_is_refused_at_once_naming_it():
    sup = Supervisor(CFG)
    with pytest.raises(InputError, match="odom_timeout"):
        sup.stage(SupervisorParams(odom_timeout=5.0))
    assert not sup.staged


def test_odometry_taken_later_than_the_odom_timeout_is_counted_as_late():
    """A controller stalled 2 s takes odometry that old when it resumes: counted, with the
    oldest age, and said in words."""
    sup = Supervisor(CFG)
    sup.on_reference(points(knots(0.0, 4.0)))
    for k in range(10):
        sup.on_odometry(k * DT, on_track(k * DT), k * DT + 0.01)  # 10 ms of latency: in time
    assert sup.late_odometry == 0
    t = 10 * DT
    sup.on_odometry(t, on_track(t), t + 2.0)
    assert sup.late_odometry == 1 and sup.late_odometry_max == pytest.approx(2.0)
    assert "2.000 s after its stamp" in sup.last_late


def test_odometry_never_seen_is_counted_and_refused_odometry_is_not():
    sup = Supervisor(CFG, SupervisorParams(expected_odom_rate=100.0))
    sup.on_reference(points(knots(0.0, 4.0)))
    ks = [k for k in range(100) if k % 10 != 5]  # 10 never sent
    for k in ks:
        sup.on_odometry(k * DT, on_track(k * DT), k * DT)
    assert sup.gaps.total == 10
    bad = on_track(1.0)
    bad.angular_velocity[:] = [100.0, 0.0, 0.0]  # a spike: seen and refused, not lost
    with pytest.raises(InputError):
        sup.on_odometry(1.0, bad, 1.0)
    sup.on_odometry(1.01, on_track(1.01), 1.01)
    assert sup.gaps.total == 10 + 0  # the 1.00 s one was refused, none missing


def test_the_stamp_gaps_start_again_after_a_reset():
    sup = Supervisor(CFG, SupervisorParams(expected_odom_rate=100.0))
    sup.on_reference(points(knots(0.0, 4.0)))
    sup.on_odometry(0.0, on_track(0.0), 0.0)
    sup.reset()
    sup.on_odometry(2.0, on_track(2.0), 2.0)
    assert sup.gaps.total == 0
