"""The simulator's stepping decisions (quad_mrp_control/core/sim/stepper.py, SimStepper) on
plain values and a fake wall clock: no ROS, no DDS. sim_node carries out what it says
(test_sim_node.py checks that wiring through DDS)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIG_DIR

from quad_mrp_control.core import load_config
from quad_mrp_control.core.sim.command_loss import CommandLossParams, LevelHover
from quad_mrp_control.core.sim.dynamics import Quadrotor
from quad_mrp_control.core.sim.stepper import RESEND_INTERVAL, Answered, SimStepper, StepperParams

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

CFG = load_config(CONFIG_DIR / "hover.yaml")  # noise and rotor lag on
QUIET = CFG.with_(simulation={"noise": False, "rotor_lag": False})
DT = 0.01  # s: the default odom_rate, 100 Hz


def make(cfg=QUIET, **params) -> SimStepper:
    return SimStepper.from_config(cfg, StepperParams(**params))


def running(mode: str, cfg=QUIET, **params) -> SimStepper:
    """A stepper that waits for nothing, begun at wall 0: lockstep has stepped to k = 1 with
    the initial (hover) command, real time is at k = 0 with step 0 answered."""
    s = make(cfg, mode=mode, wait_for_command=False, **params)
    s.begin(0.0)
    return s


def ns(k: int, dt: float = DT) -> int:
    """The stamp of step k, ns."""
    return int(round(k * dt * 1e9))


def kinds(outputs) -> list:
    """The outputs as (kind, step index), in order."""
    return [(type(o).__name__, o.step.k if hasattr(o, "step") else o.k) for o in outputs]


def thrust(x: float) -> np.ndarray:
    return np.full(4, x)


# -- the start ------------------------------------------------------------------------
def test_lockstep_waits_for_the_first_command_re_sending_step_zero():
    s = make(mode="lockstep")
    first = s.begin(0.0)
    assert kinds(first) == [("SendStep", 0), ("SendClock", 0)]
    assert s.tick(RESEND_INTERVAL - 0.01) == []  # not yet due again
    again = s.tick(RESEND_INTERVAL + 0.01)
    assert kinds(again) == [("SendStep", 0), ("SendClock", 0)]
    assert again[0].step is first[0].step  # the same measurement: no new noise draw
    s.tick(100.0)  # a long wait before the start: no timeout
    assert (s.k, s.started, s.timeouts, s.missed) == (0, False, 0, 0)
    out = s.command(ns(0), thrust(1.0), 100.5)  # the first command answers step 0
    assert kinds(out) == [("Started", 0), ("Prepared", 1), ("SendStep", 1), ("SendClock", 1)]
    assert s.started and s.started_wall == 100.5 and s.missed == 0


def test_realtime_re_sends_step_zero_every_tick_until_the_first_command():
    s = make(mode="realtime")
    s.begin(0.0)
    for i in range(3):
        assert kinds(s.tick(0.01 * (i + 1))) == [("SendStep", 0), ("SendClock", 0)]
    assert kinds(s.command(ns(0), thrust(1.0), 0.035)) == [("Started", 0)]
    assert s.k == 0  # real time steps on the tick only
    assert kinds(s.tick(0.04)) == [("Prepared", 1), ("SendStep", 1)]
    assert s.missed == 0  # the first command answered step 0


def test_without_wait_for_command_lockstep_steps_at_once_with_the_hover_command():
    s = make(mode="lockstep", wait_for_command=False)
    assert kinds(s.begin(0.0)) == [
        ("SendStep", 0),
        ("SendClock", 0),
        ("Started", 0),
        ("Prepared", 1),
        ("SendStep", 1),
        ("SendClock", 1),
    ]
    quad = Quadrotor.from_config(QUIET)
    hover = quad.state.rotors.copy()
    quad.step(DT, rotor_cmd=hover)
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)


def test_behind_the_closed_gate_nothing_is_sent_even_with_a_command():
    s = make(mode="lockstep", wait_for_start=True)
    assert s.begin(0.0) == []
    assert s.tick(1.0) == [] and s.tick(2.0) == []
    assert s.command(ns(0), thrust(1.0), 2.5) == []  # held, but the gate is closed
    assert not s.started and s.k == 0
    # the gate opens: step 0 goes out, and the command that came starts the run
    assert kinds(s.open_gate(3.0)) == [
        ("SendStep", 0),
        ("SendClock", 0),
        ("Started", 0),
        ("Prepared", 1),
        ("SendStep", 1),
        ("SendClock", 1),
    ]
    assert s.open_gate(3.1) == []  # open already: nothing more


def test_the_open_gate_sends_step_zero_and_waits_for_the_first_command():
    s = make(mode="realtime", wait_for_start=True)
    assert s.begin(0.0) == [] and s.tick(0.01) == []
    assert kinds(s.open_gate(0.5)) == [("SendStep", 0), ("SendClock", 0)]
    assert not s.started
    assert kinds(s.tick(0.51)) == [("SendStep", 0), ("SendClock", 0)]
    assert kinds(s.command(ns(0), thrust(1.0), 0.52)) == [("Started", 0)]


# -- lockstep -----------------------------------------------------------------------------
def test_lockstep_advances_on_the_command_stamped_with_the_current_step():
    s = running("lockstep")
    out = s.command(ns(1), thrust(1.0), 0.002)
    assert kinds(out) == [("Answered", 1), ("Prepared", 2), ("SendStep", 2), ("SendClock", 2)]
    assert out[0].latency == pytest.approx(0.002)  # step 1 went out at wall 0
    assert (s.k, s.answered, s.missed, s.late) == (2, False, 0, 0)


def test_lockstep_ignores_a_stale_stamp_and_counts_it_late():
    s = running("lockstep")
    s.command(ns(1), thrust(1.0), 0.01)
    s.command(ns(2), thrust(1.1), 0.02)  # now at step 3
    held = s.held
    assert s.command(ns(1), thrust(0.5), 0.03) == []  # the answer to step 1, again
    assert (s.k, s.late, s.answered) == (3, 1, False)
    assert s.held is held and s.applied_ns == ns(2)  # older than the held one: not taken


def test_a_command_stamped_ahead_of_the_current_step_is_held_but_answers_nothing():
    s = running("lockstep")
    assert s.command(ns(5), thrust(2.0), 0.01) == []
    assert (s.k, s.answered, s.late) == (1, False, 0)
    np.testing.assert_array_equal(s.held, thrust(2.0))
    # the answer to step 1 still advances, but the newer command stays in force
    assert kinds(s.command(ns(1), thrust(1.0), 0.02))[:2] == [("Answered", 1), ("Prepared", 2)]
    np.testing.assert_array_equal(s.held, thrust(2.0))
    quad = Quadrotor.from_config(QUIET)
    quad.step(DT, rotor_cmd=quad.state.rotors.copy())
    quad.step(DT, rotor_cmd=thrust(2.0))
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)


def test_lockstep_timeout_steps_on_with_the_held_command_counted_once_per_step():
    s = running("lockstep", lockstep_timeout=0.5)  # step 1 went out at wall 0
    assert s.tick(0.5) == []  # not past the timeout yet
    out = s.tick(0.51)
    assert kinds(out) == [("TimedOut", 1), ("Prepared", 2), ("SendStep", 2), ("SendClock", 2)]
    assert (s.k, s.timeouts, s.missed) == (2, 1, 1)
    assert s.tick(0.6) == [] and s.tick(1.0) == []  # step 2 waits afresh from 0.51
    assert s.timeouts == 1
    assert kinds(s.tick(1.02))[0] == ("TimedOut", 2)
    assert (s.k, s.timeouts, s.missed) == (3, 2, 2)


def test_the_late_answer_to_a_timed_out_step_is_late_but_newer_than_the_held_command():
    s = running("lockstep", lockstep_timeout=0.5)
    s.tick(0.6)  # step 1 timed out: now at step 2
    assert s.command(ns(1), thrust(1.3), 0.7) == []
    assert s.late == 1 and s.k == 2
    np.testing.assert_array_equal(s.held, thrust(1.3))  # in stamp order, it is the newest


@pytest.mark.parametrize("timeout", [0.0, math.inf])
def test_lockstep_timeout_zero_or_inf_waits_forever(timeout):
    s = running("lockstep", lockstep_timeout=timeout)
    for wall in (1.0, 1e3, 1e9):
        assert s.tick(wall) == []
    assert (s.k, s.timeouts, s.missed) == (1, 0, 0)
    assert kinds(s.command(ns(1), thrust(1.0), 2e9))[0] == ("Answered", 1)
    assert s.k == 2


def test_latency_and_timeout_count_from_when_the_node_sent_the_step():
    s = running("lockstep", lockstep_timeout=0.5)
    s.sent(s.step, 0.3)  # the node published step 1 at 0.3
    assert s.tick(0.7) == []  # 0.4 s after it: no timeout
    out = s.command(ns(1), thrust(1.0), 0.75)
    assert out[0] == Answered(1, pytest.approx(0.45))
    stale = s.step
    s.command(ns(2), thrust(1.0), 0.8)
    s.sent(stale, 5.0)  # not the current step: ignored
    assert s.sent_wall == 0.8


def _lockstep_steps(s, resends: int, latency: float, n: int, answer) -> list:
    """Start ``s`` after ``resends`` re-sends of step 0, then answer ``n`` steps, each
    ``latency`` wall s after it went out, with ``answer(step) = (stamp_ns, command)``;
    the steps in order."""
    s.begin(0.0)
    wall = 0.0
    for _ in range(resends):
        wall += RESEND_INTERVAL + 0.001
        s.tick(wall)
    steps = [s.step]
    for _ in range(n):
        wall += latency
        stamp, cmd = answer(s.step)
        s.command(stamp, cmd, wall)
        steps.append(s.step)
    return steps


def test_lockstep_run_equals_the_core_integration_whatever_the_wall_timing():
    """Noise and rotor lag on: one measurement per step, whatever the re-sends of step 0 and
    the latencies, so two runs differing only in wall timing are identical, and both are the
    core's Quadrotor stepped with the same commands."""

    def policy(step):
        return thrust(1.2 + 0.1 * (1.0 - step.measured[0][2]))

    def run(resends: int, latency: float):
        s = make(CFG, mode="lockstep")
        steps = _lockstep_steps(s, resends, latency, 40, lambda st: (st.stamp_ns, policy(st)))
        assert s.timeouts == 0 and s.missed == 0
        return steps

    a, b = run(0, 0.001), run(7, 0.2)
    quad = Quadrotor.from_config(CFG)
    for sa, sb in zip(a, b):
        assert sa.k == sb.k and sa.stamp_ns == ns(sa.k)
        p, v, R, w = quad.measure()
        for got, other, want in zip(sa.measured, sb.measured, (p, v, R, w)):
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(other, want)
        np.testing.assert_array_equal(sa.truth[0], quad.state.p)
        np.testing.assert_array_equal(sb.truth[3], quad.state.w)
        quad.step(DT, rotor_cmd=policy(sa))


