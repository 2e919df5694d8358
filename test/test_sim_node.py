"""sim_node in-process, through DDS: the wiring of the stepper (its decisions are tested
without DDS in test_stepper.py): odometry, ground truth and /clock conversion and QoS,
both command inputs, the timers of both modes, the services, the parameters."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from conftest import CONFIG_DIR, config_overrides
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from node_helpers import Harness
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from quad_mrp_control.core import load_config
from quad_mrp_control.core.sim.dynamics import Quadrotor
from quad_mrp_control.ros import convert
from sim_node.node import SimNode

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
QUIET = dict(**{"simulation.noise": False, "simulation.rotor_lag": False})


class Driver:
    """A test node that answers every odometry with a command from ``policy(odom)``."""

    def __init__(self, ctx, policy, wrench=False, answer=True):
        self.node = rclpy.create_node("sim_test_driver", context=ctx)
        self.odom: list[Odometry] = []
        self.truth: list[Odometry] = []
        self.policy, self.answer = policy, answer
        if wrench:
            self.pub = self.node.create_publisher(WrenchStamped, "cmd_wrench", QOS)
        else:
            self.pub = self.node.create_publisher(JointState, "cmd_rotor_thrusts", QOS)
        self.node.create_subscription(Odometry, "odom", self._on_odom, QOS)
        self.node.create_subscription(Odometry, "ground_truth/odom", self.truth.append, QOS)
        self.wrench = wrench

    def _on_odom(self, msg):
        if self.odom and self.odom[-1].header.stamp == msg.header.stamp:
            return  # a re-sent step 0
        self.odom.append(msg)
        if not self.answer:
            return
        cmd = self.policy(msg)
        if self.wrench:
            m = WrenchStamped()
            m.header.stamp = msg.header.stamp
            m.wrench.force.z = float(cmd[0])
            m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (float(x) for x in cmd[1])
        else:
            m = JointState(name=list(convert.ROTOR_NAMES), effort=[float(x) for x in cmd])
            m.header.stamp = msg.header.stamp
        self.pub.publish(m)


def _run(ctx, overrides, policy, steps, wrench=False):
    sim = SimNode(context=ctx, parameter_overrides=overrides)
    drv = Driver(ctx, policy, wrench)
    h = Harness(ctx, sim, drv.node)
    try:
        assert h.spin_until(lambda: len(drv.truth) > steps, timeout=60.0), sim.stats()
        return sim, drv
    finally:
        h.close()


def _truth_arrays(msgs):
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in msgs])
    w = np.array([[m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z] for m in msgs])
    t = np.array([convert.stamp_to_sec(m.header.stamp) for m in msgs])
    return t, p, w


def test_free_fall_matches_the_core_dynamics(ros_context):
    steps = 50
    ov = config_overrides("hover", mode="lockstep", **QUIET)
    sim, drv = _run(ros_context, ov, lambda m: np.zeros(4), steps)
    t, p, _ = _truth_arrays(drv.truth[: steps + 1])
    cfg = load_config(CONFIG_DIR / "hover.yaml").with_(simulation={"noise": False, "rotor_lag": False})
    quad = Quadrotor.from_config(cfg)
    expect = [quad.state.p.copy()]
    for _ in range(steps):
        quad.step(0.01, rotor_cmd=np.zeros(4))
        expect.append(quad.state.p.copy())
    np.testing.assert_allclose(t, np.arange(steps + 1) * 0.01, atol=1e-9)
    np.testing.assert_allclose(p, np.array(expect), atol=1e-12)
    # and it is free fall: z = z0 - g t²/2
    np.testing.assert_allclose(p[:, 2], p[0, 2] - 0.5 * 9.81 * t**2, atol=1e-9)
    assert sim.stats()["lockstep_timeouts"] == 0


def test_the_plant_parameters_reach_the_simulated_vehicle(ros_context):
    """plant.* given to the node as parameters: it flies that plant (a heavier vehicle in a
    wind, with drag), the core's Quadrotor of the same config to the bit."""
    steps = 40
    plant = {
        "plant.mass_factor": 1.3,
        "plant.parasitic_drag": [0.05, 0.05, 0.05],
        "plant.wind": [2.0, 0.0, 0.0],
    }
    ov = config_overrides("hover", mode="lockstep", **QUIET, **plant)
    hover = load_config(CONFIG_DIR / "hover.yaml").vehicle
    cmd = np.full(4, hover.mass * hover.gravity / 4)  # the model's hover
    sim, drv = _run(ros_context, ov, lambda m: cmd, steps)
    _, p, _ = _truth_arrays(drv.truth[: steps + 1])
    cfg = load_config(CONFIG_DIR / "hover.yaml").with_(
        simulation={"noise": False, "rotor_lag": False},
        plant={"mass_factor": 1.3, "parasitic_drag": (0.05, 0.05, 0.05), "wind": (2.0, 0.0, 0.0)},
    )
    quad = Quadrotor.from_config(cfg)
    expect = [quad.state.p.copy()]
    for _ in range(steps):
        quad.step(0.01, rotor_cmd=cmd)
        expect.append(quad.state.p.copy())
    np.testing.assert_allclose(p, np.array(expect), atol=1e-12)
    assert p[-1, 2] < p[0, 2] - 0.01 and p[-1, 0] > p[0, 0] + 0.01  # it sinks and drifts downwind


