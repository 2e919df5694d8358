"""Supervisor.on_reference: moving windows that repeat the buffer, extend it, or carry a bad point.
Supervisor commands outside the odometry's answers (disarm, failsafe): one command per stamp."""

import numpy as np
import pytest

from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.controller import VehicleState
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