# -- real time ----------------------------------------------------------------------------
def test_realtime_holds_the_last_command_over_unanswered_ticks():
    s = running("realtime")
    s.command(ns(0), thrust(1.4), 0.001)  # step 0 answered in time
    for i in range(1, 4):
        s.tick(0.01 * i)
    assert (s.k, s.missed) == (3, 2)  # steps 1 and 2 had no answer
    quad = Quadrotor.from_config(QUIET)
    for _ in range(3):
        quad.step(DT, rotor_cmd=thrust(1.4))  # zero-order hold
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)


def test_realtime_answer_integrates_at_once_and_the_tick_only_sends():
    s = running("realtime")
    s.tick(0.01)  # step 1
    assert kinds(s.command(ns(1), thrust(1.0), 0.012)) == [("Answered", 1), ("SendClock", 1), ("Prepared", 2)]
    assert s.k == 1  # integrated, not sent: the tick sends
    assert kinds(s.tick(0.02)) == [("SendStep", 2)]
    assert s.missed == 0


def test_realtime_a_second_answer_to_the_same_step_integrates_nothing_more():
    s = running("realtime")
    s.tick(0.01)
    s.command(ns(1), thrust(1.0), 0.011)
    assert s.command(ns(1), thrust(1.5), 0.012) == []
    assert (s.k, s.late) == (1, 0)
    np.testing.assert_array_equal(s.held, thrust(1.5))  # held (same stamp) for the next tick


