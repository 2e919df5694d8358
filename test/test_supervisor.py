"""Supervisor.on_reference: moving windows that repeat the buffer, extend it, or carry a bad point.
Supervisor commands outside the odometry's answers (disarm, failsafe): one command per stamp."""

import re

import numpy as np
import pytest

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.controller import InputError, VehicleState
from quad_mrp_control.core.reference_buffer import ReferenceBuffer, ReferenceError, ReferencePoints
from quad_mrp_control.core.supervisor import Supervisor, SupervisorParams
from quad_mrp_control.core.trajectory import make_trajectory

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
    window.acceleration[-3] = [50.0, 0.0, 0.0]                    # far outside the envelope (Ka12)
    before = (sup.buffer.span(), len(sup.buffer))
    with pytest.raises(ReferenceError):
        sup.on_reference(window)
    assert (sup.buffer.span(), len(sup.buffer)) == before


def test_a_window_that_changes_stored_points_replaces_them(sup):
    ts = knots(2.0, 3.0)
    window = points(ts + 1e-9)                                    # a re-plan: 1 ns later, other bits
    window = ReferencePoints(ts, *[getattr(window, f) for f in FIELDS])
    assert sup.buffer.known_prefix(window) == 0
    sup.on_reference(window)
    assert sup.buffer.known_prefix(window) == ts.size             # now stored bit for bit
    assert sup.buffer.span() == (0.0, 4.0)


# -- one command per stamp ------------------------------------------------------------------
DT = 0.01          # s between odometry stamps
TIMEOUT = 0.2      # s: SupervisorParams.odom_timeout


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
            assert cmd.t == t                    # the node stamps it with the odometry's stamp
            self.sent.append(cmd)
        return cmd

    def tick(self, now):
        cmd = self.sup.on_tick(now)
        if cmd is not None:
            self.sent.append(cmd)
        return cmd

    def disarm(self, now):
        self.sup.set_enabled(False)
        return self.tick(now)                    # what the node's ~/enable calls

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
    k = 4 * DT                                    # the stamp just answered
    assert rec.disarm(now=k + 0.001) is None      # nothing now: stamp k is answered already
    assert sup.mode == "disarmed"
    assert rec.odom(k) is None                    # stamp k again (a re-send): not answered again
    zero = rec.odom(k + DT)                       # the next stamp: zero thrust
    assert zero is not None and zero.mode == "disarmed" and is_zero(zero)
    for j in range(2, 5):
        assert is_zero(rec.odom(k + j * DT))
    for now in (k + 4 * DT + 0.005, k + 4 * DT + TIMEOUT + 0.01, k + 4 * DT + 2.0):
        assert rec.tick(now) is None              # the last command is zero: nothing more
    rec.assert_one_command_per_stamp()
    assert [round(c.t * 1e9) for c in rec.sent if c.mode == "disarmed"] == \
        [round((k + j * DT) * 1e9) for j in range(1, 5)]


