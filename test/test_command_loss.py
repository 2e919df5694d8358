"""The simulator's command-loss decisions (quad_mrp_control/core/sim/command_loss.py): the
CommandWatch on plain values and a fake clock, and the hover action's law (LevelHover) on
the core dynamics. No ROS, no DDS; the stepper's use of them is in test_stepper.py, the
node's /diagnostics in test_sim_node.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIG_DIR

from quad_mrp_control.core import load_config
from quad_mrp_control.core.law.rotation import euler_zyx_to_rot
from quad_mrp_control.core.sim.command_loss import (
    LOG_LENGTH,
    ActionEngaged,
    CommandLossParams,
    CommandWatch,
    LevelHover,
    StallBegan,
    StallEnded,
)
from quad_mrp_control.core.sim.dynamics import Quadrotor

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

DT = 0.01  # s: 100 Hz steps
CFG = load_config(CONFIG_DIR / "hover.yaml").with_(simulation={"noise": False})


def watch(lockstep=False, **params) -> CommandWatch:
    w = CommandWatch(CommandLossParams(**params), DT, lockstep)
    w.start(0, 0.0)
    return w


def kinds(notices) -> list:
    return [type(n).__name__ for n in notices]


# -- realtime: the sim clock ---------------------------------------------------------------
def test_a_command_older_than_the_timeout_is_a_stall_then_the_hold_then_the_action():
    w = watch(command_timeout=0.2, command_loss_hold=0.1, command_loss_action="hover")
    for k in range(21):  # ages 0 ... 0.20 s: at most the timeout, the held command flies
        assert w.check(k, 0.0) == "none"
    assert w.current is None and w.stalls == 0 and w.take_notices() == []
    assert w.check(21, 0.0) == "hold"  # 0.21 s: lost; the last command still held
    (began,) = w.take_notices()
    assert isinstance(began, StallBegan) and began.age == pytest.approx(0.21)
    assert w.stalls == 1 and w.action == "hold" and w.current.t == 0.0
    assert w.check(30, 0.0) == "hold"  # 0.30 s = timeout + hold: still held
    assert w.check(31, 0.0) == "hover"
    (engaged,) = w.take_notices()
    assert isinstance(engaged, ActionEngaged) and engaged.action == "hover"
    for k in range(32, 80):
        assert w.check(k, 0.0) == "hover"
    assert w.stalls == 1 and w.take_notices() == []  # counted once, engaged once
    assert w.max_s == pytest.approx(0.79) and w.total_s == pytest.approx(0.79)


def test_a_new_command_ends_the_stall_and_the_action_counted_once():
    w = watch(command_timeout=0.2, command_loss_action="cut")
    w.check(5, 0.0)
    w.taken(5, 0.0)  # a command at step 5 (t = 0.05 s)
    for k in range(6, 130):
        w.check(k, 0.0)
    assert w.action == "cut" and w.current.t == pytest.approx(0.05)
    w.take_notices()
    w.taken(130, 0.0)  # commands again at t = 1.30 s
    (ended,) = w.take_notices()
    assert isinstance(ended, StallEnded) and ended.by_command
    assert w.action == "none" and w.current is None
    assert w.check(131, 0.0) == "none"  # the age counts from the new command
    assert (w.stalls, w.max_s, w.total_s) == (1, pytest.approx(1.25), pytest.approx(1.25))
    assert w.log_text() == "t=0.05 s: 1.25 s, cut"


def test_a_stall_shorter_than_the_hold_logs_hold_and_the_log_keeps_the_last_twenty():
    w = watch(command_timeout=0.1, command_loss_hold=1.0)
    k = 0
    lengths = []
    for i in range(LOG_LENGTH + 5):
        n = 11 + i  # 0.11 s, 0.12 s, ...: each beyond the timeout, within the hold
        for j in range(1, n + 1):
            assert w.check(k + j, 0.0) in ("none", "hold")
        k += n
        w.taken(k, 0.0)
        lengths.append(n * DT)
    assert w.stalls == LOG_LENGTH + 5
    entries = w.log_text().split("; ")
    assert len(entries) == LOG_LENGTH and all(e.endswith(", hold") for e in entries)
    assert entries[-1] == f"t={(k - 35) * DT:.2f} s: 0.35 s, hold"
    assert w.max_s == pytest.approx(max(lengths)) and w.total_s == pytest.approx(sum(lengths))


def test_timeout_zero_holds_the_last_command_for_ever():
    w = watch(command_timeout=0.0)
    assert all(w.check(k, 1e6) == "none" for k in (1, 10**4, 10**8))
    assert w.stalls == 0 and w.current is None


def test_before_the_start_nothing_is_a_stall_and_the_end_closes_one():
    w = CommandWatch(CommandLossParams(command_timeout=0.2), DT, lockstep=False)
    assert w.check(10**6, 1e6) == "none"  # waiting for the first command
    w.taken(3, 0.0)  # a command before the start: start() sets the origin
    w.start(5, 0.0)
    assert w.check(25, 0.0) == "none" and w.check(26, 0.0) == "hover"  # from step 5 on
    w.take_notices()
    w.end()  # the run stopped: the stall ends with the length it had
    (ended,) = w.take_notices()
    assert isinstance(ended, StallEnded) and not ended.by_command
    assert w.action == "none" and w.total_s == pytest.approx(0.21)
    assert w.check(10**4, 0.0) == "none" and w.stalls == 1  # nothing is due after the end


# -- lockstep: the wall clock while the simulation waits -------------------------------------
def test_lockstep_a_wall_clock_wait_beyond_the_timeout_is_a_stall_the_vehicle_unharmed():
    w = watch(lockstep=True, command_timeout=0.2, command_loss_hold=0.0)
    assert w.check(1, 0.2) == "none"  # 0.2 wall s: not beyond
    assert w.check(1, 0.25) == "hold"  # the sim waits at step 1: the last command, no action
    assert kinds(w.take_notices()) == ["StallBegan"]
    assert w.check(1, 30.0) == "hold" and w.current.length == pytest.approx(30.0)  # wall s
    w.taken(1, 31.5)  # the answer, 31.5 wall s after the last command
    assert kinds(w.take_notices()) == ["StallEnded"]
    assert (w.stalls, w.max_s) == (1, pytest.approx(31.5)) and w.log_text() == "t=0.00 s: 31.50 s, hold"


def test_lockstep_a_wall_clock_wait_within_the_runs_own_wait_is_no_stall():
    w = CommandWatch(CommandLossParams(command_timeout=0.2), DT, lockstep=True, wait=0.5)
    w.start(0, 0.0)
    assert w.check(1, 0.45) == "none" and w.stalls == 0
    assert w.check(1, 0.55) == "hold" and w.stalls == 1
    w2 = CommandWatch(CommandLossParams(command_timeout=0.8), DT, lockstep=True, wait=0.5)
    w2.start(0, 0.0)
    assert w2.check(1, 0.7) == "none" and w2.check(1, 0.85) == "hold"  # the larger of the two
    w3 = CommandWatch(CommandLossParams(command_timeout=0.2), DT, lockstep=True, wait=math.inf)
    w3.start(0, 0.0)
    assert w3.check(1, 0.25) == "hold"  # no wait: command_timeout alone


def test_lockstep_steps_on_by_the_watchdog_count_on_the_sim_clock_for_the_action():
    """lockstep_timeout steps on with no command: the sim clock's age grows a step each,
    and beyond timeout + hold the action flies those steps."""
    w = watch(lockstep=True, command_timeout=0.2, command_loss_hold=0.1, command_loss_action="cut")
    wall = 0.0
    actions = []
    for k in range(1, 40):
        wall += 0.5  # a lockstep timeout each
        actions.append(w.check(k, wall))
    assert actions[0] == "hold"  # 0.5 wall s: a stall at once, the sim age 0.01 s
    assert actions.index("cut") == 30  # step 31: 0.31 s of sim age > 0.2 + 0.1
    assert w.stalls == 1 and w.current.action == "cut" and w.current.length == pytest.approx(19.5)


@pytest.mark.parametrize(
    "key, value",
    [
        ("command_timeout", -0.1),
        ("command_timeout", 61.0),
        ("command_timeout", math.nan),
        ("command_loss_hold", -1.0),
        ("command_loss_action", "land"),
    ],
)
def test_bad_parameters_raise_naming_the_key_and_the_value(key, value):
    with pytest.raises(ValueError, match=rf"^'{key}' = {value!r}: must"):
        CommandLossParams(**{key: value})


# -- the hover action: a levelling attitude loop on the true state -------------------------
def _fly(quad: Quadrotor, law: LevelHover, seconds: float):
    tilts, rotors = [], []
    for _ in range(int(round(seconds / DT))):
        x = quad.state
        tilts.append(math.degrees(law.tilt_error(x.R)[0]))
        cmd = law.rotors(x.R, x.w)
        rotors.append(cmd)
        quad.step(DT, rotor_cmd=cmd)
    return np.array(tilts), np.array(rotors)


def test_hover_from_30_degrees_of_tilt_levels_and_holds_altitude_approximately():
    """hover.yaml's start (roll 30°, yaw 45°, at rest): level within 2 s, and with m g of
    thrust the lift lost while tilted costs a slow sink only (about 0.17 m/s, core run);
    held rotor thrusts instead (what the simulator did) keep the tilt and slide away."""
    quad = Quadrotor.from_config(CFG)
    p0 = quad.state.p.copy()
    law = LevelHover.of(quad, DT)
    tilts, rotors = _fly(quad, law, 3.0)
    assert tilts[0] == pytest.approx(30.0, abs=1e-6)
    assert tilts[100] < 3.0 and tilts[200:].max() < 0.5  # 1 s: < 3°; from 2 s on: < 0.5°
    assert abs(quad.state.p[2] - p0[2]) < 0.6 and abs(quad.state.v[2]) < 0.2
    assert np.linalg.norm(quad.state.p[:2] - p0[:2]) < 0.6 and np.linalg.norm(quad.state.w) < 0.01
    t_max = np.array(CFG.vehicle.rotor_thrust_max)
    assert rotors.min() >= 0.0 and (rotors <= t_max).all()
    np.testing.assert_allclose(rotors.sum(axis=1), CFG.vehicle.mass * CFG.vehicle.gravity, rtol=1e-9)
    held = Quadrotor.from_config(CFG)
    for _ in range(300):
        held.step(DT, rotor_cmd=np.full(4, CFG.vehicle.mass * CFG.vehicle.gravity / 4))
    assert np.linalg.norm(held.state.p[:2] - p0[:2]) > 10.0  # g tan 30° for 3 s


def test_hover_rights_an_upside_down_vehicle_within_the_rotor_limits():
    cfg = CFG.with_(simulation={"initial_rpy_deg": [-179.0, 0.0, 100.0]})
    quad = Quadrotor.from_config(cfg)
    tilts, rotors = _fly(quad, LevelHover.of(quad, DT), 4.0)
    assert tilts[0] == pytest.approx(179.0, abs=1e-6) and tilts[300:].max() < 1.0
    assert rotors.min() >= 0.0 and (rotors <= np.array(cfg.vehicle.rotor_thrust_max)).all()


def test_hover_scales_a_torque_beyond_the_rotor_limits_keeping_its_direction():
    quad = Quadrotor.from_config(CFG)
    law = LevelHover.of(quad, DT)
    R = euler_zyx_to_rot(math.radians(90.0), 0.0, 0.0)
    w = np.array([-50.0, 0.0, 0.0])  # rad/s: a tumble, more damping than the rotors give
    tau = law.torque(R, w)
    law.reset()
    rotors = law.rotors(R, w)
    T, tau_out = quad.alloc.wrench_from_rotors(rotors)
    assert T == pytest.approx(CFG.vehicle.mass * CFG.vehicle.gravity)  # the thrust first
    assert rotors.min() == pytest.approx(0.0, abs=1e-12) or rotors.max() == pytest.approx(3.0)  # at a limit
    cos = tau @ tau_out / (np.linalg.norm(tau) * np.linalg.norm(tau_out))
    assert cos == pytest.approx(1.0, abs=1e-9) and np.linalg.norm(tau_out) < np.linalg.norm(tau)


def test_tilt_error_is_the_rotation_of_body_z_onto_up():
    for roll, pitch in ((0.3, 0.0), (0.0, -0.5), (0.2, 0.4)):
        R = euler_zyx_to_rot(roll, pitch, 1.0)
        theta, e = LevelHover.tilt_error(R)
        assert theta == pytest.approx(math.acos(R[2, 2]))
        # rotating the body about e by |e| brings the world's up onto body z
        a = e / np.linalg.norm(e)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        Rot = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
        np.testing.assert_allclose(Rot @ np.array([0.0, 0.0, 1.0]), R[2, :], atol=1e-12)
    assert LevelHover.tilt_error(np.eye(3))[0] == 0.0