def test_a_late_command_does_not_replace_the_newer_held_one():
    """Commands act in stamp order: one answering an older step, arriving after the answer
    to a newer one, is counted late and leaves the newer command in force."""
    s = running("realtime")
    for i in range(1, 4):
        s.tick(0.01 * i)  # now at step 3
    s.command(ns(3), thrust(1.5), 0.031)
    assert s.answered and s.held.tolist() == [1.5] * 4
    assert s.command(ns(2), thrust(0.5), 0.032) == []  # the late answer to step 2
    assert s.held.tolist() == [1.5] * 4 and s.late == 1 and s.applied_ns == ns(3)


# -- /clock -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "odom_rate, clock_rate, every",
    [(200.0, 50.0, 4), (100.0, 100.0, 1), (100.0, 500.0, 1), (500.0, 100.0, 5)],
)
def test_lockstep_clock_goes_out_on_every_odom_rate_over_clock_rate_th_step(odom_rate, clock_rate, every):
    s = make(mode="lockstep", odom_rate=odom_rate, clock_rate=clock_rate, wait_for_command=False)
    out = s.begin(0.0)
    for _ in range(20):
        out += s.command(s.step.stamp_ns, thrust(1.0), 0.0)
    sent = kinds(out)
    clocks = [k for kind, k in sent if kind == "SendClock"]
    assert clocks == list(range(0, s.k + 1, every))
    for k in clocks:  # each right after its step
        assert sent[sent.index(("SendClock", k)) - 1] == ("SendStep", k)


@pytest.mark.parametrize("answer", [True, False])
def test_realtime_clock_goes_out_once_per_clock_step_after_its_answer_or_at_the_next_tick(answer):
    s = make(mode="realtime", odom_rate=200.0, clock_rate=50.0, wait_for_command=False)
    events = list(s.begin(0.0))
    wall = 0.0
    for _ in range(40):
        wall += 0.005
        if answer:
            events += s.command(s.step.stamp_ns, thrust(1.0), wall - 0.002)
        events += s.tick(wall)
    sent = kinds(events)
    clocks = [k for kind, k in sent if kind == "SendClock"]
    assert clocks == list(range(0, 40, 4))  # every 4th step, in order, none twice
    for k in clocks[1:]:
        i = sent.index(("SendClock", k))
        assert ("SendStep", k) in sent[:i]  # never ahead of its odometry
        # with the answer (before the next step is integrated), or at the next tick
        assert sent[i - 1] == (("Answered", k) if answer else ("SendStep", k))
        assert sent[i + 1] == ("Prepared", k + 1)