def test_disarm_after_the_odometry_stopped_sends_one_zero_at_a_stamp_not_answered(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    now = k + TIMEOUT + 0.05
    hover = rec.tick(now)                         # the failsafe engages: hover thrust
    assert sup.mode == "failsafe_hover" and hover.thrust > 0
    zero = rec.disarm(now)                        # the same clock value (sim time standing still)
    assert zero is not None and zero.mode == "disarmed" and is_zero(zero)
    assert round(zero.t * 1e9) == round(hover.t * 1e9) + 1      # 1 ns after the hover command
    assert rec.tick(now) is None and rec.tick(now + 0.02) is None and rec.tick(now + 1.5) is None
    rec.assert_one_command_per_stamp()


def test_disarm_whose_next_odometry_never_comes_sends_the_zero_after_odom_timeout(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    assert rec.disarm(now=k) is None              # the odometry flows: the next one answers
    assert rec.tick(k + TIMEOUT) is None          # not stale yet
    zero = rec.tick(k + TIMEOUT + 0.02)           # it did not come: the zero goes out
    assert zero is not None and is_zero(zero) and zero.t > k
    assert rec.tick(k + TIMEOUT + 0.04) is None
    rec.assert_one_command_per_stamp()


def test_failsafe_ticks_with_the_clock_standing_still_send_one_command_per_stamp(flying):
    rec, sup = flying, flying.sup
    k = 4 * DT
    now = k + TIMEOUT + 0.01
    first = rec.tick(now)
    assert first is not None and sup.mode == "failsafe_hover"
    assert rec.tick(now) is None and rec.tick(now) is None      # 20 ms timers, the clock stays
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
    s = hover.t                                   # k + 0.25
    assert rec.odom(s - 0.005, now=s + 0.01) is None      # before it: the sim would drop it as late
    assert sup.mode == "tracking"                 # the state is taken: the failsafe ended
    assert rec.odom(s, now=s + 0.02) is None      # at it: a second command at that stamp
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
    for k in range(5, 30):                       # well past odom_timeout: still answered, tracking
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
    assert out[:n - 1] == ["rejected"] * (n - 1)
    assert all(c is not None and c.mode == "tracking" for c in out[n - 1:])
    assert sup.resyncs == 1 and "re-synced" in sup.last_resync
    assert sup.rejected["odom.header.stamp"] == n - 1
    assert all(np.isfinite(c.torque).all() for c in out[n - 1:])


def test_backward_stamps_that_do_not_advance_with_the_clock_never_resync(flying):
    rec, sup = flying, flying.sup
    for j in range(20):                          # 1 s per message while the clock moves 10 ms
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


@pytest.mark.parametrize("field, value", [
    ("twist.twist.angular", [100.0, 0.0, 0.0]),
    ("twist.twist.angular", [1e300, 0.0, 0.0]),
    ("twist.twist.linear", [1e300, 0.0, 0.0]),
    ("pose.pose.position", [1e300, 0.0, 0.0]),
    ("pose.pose.position", [0.0, 0.0, 7.0]),     # 2 m from the last position within 10 ms
])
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
    cmd = rec.odom(6 * DT)                       # the next one: as if the spike never came
    ref = twin.on_odometry(6 * DT, on_track(6 * DT), 6 * DT)
    np.testing.assert_array_equal(cmd.torque, ref.torque)
    assert cmd.thrust == ref.thrust


def test_a_real_position_jump_is_taken_once_max_speed_dt_covers_it(flying):
    rec, sup = flying, flying.sup
    p = on_track(0.04).position + [1.0, 0.0, 0.0]   # 1 m: needs dt ≥ (1 - 0.5)/30 s
    with pytest.raises(InputError, match="jumps"):
        sup.on_odometry(0.05, VehicleState(p, np.zeros(3), np.eye(3), np.zeros(3)), 0.05)
    assert sup.on_odometry(0.06, VehicleState(p, np.zeros(3), np.eye(3), np.zeros(3)), 0.06) is not None


def test_the_default_angular_rate_bound_is_a_multiple_of_the_certified_lambda_omega(flying):
    sup = flying.sup
    lam = sup.certificate.lambdas["Lambda_omega"]
    assert sup.max_angular_rate == pytest.approx(4.0 * lam)
    s = on_track(0.05)
    s.angular_velocity[:] = [1.5 * lam, 0.0, 0.0]     # beyond Λω, as on an upside-down start: taken
    assert sup.on_odometry(0.05, s, 0.05) is not None


# -- a dead clock: the steady (wall) time engages the failsafe --------------------------------
def test_a_dead_node_clock_fails_safe_on_the_steady_time_one_command_per_stamp(sup):
    sup.set_params(SupervisorParams(odom_timeout=TIMEOUT, cut_timeout=1.0, wall_timeout=0.5))
    rec = Recorder(sup)
    for k in range(5):
        rec.sent.append(sup.on_odometry(k * DT, on_track(k * DT), k * DT, steady=1000.0 + k * DT))
    now, st = 4 * DT, 1000.0 + 4 * DT             # the node clock stops here; the steady one goes on
    assert sup.on_tick(now, st + 0.4) is None
    hover = sup.on_tick(now, st + 0.51)
    assert hover is not None and sup.mode == "failsafe_hover" and hover.thrust > 0
    rec.sent.append(hover)
    assert round(hover.t * 1e9) == round(4 * DT * 1e9) + 1         # 1 ns after the last answer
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
@pytest.mark.parametrize("name, value", [
    ("odom_timeout", 1e300), ("odom_timeout", 2.0), ("odom_timeout", float("nan")),
    ("cut_timeout", 1e300), ("cut_timeout", 11.0), ("envelope_tolerance", 1e300),
    ("envelope_tolerance", 1.5), ("max_stamp_lead", 1e300), ("wall_timeout", 1e300),
    ("resync_count", 1), ("resync_count", 2.5), ("max_angular_rate", 1e300), ("max_speed", 1e300),
    ("max_position", 1e300), ("position_jump_margin", 1e300), ("position_jump_margin", -1.0),
])
def test_safety_parameters_out_of_their_range_are_refused_by_name(name, value):
    with pytest.raises(InputError, match=rf"^{name} must be .* got {re.escape(repr(value))}$") as e:
        Supervisor(CFG, SupervisorParams(**{name: value}))
    assert e.value.field == name