def test_known_torque_response_matches_the_core(ros_context):
    steps = 40
    tau = np.array([0.004, 0.0, 0.0])
    ov = config_overrides(
        "hover",
        mode="lockstep",
        command_input="wrench",
        **{"simulation.initial_rpy_deg": [0.0, 0.0, 0.0]},
        **QUIET,
    )
    sim, drv = _run(ros_context, ov, lambda m: (0.0, tau), steps, wrench=True)
    t, _, w = _truth_arrays(drv.truth[: steps + 1])
    J = load_config(CONFIG_DIR / "hover.yaml").vehicle.inertia
    # one axis, from rest: ω̇ = τ/J exactly (no gyroscopic term)
    np.testing.assert_allclose(w[:, 0], tau[0] / J[0] * t, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w[:, 1:], 0.0, atol=1e-12)


def test_lockstep_watchdog_steps_an_unanswered_run_on_with_timeouts(ros_context):
    """The watchdog timer reaches the stepper: without answers, each step times out."""
    ov = config_overrides("hover", mode="lockstep", lockstep_timeout=0.05, wait_for_command=False, **QUIET)
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.zeros(4), answer=False)
    h = Harness(ros_context, sim, drv.node)
    try:
        assert h.spin_until(lambda: sim.stepper.k >= 5 and len(drv.odom) >= 3, timeout=20.0), sim.stats()
        st = sim.stats()
        assert st["lockstep_timeouts"] >= 4 and st["missed_cycles"] >= 4, st
    finally:
        h.close()


def test_reset_service_restores_the_initial_state(ros_context):
    ov = config_overrides("hover", mode="lockstep", **QUIET)
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.zeros(4))
    h = Harness(ros_context, sim, drv.node)
    cli = drv.node.create_client(Trigger, "sim_node/reset")
    try:
        assert h.spin_until(lambda: sim.stepper.k >= 30, timeout=30.0)
        z_fallen = sim.stepper.quad.state.p[2]
        fut = cli.call_async(Trigger.Request())
        assert h.spin_until(fut.done, timeout=10.0) and fut.result().success
        assert sim.stepper.quad.state.p[2] > z_fallen + 0.03
        assert sim.t > 0.29  # the clock goes on
    finally:
        h.close()