# -- stop, reset ------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_stop_ends_the_run_no_step_and_no_output_after_it(mode):
    s = running(mode)
    for i in range(5):
        s.command(s.step.stamp_ns, thrust(1.0), 0.01 * i + 0.001)
        s.tick(0.01 * (i + 1))
    s.stop()
    k, p = s.k, s.quad.state.p
    counts = (s.missed, s.timeouts, s.late)
    for wall in (1.0, 10.0, 100.0):
        assert s.tick(wall) == []  # no step, no timeout, no clock
    assert kinds(s.command(s.step.stamp_ns, thrust(1.0), 100.1)) == [("Answered", k)]
    assert s.open_gate(101.0) == [] and not s.gate_open  # final
    assert s.k == k and s.quad.state.p is p  # nothing integrated
    assert (s.missed, s.timeouts, s.late) == counts


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_end_time_stops_the_run_at_its_step_whatever_the_wall_timing(mode):
    """The run's duration is a step, not a wall time: a slow answer, a late tick, or a
    clock cadence that skips the last step change nothing (the launcher used to stop it
    by a service call, a few steps late under load)."""
    s = running(mode, end_time=0.05, clock_rate=30.0)  # a clock on every 3rd step
    outs, wall = [], 0.0
    for _ in range(20):
        wall += 0.37  # a loaded machine: every answer and tick late
        outs += s.command(s.step.stamp_ns, thrust(1.0), wall)
        outs += s.tick(wall)
    assert s.halted and s.k == 5 and s.t == pytest.approx(0.05)
    sent = [o.step.k for o in outs if type(o).__name__ == "SendStep"]
    assert sent[-1] == 5 and ("Ended", 5) in kinds(outs)
    clocks = [o.step.k for o in outs if type(o).__name__ == "SendClock"]
    assert clocks[-1] == 5  # the last step's /clock goes out although 5 is no multiple of 3
    assert s.tick(wall + 10.0) == [] and s.timeouts == 0


def test_a_command_stamped_far_ahead_is_refused_and_does_not_pin_the_held_one():
    """Injected fault: a command stamped 1e6 s ahead, once. Held, its stamp made every
    later answer look older, so the run flew on that command to the end."""
    s = running("lockstep")
    assert s.command(ns(1) + int(1e15), thrust(9.9), 0.01) == [] and s.future == 1
    assert kinds(s.command(ns(1), thrust(1.0), 0.02))[0] == ("Answered", 1)
    assert np.array_equal(s.held, thrust(1.0)) and s.k == 2
    ahead = ns(2) + int(0.5e9)  # within MAX_COMMAND_LEAD: held, answers nothing
    assert s.command(ahead, thrust(2.0), 0.03) == [] and np.array_equal(s.held, thrust(2.0))
    assert s.future == 1


def test_reset_restores_the_initial_state_and_the_clock_goes_on():
    s = running("lockstep", cfg=CFG)
    for _ in range(30):
        s.command(s.step.stamp_ns, np.zeros(4), 0.0)  # free fall
    z_fallen = s.quad.state.p[2]
    s.reset()
    fresh = Quadrotor.from_config(CFG)
    for got, want in zip(
        (s.quad.state.p, s.quad.state.v, s.quad.state.q, s.quad.state.w),
        (fresh.state.p, fresh.state.v, fresh.state.q, fresh.state.w),
    ):
        np.testing.assert_array_equal(got, want)
    assert s.quad.state.p[2] > z_fallen + 0.03
    assert s.k == 31 and s.t == pytest.approx(0.31)  # the clock goes on
    # the next step integrates from the initial state, and its noise restarts with the seed
    s.command(s.step.stamp_ns, thrust(1.0), 0.0)
    fresh.step(DT, rotor_cmd=thrust(1.0))
    np.testing.assert_array_equal(s.step.truth[0], fresh.state.p)
    np.testing.assert_array_equal(s.step.measured[0], fresh.measure()[0])
    assert s.step.k == 32


def test_reset_drops_the_step_prepared_from_the_old_state():
    s = running("realtime")
    for i in range(1, 11):
        s.command(s.step.stamp_ns, np.zeros(4), 0.01 * i - 0.005)
        s.tick(0.01 * i)
    s.command(s.step.stamp_ns, np.zeros(4), 0.105)  # step 11 prepared from the fall
    old = s.next
    s.reset()
    np.testing.assert_array_equal(s.held, Quadrotor.from_config(QUIET).state.rotors)
    out = s.tick(0.11)
    assert kinds(out) == [("Prepared", 11), ("SendStep", 11)] and out[1].step is not old
    fresh = Quadrotor.from_config(QUIET)
    fresh.step(DT, rotor_cmd=fresh.state.rotors.copy())  # the held command is hover again
    np.testing.assert_array_equal(s.step.truth[0], fresh.state.p)


# -- the wrench input, the parameters ---------------------------------------------------
def test_wrench_input_integrates_the_ideal_wrench_from_hover():
    cfg = QUIET.with_(simulation={"initial_rpy_deg": [0.0, 0.0, 0.0]})
    s = running("lockstep", cfg=cfg, command_input="wrench")  # step 0 → 1 with (m g, 0): at rest
    np.testing.assert_allclose(s.step.truth[1], 0.0, atol=1e-12)
    tau = np.array([0.004, 0.0, 0.0])
    for _ in range(10):
        s.command(s.step.stamp_ns, (0.0, tau), 0.0)
    J = cfg.vehicle.inertia
    # one axis, from rest: ω̇ = τ/J exactly (no gyroscopic term), over the 10 answered steps
    np.testing.assert_allclose(s.step.truth[3], [tau[0] / J[0] * 10 * DT, 0.0, 0.0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "key, value",
    [
        ("mode", "fast"),
        ("command_input", "thrust"),
        ("odom_rate", 0.0),
        ("clock_rate", -1.0),
        ("lockstep_timeout", -0.1),
        ("lockstep_timeout", math.nan),
        ("end_time", -1.0),
        ("end_time", math.inf),
    ],
)
def test_bad_parameters_raise_naming_the_key(key, value):
    with pytest.raises(ValueError, match=key):
        StepperParams(**{key: value})


def test_the_stepper_imports_no_ros():
    code = (
        "import sys, quad_mrp_control.core.sim.stepper; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# -- measurement latency (simulation.odom_latency) ------------------------------------------
LAG = 0.02  # s: two steps at 100 Hz


def odom_k(step):
    """The step whose measurement the step's odometry carries (None: no odometry)."""
    return None if step.odom is None else step.odom.k


def test_with_a_latency_step_k_carries_the_measurement_of_step_k_minus_n_stamped_when_taken():
    s = make(mode="lockstep", odom_latency=LAG)
    out = s.begin(0.0)
    # steps 0 and 1 carry no odometry: nothing to wait for, on at once; step 2 waits
    assert kinds(out) == [("SendStep", 0), ("SendClock", 0), ("Prepared", 1), ("SendStep", 1),
                          ("SendClock", 1), ("Prepared", 2), ("SendStep", 2), ("SendClock", 2)]  # fmt: skip
    sent = [o.step for o in out if type(o).__name__ == "SendStep"]
    assert [odom_k(st) for st in sent] == [None, None, 0]
    assert (s.k, s.started, s.missed, s.lag) == (2, False, 0, 2)
    odom = s.step.odom
    assert odom is sent[0].taken and odom.stamp_ns == ns(0) and odom.t == 0.0  # stamped when taken
    for got, want in zip(odom.measured, sent[0].measured):
        np.testing.assert_array_equal(got, want)
    assert s.step.stamp_ns - odom.stamp_ns == ns(2)  # the latency behind the step (and its clock)
    again = s.tick(RESEND_INTERVAL + 0.01)  # step 2 re-sent until the first command
    assert kinds(again) == [("SendStep", 2), ("SendClock", 2)] and again[0].step is s.step


def test_with_a_latency_the_first_command_answers_the_first_step_with_odometry():
    s = make(mode="lockstep", odom_latency=LAG)
    s.begin(0.0)
    out = s.command(ns(0), thrust(1.1), 0.05)
    assert kinds(out) == [("Started", 2), ("Prepared", 3), ("SendStep", 3), ("SendClock", 3)]
    assert odom_k(out[2].step) == 1 and s.step.awaits == ns(1)
    # the vehicle: steps 0 → 2 on the initial rotor thrusts, 2 → 3 on the answer
    quad = Quadrotor.from_config(QUIET)
    hover = quad.state.rotors.copy()
    quad.step(DT, rotor_cmd=hover)
    quad.step(DT, rotor_cmd=hover)
    quad.step(DT, rotor_cmd=thrust(1.1))
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)


def test_with_a_latency_lockstep_waits_for_the_command_stamped_with_the_odometry_of_the_step():
    s = running("lockstep", odom_latency=LAG)  # started at step 0, on to step 2 at once
    assert (s.k, s.started, s.missed, s.step.awaits) == (2, True, 0, ns(0))
    assert s.command(ns(2), thrust(1.0), 0.01) == []  # the step's own stamp: ahead, answers nothing
    assert s.k == 2 and not s.answered
    out = s.command(ns(0), thrust(1.2), 0.02)
    assert kinds(out) == [("Answered", 2), ("Prepared", 3), ("SendStep", 3), ("SendClock", 3)]
    assert out[0].latency == pytest.approx(0.02)
    assert s.command(ns(0), thrust(0.5), 0.03) == [] and s.late == 1  # stale: step 3 awaits ns(1)
    assert kinds(s.command(ns(1), thrust(1.2), 0.04))[0] == ("Answered", 3)
    assert (s.k, s.missed, s.timeouts) == (4, 0, 0)


def test_with_a_latency_the_lockstep_timeout_counts_the_steps_with_odometry_only():
    s = running("lockstep", odom_latency=LAG, lockstep_timeout=0.5)
    assert s.k == 2 and s.tick(0.4) == []
    assert kinds(s.tick(0.6))[0] == ("TimedOut", 2)
    assert (s.k, s.timeouts, s.missed) == (3, 1, 1)


def test_with_a_latency_the_lockstep_run_equals_the_core_integration():
    """Noise and rotor lag on: the command flown from step k to k+1 is the answer to the
    measurement of step k - 2; the first two steps fly the initial thrusts. Two runs with
    different wall timing are the same, and both are the core's Quadrotor so stepped."""

    def policy(measured):
        return thrust(1.2 + 0.1 * (1.0 - measured[0][2]))

    def run(resends: int, latency: float):
        s = make(CFG, mode="lockstep", odom_latency=LAG)
        answer = lambda st: (st.odom.stamp_ns, policy(st.odom.measured))  # noqa: E731
        steps = _lockstep_steps(s, resends, latency, 30, answer)
        assert s.timeouts == 0 and s.missed == 0 and s.late == 0
        return steps

    a, b = run(0, 0.001), run(5, 0.2)
    quad = Quadrotor.from_config(CFG)
    measured, rotors = [], quad.state.rotors.copy()
    for k in range(a[-1].k + 1):
        measured.append(quad.measure())
        if k >= 2:
            sa, sb = a[k - 2], b[k - 2]
            assert sa.k == sb.k == k and sa.odom.k == k - 2 and sa.odom.stamp_ns == ns(k - 2)
            for got, other, want in zip(sa.odom.measured, sb.odom.measured, measured[k - 2]):
                np.testing.assert_array_equal(got, want)
                np.testing.assert_array_equal(other, want)
            np.testing.assert_array_equal(sa.truth[0], quad.state.p)
            np.testing.assert_array_equal(sb.truth[3], quad.state.w)
        cmd = policy(measured[k - 2]) if k >= 2 else rotors
        quad.step(DT, rotor_cmd=cmd)


def test_with_a_latency_real_time_ticks_over_the_steps_without_odometry_then_waits():
    s = make(mode="realtime", odom_latency=LAG)
    assert kinds(s.begin(0.0)) == [("SendStep", 0), ("SendClock", 0)]
    assert kinds(s.tick(0.01)) == [("Prepared", 1), ("SendStep", 1), ("SendClock", 1)]
    assert kinds(s.tick(0.02)) == [("Prepared", 2), ("SendStep", 2), ("SendClock", 2)]
    assert kinds(s.tick(0.03)) == [("SendStep", 2), ("SendClock", 2)]  # step 2 until the first command
    assert kinds(s.command(ns(0), thrust(1.0), 0.035)) == [("Started", 2)]
    assert kinds(s.tick(0.04)) == [("Prepared", 3), ("SendStep", 3)]  # its clock waits for the answer
    out = s.command(ns(1), thrust(1.0), 0.045)
    assert kinds(out) == [("Answered", 3), ("SendClock", 3), ("Prepared", 4)]
    s.tick(0.05)
    s.tick(0.06)  # step 4 unanswered
    assert (s.k, s.missed) == (5, 1)


def test_with_a_latency_real_time_without_wait_for_command_starts_at_step_zero():
    s = running("realtime", odom_latency=LAG)
    assert s.started and s.k == 0
    out = s.tick(0.01) + s.tick(0.02)
    assert kinds(out) == [("Prepared", 1), ("SendStep", 1), ("SendClock", 1),
                          ("Prepared", 2), ("SendStep", 2)]  # fmt: skip
    s.tick(0.03)  # step 2 had odometry and no answer: missed; 0 and 1 awaited nothing
    assert s.missed == 1


def test_with_a_latency_the_gate_holds_everything_until_it_opens():
    s = make(mode="lockstep", odom_latency=LAG, wait_for_start=True)
    assert s.begin(0.0) == [] and s.tick(1.0) == [] and s.k == 0
    out = s.open_gate(2.0)
    assert [k for kind, k in kinds(out) if kind == "SendStep"] == [0, 1, 2] and not s.started


def test_with_a_latency_reset_keeps_the_measurements_already_taken():
    """The rig had taken them: the two measurements of the old vehicle still in flight go
    out with the next two steps, then the reset vehicle's (its noise restarted)."""
    s = running("lockstep", cfg=CFG, odom_latency=LAG)
    for _ in range(20):
        s.command(s.step.awaits, np.zeros(4), 0.0)  # free fall
    k, taken = s.k, s.step.taken  # the current step's measurement: of the old vehicle
    s.reset()
    np.testing.assert_array_equal(s.held, Quadrotor.from_config(CFG).state.rotors)
    s.command(s.step.awaits, thrust(1.0), 0.0)
    assert odom_k(s.step) == k - 1
    s.command(s.step.awaits, thrust(1.0), 0.0)
    assert s.step.odom is taken
    s.command(s.step.awaits, thrust(1.0), 0.0)
    assert odom_k(s.step) == k + 1  # the first measurement of the reset vehicle
    fresh = Quadrotor.from_config(CFG)
    fresh.step(DT, rotor_cmd=thrust(1.0))
    np.testing.assert_array_equal(s.step.odom.measured[0], fresh.measure()[0])


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_with_a_latency_end_time_stops_at_its_step_once_answered(mode):
    s = running(mode, end_time=0.05, odom_latency=LAG)
    outs, wall = [], 0.0
    for _ in range(20):
        wall += 0.01
        if s.step.awaits is not None:
            outs += s.command(s.step.awaits, thrust(1.0), wall)
        outs += s.tick(wall)
    assert s.halted and s.k == 5 and ("Ended", 5) in kinds(outs)
    assert odom_k(s.step) == 3


@pytest.mark.parametrize("latency", [0.015, -0.01, math.nan])
def test_a_latency_that_is_not_whole_steps_is_refused_naming_the_key(latency):
    with pytest.raises(
        ValueError, match=rf"'simulation.odom_latency' = {latency!r}: must be ≥ 0 and a whole"
    ):
        StepperParams(odom_latency=latency)
    StepperParams(odom_latency=0.015, odom_rate=200.0)  # three steps at 200 Hz


# -- command loss (core/sim/command_loss.py: the decisions; here, what the stepper flies) ----
def make_lossy(cfg=QUIET, loss=None, **params) -> SimStepper:
    return SimStepper.from_config(cfg, StepperParams(**params), CommandLossParams(**(loss or {})))


@pytest.mark.parametrize("command_input", ["rotors", "wrench"])
def test_realtime_a_silent_controller_gets_its_command_held_then_the_hover_then_its_own_again(
    command_input,
):
    """Injected fault: the controller answers step 0, then nothing (a SIGSTOP). The sim
    flies the last command for command_timeout + command_loss_hold (0.15 s), then the
    hover action on the true state, step for step the core's Quadrotor with LevelHover;
    the next command ends it. The old stepper held the last command for ever."""
    s = make_lossy(
        loss=dict(command_timeout=0.1, command_loss_hold=0.05, command_loss_action="hover"),
        mode="realtime",
        wait_for_command=False,
        command_input=command_input,
    )
    s.begin(0.0)
    quad = Quadrotor.from_config(QUIET)
    c = thrust(1.0) if command_input == "rotors" else (4.4, np.array([0.002, 0.0, 0.0]))
    s.command(ns(0), c, 0.001)
    n = 150
    for i in range(1, n + 1):  # tick i integrates from step i - 1, whose age decides
        s.tick(0.01 * i)
        assert s.watch.stalls == (1 if i > 11 else 0)  # beyond 0.10 s: a stall
        assert s.watch.action == ("hover" if i > 16 else "hold" if i > 11 else "none")
    law = LevelHover.of(quad, DT)
    for k in range(n):  # the integration from step k flies what the watch said at age k dt
        if k <= 15:
            quad.step(DT, **({"rotor_cmd": c} if command_input == "rotors" else {"wrench": c}))
        else:
            rot = law.rotors(quad.state.R, quad.state.w)
            quad.step(
                DT, **({"rotor_cmd": rot} if command_input == "rotors" else {"wrench": quad.wrench(rot)})
            )
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)
    np.testing.assert_array_equal(s.step.truth[3], quad.state.w)
    assert LevelHover.tilt_error(s.step.truth[2])[0] < math.radians(3.0)  # from 30°: levelling
    c2 = thrust(1.1) if command_input == "rotors" else (4.6, np.zeros(3))
    out = s.command(ns(n), c2, 0.01 * n + 0.001)  # the controller is back
    assert kinds(out)[0] == ("Answered", n)
    assert (s.watch.stalls, s.watch.action, s.watch.current) == (1, "none", None)
    assert s.watch.log_text() == "t=0.00 s: 1.50 s, hover"
    assert s.watch.max_s == pytest.approx(1.5) and s.watch.total_s == pytest.approx(1.5)
    quad.step(DT, **({"rotor_cmd": c2} if command_input == "rotors" else {"wrench": c2}))
    np.testing.assert_array_equal(s.next.truth[0], quad.state.p)  # its command flies again