def test_bad_parameters_refuse_to_start(ros_context):
    from quad_mrp_control.ros.run import StartupError

    with pytest.raises(StartupError, match="mode"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", mode="fast"))
    with pytest.raises(StartupError, match="vehicle.mass"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", **{"vehicle.mass": -1.0}))
    with pytest.raises(StartupError, match="lockstep_timeout"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", lockstep_timeout=-1.0))
    with pytest.raises(StartupError, match="real_time_factor"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", real_time_factor=0.0))
    # an integer for a double (-p lockstep_timeout:=0): one line naming it, not rclpy's exception
    with pytest.raises(
        StartupError, match=r"^parameter 'lockstep_timeout' = 0: must be a double \(write 1.0"
    ):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", lockstep_timeout=0))
    with pytest.raises(StartupError, match="'end_time' = -1.0"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", end_time=-1.0))
    # a latency that is not a whole number of the node's steps (20 ms at 75 Hz), by name
    with pytest.raises(
        StartupError,
        match=r"^parameter 'simulation.odom_latency' = 0.02: must be ≥ 0 and a whole number of steps",
    ):
        SimNode(
            context=ros_context,
            parameter_overrides=config_overrides(
                "hover", odom_rate=75.0, **{"simulation.odom_latency": 0.02}
            ),
        )
    # 0: wait forever (the stepper's "no timeout")
    SimNode(
        context=ros_context,
        parameter_overrides=config_overrides("hover", mode="lockstep", lockstep_timeout=0.0),
    ).destroy_node()


def test_malformed_command_is_rejected_and_counted(ros_context):
    ov = config_overrides("hover", mode="lockstep", **QUIET)
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.zeros(4), answer=False)
    h = Harness(ros_context, sim, drv.node)
    try:
        for eff in ([1.0, 2.0], [float("nan")] * 4):
            m = JointState(name=list(convert.ROTOR_NAMES), effort=eff)
            drv.pub.publish(m)
        assert h.spin_until(lambda: sim.rejected == 2, timeout=10.0)
        assert not sim.stepper.started and np.all(np.isfinite(sim.stepper.held))
    finally:
        h.close()


def test_realtime_clock_is_published_once_per_clock_step(ros_context):
    """Real time through DDS: the tick timer, the answers and /clock (each clock step
    exactly once, in order, never ahead of the odometry)."""
    from rosgraph_msgs.msg import Clock as ClockMsg

    ov = config_overrides(
        "hover", mode="realtime", odom_rate=200.0, clock_rate=50.0, wait_for_command=False, **QUIET
    )
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.full(4, 1.0))
    clocks: list = []
    drv.node.create_subscription(
        ClockMsg, "/clock", lambda m: clocks.append((convert.stamp_to_sec(m.clock), sim.stepper.k)), 100
    )
    h = Harness(ros_context, sim, drv.node)
    try:
        assert h.spin_until(lambda: len(clocks) >= 12, timeout=30.0), sim.stats()
    finally:
        h.close()
    t = np.array([c[0] for c in clocks])
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-9)  # every 4th step, none twice
    assert all(tc <= k * 0.005 + 1e-9 for tc, k in clocks)  # never ahead of the sim


def test_stop_ends_the_run_and_the_node_publishes_nothing_more(ros_context):
    """~/stop at the end of a run: no step, odometry, ground truth or /clock after it, and
    ~/start is refused; the node stays up (a recorder still takes what it sent)."""
    from rosgraph_msgs.msg import Clock as ClockMsg

    ov = config_overrides("hover", mode="lockstep", **QUIET)
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.full(4, 1.2))
    clocks: list = []
    drv.node.create_subscription(ClockMsg, "/clock", clocks.append, 100)
    stop = drv.node.create_client(Trigger, "sim_node/stop")
    start = drv.node.create_client(Trigger, "sim_node/start")
    h = Harness(ros_context, sim, drv.node)
    try:
        assert h.spin_until(lambda: sim.stepper.k >= 20, timeout=30.0), sim.stats()
        fut = stop.call_async(Trigger.Request())
        assert h.spin_until(fut.done, timeout=10.0) and fut.result().success
        assert f"step {sim.stepper.k}" in fut.result().message
        h.spin_for(0.5)  # anything in flight arrives
        k, n_odom, n_truth, n_clock = sim.stepper.k, len(drv.odom), len(drv.truth), len(clocks)
        before = sim.stats()
        h.spin_for(1.0)  # 100 steps' worth of time
        assert (sim.stepper.k, len(drv.odom), len(drv.truth), len(clocks)) == (k, n_odom, n_truth, n_clock)
        st = sim.stats()
        assert st["stopped"] and not st["running"]
        # nothing was due after the stop: no step counted as missed or timed out
        assert (st["lockstep_timeouts"], st["missed_cycles"]) == (
            before["lockstep_timeouts"],
            before["missed_cycles"],
        ), (before, st)
        fut = start.call_async(Trigger.Request())
        assert h.spin_until(fut.done, timeout=10.0)
        assert not fut.result().success and "stopped" in fut.result().message
    finally:
        h.close()


def test_an_absurd_finite_wrench_is_refused_by_field_not_integrated_to_nan():
    """Injected fault: a 1e300 N m torque is finite, and integrated it made NaN odometry."""
    from geometry_msgs.msg import WrenchStamped

    from quad_mrp_control.core.law.controller import InputError

    m = WrenchStamped()
    m.wrench.force.z, m.wrench.torque.x = 4.5, 1e300
    with pytest.raises(InputError, match=r"at most 1e\+06 in magnitude, got 1e\+300") as e:
        convert.wrench_from_msg(m)
    assert e.value.field == "wrench"
    m.wrench.torque.x = 0.01
    assert convert.wrench_from_msg(m)[0] == 4.5


def test_the_step_rate_is_the_rigs_unless_the_node_parameter_is_given(ros_context):
    """odom_rate (the node's): the rate of its steps and of the odometry; not given, it is
    the config's simulation.odom_rate (the motion-capture rate), else 100 Hz."""
    for extra, rate in (
        ({}, 100.0),
        ({"simulation.odom_rate": 200.0}, 200.0),
        ({"simulation.odom_rate": 200.0, "odom_rate": 50.0}, 50.0),
    ):
        sim = SimNode(context=ros_context, parameter_overrides=config_overrides("hover", **extra))
        try:
            assert sim.odom_rate == rate and sim.stepper.dt == pytest.approx(1.0 / rate), extra
        finally:
            sim.destroy_node()


def test_with_a_latency_the_odometry_lags_the_clock_by_it(ros_context):
    """simulation.odom_latency 20 ms, lockstep: steps 0 and 1 carry no odometry, then step k
    carries the measurement of step k - 2 stamped when it was taken: 20 ms behind the sim's
    clock when it goes out, and (noise off) the true state at its stamp."""
    from rosgraph_msgs.msg import Clock as ClockMsg

    ov = config_overrides(
        "hover", mode="lockstep", wait_for_start=True, **{"simulation.odom_latency": 0.02}, **QUIET
    )
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.full(4, 1.0))
    lag: list = []  # (odometry stamp, the sim's clock when it arrived): lockstep waits for the answer
    clocks: list = []
    drv.node.create_subscription(
        Odometry, "odom", lambda m: lag.append((convert.stamp_to_sec(m.header.stamp), sim.t)), QOS
    )
    drv.node.create_subscription(
        ClockMsg, "/clock", lambda m: clocks.append(convert.stamp_to_sec(m.clock)), 100
    )
    start = drv.node.create_client(Trigger, "sim_node/start")
    h = Harness(ros_context, sim, drv.node)
    try:
        # the gate: steps 0 and 1 (clock and truth, no odometry) go out once the readers match
        assert h.spin_until(lambda: start.service_is_ready(), timeout=10.0)
        fut = start.call_async(Trigger.Request())
        assert h.spin_until(fut.done, timeout=10.0) and fut.result().success
        assert h.spin_until(lambda: len(drv.odom) >= 20 and len(clocks) >= 20, timeout=30.0), sim.stats()
    finally:
        h.close()
    st = sim.stats()
    assert st["lockstep_timeouts"] == 0 and st["missed_cycles"] == 0 and st["late_commands"] == 0
    stamps = np.array([convert.stamp_to_sec(m.header.stamp) for m in drv.odom])
    np.testing.assert_allclose(stamps, np.arange(len(stamps)) * 0.01, atol=1e-9)  # from step 0 on
    t_odom, t_clock = np.array(lag).T
    np.testing.assert_allclose(t_clock - t_odom, 0.02, atol=1e-9)
    assert clocks[:3] == pytest.approx([0.0, 0.01, 0.02])  # the clock from step 0, before any odometry
    truth = {round(convert.stamp_to_sec(m.header.stamp) * 100): m.pose.pose.position for m in drv.truth}
    for m in drv.odom:  # noise off: the measurement is the state when it was taken
        want = truth[round(convert.stamp_to_sec(m.header.stamp) * 100)]
        got = m.pose.pose.position
        assert (got.x, got.y, got.z) == (want.x, want.y, want.z)