def test_realtime_cut_drops_the_rotors_to_zero_after_the_timeout():
    cfg = QUIET.with_(simulation={"initial_rpy_deg": [0.0, 0.0, 0.0]})
    s = make_lossy(cfg, loss=dict(command_timeout=0.2, command_loss_action="cut"), mode="realtime")
    s.begin(0.0)
    s.command(ns(0), thrust(1.2), 0.001)  # the first command starts the run
    for i in range(1, 61):
        s.tick(0.01 * i)
    quad = Quadrotor.from_config(cfg)
    for k in range(60):
        quad.step(DT, rotor_cmd=thrust(1.2) if k <= 20 else np.zeros(4))
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)
    assert s.watch.action == "cut" and s.watch.current.action == "cut" and s.missed == 59


def test_lockstep_a_wait_beyond_the_timeout_is_a_stall_the_vehicle_unharmed():
    """lockstep_timeout 0: the sim waits for ever at step 1. From command_timeout of wall
    time on, that is a stall (action hold: nothing is integrated), ended by the answer."""
    s = make_lossy(
        loss=dict(command_timeout=0.2), mode="lockstep", lockstep_timeout=0.0, wait_for_command=False
    )
    s.begin(0.0)  # started at step 0 (wall 0), on to step 1
    p = s.quad.state.p
    assert s.tick(0.2) == [] and s.watch.stalls == 0
    assert s.tick(0.3) == [] and s.watch.stalls == 1 and s.watch.action == "hold"
    assert s.tick(50.0) == [] and s.watch.current.length == pytest.approx(50.0)  # wall s
    assert s.k == 1 and s.quad.state.p is p  # nothing stepped, nothing integrated
    assert kinds(s.command(ns(1), thrust(1.0), 50.5))[0] == ("Answered", 1)
    assert s.watch.log_text() == "t=0.00 s: 50.50 s, hold" and s.watch.action == "none"
    assert s.tick(50.6) == [] and s.watch.stalls == 1  # counted once