def test_with_a_latency_the_lockstep_loop_with_the_controller_flies_the_core_closed_loop(ros_context):
    """sim_node, controller_node and reference_node, lockstep, simulation.odom_latency 20 ms:
    the controller answers each odometry with its stamp, the simulator waits for that answer
    (none for the first two steps: they fly the initial thrusts), so the ROS loop is the core
    closed loop with the same latency, step for step (noise on, same seed)."""
    from quad_mrp_control.core.sim.closed_loop import simulate
    from quad_mrp_control.nodes.controller_node import ControllerNode
    from quad_mrp_control.nodes.reference_node import ReferenceNode

    duration = 2.0
    lat = {"simulation.odom_latency": 0.02}
    sim = SimNode(
        context=ros_context,
        parameter_overrides=config_overrides("hover", mode="lockstep", lockstep_timeout=0.0, **lat),
    )
    # the certifier's delay margins refuse Table 1's attitude loop with 20 ms (the tuned vehicles'
    # premise); the loop is what is tested here, so the controller flies it uncertified, as
    # the core's simulate does
    ctl = ControllerNode(
        context=ros_context,
        parameter_overrides=config_overrides(
            "hover", use_sim_time=True, odom_reliability="reliable", allow_uncertified=True, **lat
        ),
    )
    ref = ReferenceNode(context=ros_context, parameter_overrides=config_overrides("hover", use_sim_time=True))
    probe = rclpy.create_node("probe", context=ros_context)
    truth: list = []
    probe.create_subscription(Odometry, "ground_truth/odom", truth.append, QOS)
    h = Harness(ros_context, sim, ctl, ref, probe)
    try:
        assert h.spin_until(lambda: sim.t >= duration, timeout=120.0), sim.stats()
        h.spin_for(0.2)
    finally:
        stats = sim.stats()
        h.close()
    assert stats["lockstep_timeouts"] == 0 and stats["missed_cycles"] == 0 and stats["late_commands"] == 0
    assert sum(ctl.sup.rejected.values()) == 0
    seen = {round(convert.stamp_to_sec(m.header.stamp) * 100): m.pose.pose.position for m in truth}
    n = int(duration * 100)
    # steps 0 and 1 went out at once, before the probe matched; step 2 waits for the controller
    p_ros = np.array([[seen[k].x, seen[k].y, seen[k].z] for k in range(2, n)])
    cfg = load_config(CONFIG_DIR / "hover.yaml").with_(simulation={"odom_latency": 0.02})
    log = simulate(cfg, duration)
    diff = np.abs(p_ros - log["p"][2:n]).max()
    assert diff < 1e-9, f"ROS loop departs from the core run by {diff:.3g} m"
    assert np.linalg.norm(p_ros[-1] - p_ros[0]) > 0.1  # it flew (from the offset start)