def test_lockstep_a_wait_within_the_lockstep_timeout_is_no_stall():
    """lockstep_timeout 0.5, command_timeout 0.2: a node paused 0.35 s (a loaded machine)
    is the wait the run allows each answer, nothing flown differs: no stall. A wait past
    the lockstep timeout is one (the watchdog steps on without the command)."""
    s = make_lossy(
        loss=dict(command_timeout=0.2), mode="lockstep", lockstep_timeout=0.5, wait_for_command=False
    )
    s.begin(0.0)
    assert s.tick(0.35) == [] and s.watch.stalls == 0 and s.watch.action == "none"
    assert kinds(s.command(ns(1), thrust(1.0), 0.36))[0] == ("Answered", 1)
    assert s.watch.stalls == 0
    out = s.tick(0.36 + 0.55)  # step 2 unanswered past the lockstep timeout
    assert kinds(out)[0] == ("TimedOut", 2) and s.watch.stalls == 1


def test_lockstep_steps_on_by_the_watchdog_fly_the_action_after_its_sim_time():
    """lockstep_timeout 0.05 with no answers: each step times out and steps on with the held
    command; beyond command_timeout + hold of sim time (0.1 s: step 11) the action flies."""
    cfg = QUIET.with_(simulation={"initial_rpy_deg": [0.0, 0.0, 0.0]})
    s = make_lossy(
        cfg,
        loss=dict(command_timeout=0.1, command_loss_action="cut"),
        mode="lockstep",
        lockstep_timeout=0.05,
        wait_for_command=False,
    )
    s.begin(0.0)
    for i in range(1, 30):
        assert kinds(s.tick(0.06 * i))[0] == ("TimedOut", i)
    quad = Quadrotor.from_config(cfg)
    hover = quad.state.rotors.copy()
    for k in range(30):
        quad.step(DT, rotor_cmd=hover if k <= 10 else np.zeros(4))
    np.testing.assert_array_equal(s.step.truth[0], quad.state.p)
    assert s.watch.stalls == 1 and s.watch.action == "cut"
    assert s.watch.current.length == pytest.approx(0.06 * 29)  # wall s without a command


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_wait_for_the_first_command_and_the_end_of_the_run_are_no_stall(mode):
    s = make_lossy(loss=dict(command_timeout=0.05), mode=mode, end_time=0.1)
    s.begin(0.0)
    for i in range(1, 2001):  # 20 s before the first command
        s.tick(0.01 * i)
    assert not s.started and s.watch.stalls == 0 and s.watch.check(s.k, 20.0) == "none"
    wall = 20.0
    s.command(ns(0), thrust(1.0), wall)
    while not s.halted:
        wall += 0.01
        s.command(s.step.stamp_ns, thrust(1.0), wall)
        s.tick(wall)
    for i in range(1, 1001):  # 10 s after the end: nothing is due
        s.tick(wall + 0.01 * i)
    assert s.watch.stalls == 0 and s.watch.action == "none" and s.missed == 0