def test_a_stall_is_on_diagnostics_when_it_begins_whatever_the_status_timer(ros_context):
    """Injected fault: the status timer would come long after the stall (diagnostics_rate
    0.05 Hz: every 20 s). Seen in a launcher run: a 2 s SIGSTOP of the controller, the
    stall counted, and no ERROR ever reached /diagnostics. A stall's beginning and end are
    published when they happen."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    ov = config_overrides("hover", mode="realtime", command_timeout=0.2, diagnostics_rate=0.05, **QUIET)
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.full(4, 0.46 * 9.81 / 4))
    levels: list = []

    def on_diag(msg):
        levels.extend(st.level for st in msg.status if st.name.endswith(": simulator"))

    drv.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    h = Harness(ros_context, sim, drv.node)
    try:
        assert h.spin_until(lambda: sim.stepper.k >= 30, timeout=30.0), sim.stats()
        drv.answer = False  # the publisher stops
        assert h.spin_until(lambda: DiagnosticStatus.ERROR in levels, timeout=5.0), (sim.stats(), levels)
        drv.answer = True
        assert h.spin_until(lambda: levels[-1] != DiagnosticStatus.ERROR, timeout=5.0), levels
    finally:
        h.close()


def test_a_controller_that_stops_is_a_command_stall_error_on_diagnostics_until_it_answers(ros_context):
    """Injected fault: the command publisher stops (a controller stalled, as by SIGSTOP) in a
    realtime run. /diagnostics goes ERROR naming the loss with the hover action engaged and
    the stall counted; when the commands come back the action ends, the status leaves
    ERROR, and the stall stays counted once, in the log. The old node held the last
    command for ever and stayed OK."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from quad_mrp_control import diagnostics as D

    ov = config_overrides(
        "hover",
        mode="realtime",
        command_timeout=0.2,
        command_loss_hold=0.1,
        command_loss_action="hover",
        diagnostics_rate=20.0,
        **QUIET,
    )
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    drv = Driver(ros_context, lambda m: np.full(4, 0.46 * 9.81 / 4))
    statuses: list = []  # (level, message, values) of the simulator's status, in order

    def on_diag(msg):
        for st in msg.status:
            if st.name.endswith(": simulator"):
                statuses.append((st.level, st.message, D.parse_values(st.values)))

    drv.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    h = Harness(ros_context, sim, drv.node)
    try:
        assert h.spin_until(lambda: sim.stepper.k >= 30 and statuses, timeout=30.0), sim.stats()
        assert statuses[-1][0] == DiagnosticStatus.OK and statuses[-1][2]["loss_action"] == "none"
        drv.answer = False  # the publisher stops
        lost = lambda: statuses and statuses[-1][2]["loss_action"] == "hover"  # noqa: E731
        assert h.spin_until(lost, timeout=30.0), (sim.stats(), statuses[-3:])
        level, message, v = statuses[-1]
        assert level == DiagnosticStatus.ERROR, statuses[-1]
        assert message.startswith("command lost: no command for ") and message.endswith(
            " s (timeout 0.20 s): hover"
        ), message
        assert v["command_stalls"] == 1 and v["command_stall_max_s"] > 0.3, v
        assert v["command_stall_log"].endswith(", hover"), v
        drv.answer = True  # the controller is back
        back = lambda: statuses and statuses[-1][2]["loss_action"] == "none"  # noqa: E731
        assert h.spin_until(back, timeout=30.0), (sim.stats(), statuses[-3:])
        level, message, v = statuses[-1]
        assert level == DiagnosticStatus.WARN and "1 command stall, the longest" in message, statuses[-1]
        assert v["command_stalls"] == 1 and v["command_stall_total_s"] == v["command_stall_max_s"] > 0.3
        assert v["command_stall_log"].count("; ") == 0 and v["command_stall_log"].endswith(", hover"), v
    finally:
        h.close()