def test_a_command_older_than_the_held_one_does_not_end_a_stall():
    s = make_lossy(loss=dict(command_timeout=0.1), mode="realtime", wait_for_command=False)
    s.begin(0.0)
    for i in range(1, 6):
        s.tick(0.01 * i)
    s.command(ns(5), thrust(1.0), 0.051)  # the answer to step 5
    for i in range(6, 40):
        s.tick(0.01 * i)
    assert s.watch.action == "hover"
    s.command(ns(3), thrust(0.5), 0.395)  # older than the held one: not taken
    s.command(ns(39) + int(5e9), thrust(0.5), 0.396)  # far ahead: refused
    assert s.watch.action == "hover" and s.late == 1 and s.future == 1
    s.command(ns(38), thrust(1.0), 0.397)  # newer than the held one, though late: taken
    assert s.watch.action == "none" and s.watch.log_text() == "t=0.05 s: 0.34 s, hover"


def test_stop_ends_a_stall_with_the_length_it_had():
    s = make_lossy(loss=dict(command_timeout=0.1), mode="realtime", wait_for_command=False)
    s.begin(0.0)
    for i in range(1, 31):
        s.tick(0.01 * i)
    s.stop()
    assert s.watch.current is None and s.watch.action == "none"
    assert s.watch.log_text() == "t=0.00 s: 0.29 s, hover"
    assert [type(n).__name__ for n in s.watch.take_notices()] == ["StallBegan", "ActionEngaged", "StallEnded"]