def test_the_command_loss_parameters_are_ranged_and_refused_by_name(ros_context):
    from rclpy.parameter import Parameter

    from quad_mrp_control.ros.run import StartupError

    with pytest.raises(StartupError, match=r"^parameter 'command_timeout' = -1.0: must be in \[0, 60\]"):
        SimNode(context=ros_context, parameter_overrides=config_overrides("hover", command_timeout=-1.0))
    with pytest.raises(StartupError, match=r"^parameter 'command_loss_action' = 'land': must be one of"):
        SimNode(
            context=ros_context, parameter_overrides=config_overrides("hover", command_loss_action="land")
        )
    sim = SimNode(context=ros_context, parameter_overrides=config_overrides("hover"))
    try:
        d = sim.describe_parameter("command_timeout")
        assert d.floating_point_range[0].to_value == 60.0 and d.read_only and d.description
        assert sim.get_parameter("command_timeout").value == 0.2
        assert sim.get_parameter("command_loss_hold").value == 0.0
        assert sim.get_parameter("command_loss_action").value == "hover"
        assert not sim.set_parameters([Parameter("command_timeout", value=1.0)])[0].successful
    finally:
        sim.destroy_node()


def test_a_sigstopped_controller_process_is_a_stall_and_the_hover_until_it_continues(ros_context):
    """The real injection: controller_node in a child process, SIGSTOPped in a realtime run
    until the simulator reports the hover action, then SIGCONTed: its commands end the
    stall, counted once. Every wait has a deadline; the child is killed whatever happens."""
    import os
    import signal
    import subprocess
    import sys

    from conftest import CONFIG_DIR as CFG_DIR
    from proc_helpers import clean_env, kill_all

    ov = config_overrides(
        "hover", mode="realtime", command_timeout=0.2, command_loss_hold=0.1, diagnostics_rate=20.0
    )
    sim = SimNode(context=ros_context, parameter_overrides=ov)
    h = Harness(ros_context, sim)
    child = subprocess.Popen(
        [sys.executable, "-m", "quad_mrp_control.nodes.controller_node", "--ros-args",
         "--params-file", str(CFG_DIR / "hover.yaml"), "-p", "use_sim_time:=true"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=clean_env(ROS_DOMAIN_ID=os.environ["ROS_DOMAIN_ID"]),
    )  # fmt: skip
    w = sim.stepper.watch
    try:
        assert h.spin_until(lambda: sim.latency.n >= 100, timeout=60.0), sim.stats()
        assert w.stalls == 0 and w.action == "none"
        os.kill(child.pid, signal.SIGSTOP)
        assert h.spin_until(lambda: w.action == "hover", timeout=30.0), sim.stats()
        st = sim.stats()
        assert st["command_stalls"] == 1 and st["loss_action"] == "hover", st
        os.kill(child.pid, signal.SIGCONT)
        assert h.spin_until(lambda: w.action == "none", timeout=30.0), sim.stats()
        st = sim.stats()
        assert st["command_stalls"] == 1 and st["command_stall_max_s"] > 0.3, st
        assert st["command_stall_log"].count("; ") == 0 and st["command_stall_log"].endswith(", hover"), st
    finally:
        try:
            os.kill(child.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
        child.terminate()
        try:
            child.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            kill_all([child.pid])
            child.wait(timeout=5.0)
        h.close()
