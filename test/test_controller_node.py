"""In-process tests of controller_node: real DDS topics and services, no launch_testing.

Each test builds a :class:`ControllerNode` (parameter overrides from
``config/*.yaml``) and a test node in the ``ros_context`` of conftest.py,
spins both in one SingleThreadedExecutor and waits on conditions with a wall
timeout. The controller runs on simulated time (``use_sim_time``) driven by
``/clock`` messages published here: the clock stays put unless a test moves
it, so the failsafe engages only where a test advances the time, and the
failsafe timing is exact. Odometry stamps are set explicitly.

Expected commands come from the core (``TrackingController``) fed with the
same states and references, so the node is checked for conversion, frames,
timing and mode logic, not for the control law again.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from conftest import CONFIG_DIR, config_overrides
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_mrp_control import diagnostics
from quad_mrp_control.core import Reference, TrackingController, VehicleState, load_config, make_trajectory
from quad_mrp_control.core.law.rotation import euler_zyx_to_rot, quat_to_rot, rot_to_quat, rot_x, rot_z
from quad_mrp_control.core.reference.reference_buffer import ReferenceBuffer
from quad_mrp_control.nodes.controller_node import ControllerNode
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.run import StartupError

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

T0 = 100  # s: the simulated clock starts here (the node's epoch)
WAIT = 10.0  # s: generous wall timeout of every wait (loaded 2-core CI machines)
HOVER = load_config(CONFIG_DIR / "hover.yaml")
MG = HOVER.vehicle.mass * HOVER.vehicle.gravity
P_HOVER = np.asarray(HOVER.trajectory.position, float)
Z3 = np.zeros(3)
I3 = np.eye(3)


# -- helpers -------------------------------------------------------------------------
def stamp(t: float) -> Time:
    return convert.sec_to_stamp(t)


def stamp_key(s) -> tuple:
    return (s.sec, s.nanosec)


def make_odom(t, p, R=I3, v_body=Z3, w_body=Z3, frame="world", child="base_link", quat_wxyz=None) -> Odometry:
    """An Odometry built field by field: twist given in the body frame."""
    m = Odometry()
    m.header.stamp, m.header.frame_id, m.child_frame_id = stamp(t), frame, child
    pp = m.pose.pose
    pp.position.x, pp.position.y, pp.position.z = (float(x) for x in p)
    q = rot_to_quat(R) if quat_wxyz is None else quat_wxyz
    pp.orientation.w, pp.orientation.x, pp.orientation.y, pp.orientation.z = (float(x) for x in q)
    tw = m.twist.twist
    tw.linear.x, tw.linear.y, tw.linear.z = (float(x) for x in v_body)
    tw.angular.x, tw.angular.y, tw.angular.z = (float(x) for x in w_body)
    return m


def hover_reference_msg(cfg=HOVER, frame="world") -> MultiDOFJointTrajectory:
    """The configured hover point as a one-point reference at T0."""
    return convert.references_to_trajectory(
        Time(sec=T0), float(T0), [float(T0)], [make_trajectory(cfg).sample(0.0)], frame, "base_link"
    )


def overrides(name="hover", **extra):
    extra.setdefault("use_sim_time", True)
    # these tests keep the clock still and stamp odometry up to 3 s ahead of it, and take
    # seconds of wall time between odometry: wide stamp lead, no wall-clock failsafe
    extra.setdefault("max_stamp_lead", 5.0)
    extra.setdefault("wall_timeout", 60.0)
    return config_overrides(name, **extra)


def finite_command(w: WrenchStamped) -> bool:
    f, t = w.wrench.force, w.wrench.torque
    return all(math.isfinite(x) for x in (f.x, f.y, f.z, t.x, t.y, t.z))


def wrench_values(w: WrenchStamped):
    f, t = w.wrench.force, w.wrench.torque
    return np.array([f.x, f.y, f.z]), np.array([t.x, t.y, t.z])


class Harness:
    """A ControllerNode, a test node with the topics around it, and one executor."""

    def __init__(self, ctx, params, clock=True, **node_kwargs):
        self.ctx = ctx
        self.node = ControllerNode(context=ctx, parameter_overrides=params, **node_kwargs)
        self.io = rclpy.create_node("controller_node_test_io", context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.io)
        io = self.io
        self.pub_odom = io.create_publisher(Odometry, "odom", 10)  # reliable
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub_ref = io.create_publisher(MultiDOFJointTrajectory, "reference", latched)
        self.pub_clock = io.create_publisher(Clock, "/clock", 10) if clock else None
        self.wrenches: list[WrenchStamped] = []
        self.rotors: list[JointState] = []
        self.diags: list[DiagnosticStatus] = []
        self.modes: list[str] = []
        self._subs = [
            io.create_subscription(WrenchStamped, "cmd_wrench", self.wrenches.append, 100),
            io.create_subscription(JointState, "cmd_rotor_thrusts", self.rotors.append, 100),
            io.create_subscription(
                DiagnosticArray, "/diagnostics", lambda m: self.diags.extend(m.status), 100
            ),
            io.create_subscription(
                String,
                "controller_node/mode",
                lambda m: self.modes.append(m.data),
                QoSProfile(
                    depth=20,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                ),
            ),
        ]
        self._wait_matched()

    def close(self):
        self.ex.shutdown(timeout_sec=1.0)
        self.io.destroy_node()
        self.node.destroy_node()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- spinning ----------------------------------------------------------------------
    def spin_until(self, cond, timeout=WAIT) -> bool:
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                return cond()
            self.ex.spin_once(timeout_sec=0.005)
        return True

    def wait(self, cond, what: str, timeout=WAIT):
        assert self.spin_until(cond, timeout), f"timed out ({timeout} s) waiting for {what}"

    def _wait_matched(self):
        pubs = [self.pub_odom, self.pub_ref] + ([self.pub_clock] if self.pub_clock else [])
        node_pubs = [self.node.pub_wrench, self.node.pub_rotors, self.node.pub_diag, self.node.pub_mode]
        self.wait(
            lambda: (
                all(p.get_subscription_count() > 0 for p in pubs + node_pubs)
                and all(s.get_publisher_count() > 0 for s in self._subs)
            ),
            "discovery",
        )

    # -- time ----------------------------------------------------------------------------
    def set_clock(self, t: float):
        """Publish /clock = t and wait until the controller's clock reads it."""
        ns = int(round(t * 1e9))
        msg = Clock(clock=stamp(t))
        self.pub_clock.publish(msg)
        last = time.monotonic()

        def reached():
            nonlocal last
            if time.monotonic() - last > 0.5:  # /clock is best effort on the node side
                self.pub_clock.publish(msg)
                last = time.monotonic()
            return self.node.get_clock().now().nanoseconds == ns

        self.wait(reached, f"the node clock at {t}")

    # -- inputs ----------------------------------------------------------------------------
    def command_for(self, st) -> tuple[WrenchStamped, JointState] | None:
        k = stamp_key(st)
        w = next((m for m in self.wrenches if stamp_key(m.header.stamp) == k), None)
        r = next((m for m in self.rotors if stamp_key(m.header.stamp) == k), None)
        return None if w is None or r is None else (w, r)

    def _publish_odom_until(self, msg: Odometry, cond, what: str) -> None:
        """Publish ``msg`` and wait for ``cond``. The controller's odom subscription is best
        effort: resend every second until it holds (a repeat of a processed stamp is only
        counted as a duplicate)."""
        self.pub_odom.publish(msg)
        last = time.monotonic()

        def done():
            nonlocal last
            if time.monotonic() - last > 1.0:
                self.pub_odom.publish(msg)
                last = time.monotonic()
            return cond()

        self.wait(done, what)

    def send_odom(self, msg: Odometry) -> tuple[WrenchStamped, JointState]:
        """Publish good odometry; return the (wrench, rotors) commands stamped with it."""
        self._publish_odom_until(
            msg,
            lambda: self.command_for(msg.header.stamp) is not None,
            f"the command answering odometry at {stamp_key(msg.header.stamp)}",
        )
        return self.command_for(msg.header.stamp)

    def track_hover(self):
        """The clock at T0, the hover reference, one odometry at it: the node tracks."""
        self.set_clock(T0)
        self.send_reference(hover_reference_msg())
        return self.send_odom(make_odom(T0, P_HOVER))

    def send_bad_odom(self, msg: Odometry, key: str):
        """Publish odometry that must be rejected under ``key``; wait until it is counted."""
        before = self.node.sup.rejected[key]
        self._publish_odom_until(
            msg, lambda: self.node.sup.rejected[key] > before, f"odometry rejected as {key}"
        )
        assert self.node.sup.rejected[key] == before + 1

    def send_reference(self, msg: MultiDOFJointTrajectory, accepted=None, rejected_key=None):
        """Publish a reference (latched, reliable) and wait until it is buffered or rejected."""
        sup = self.node.sup
        before = sup.rejected[rejected_key] if rejected_key else None
        span = sup.buffer.span()
        self.pub_ref.publish(msg)
        if rejected_key:
            self.wait(lambda: sup.rejected[rejected_key] > before, f"reference rejected as {rejected_key}")
            assert sup.rejected[rejected_key] == before + 1
        else:
            self.wait(lambda: sup.buffer.span() != span, "the reference buffered")

    def call(self, srv_type, name: str, request):
        client = self.io.create_client(srv_type, name)
        try:
            self.wait(client.service_is_ready, f"service {name}")
            future = client.call_async(request)
            self.wait(future.done, f"the answer of {name}")
            return future.result()
        finally:
            self.io.destroy_client(client)


@pytest.fixture
def harness(ros_context, request):
    made = []

    def make(params, **kw):
        h = Harness(ros_context, params, **kw)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def core_command(ctrl: TrackingController, t, p, v_world, R, w_body, ref: Reference):
    return ctrl.update(
        t,
        VehicleState(
            np.asarray(p, float), np.asarray(v_world, float), np.asarray(R, float), np.asarray(w_body, float)
        ),
        ref,
    )


def assert_matches_core(wrench, rotors, cmd, atol=1e-9):
    f, tq = wrench_values(wrench)
    np.testing.assert_allclose(f, [0.0, 0.0, cmd.thrust], rtol=1e-9, atol=atol)
    np.testing.assert_allclose(tq, cmd.torque, rtol=1e-9, atol=atol)
    np.testing.assert_allclose(rotors.effort, cmd.rotor_thrusts, rtol=1e-9, atol=atol)


def hold_ref(p, yaw) -> Reference:
    return Reference(np.asarray(p, float), Z3, Z3, Z3, Z3, rot_z(yaw), Z3, Z3)


# -- 1 -----------------------------------------------------------------------------------
def test_hover_thrust_is_mg_with_zero_torque_and_answers_the_odometry_stamp(harness):
    h = harness(overrides("hover"))
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    odom = make_odom(T0 + 0.25, P_HOVER)
    w, r = h.send_odom(odom)
    assert h.node.sup.mode == "tracking"
    assert w.header.frame_id == "base_link" and r.header.frame_id == "base_link"
    assert stamp_key(w.header.stamp) == stamp_key(odom.header.stamp) == stamp_key(r.header.stamp)
    f, tq = wrench_values(w)
    assert f[2] == pytest.approx(MG, rel=1e-6)
    assert f[0] == 0.0 and f[1] == 0.0
    np.testing.assert_allclose(tq, Z3, atol=1e-9)
    assert list(r.name) == convert.ROTOR_NAMES
    np.testing.assert_allclose(r.effort, [MG / 4] * 4, rtol=1e-6)
    h.wait(lambda: h.modes and h.modes[-1] == "tracking", "mode 'tracking' on ~/mode")


# -- 2 -----------------------------------------------------------------------------------
def test_body_frame_twist_is_rotated_to_the_world_like_the_core_expects(harness):
    h = harness(overrides("hover"))
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    traj = make_trajectory(HOVER)
    core = TrackingController(HOVER)
    v_world = np.array([1.0, 0.0, 0.0])
    cases = [  # (t, position, R, body rates)
        (0.10, P_HOVER + [0.1, -0.2, 0.05], rot_z(math.pi / 2), np.array([0.0, 0.0, 0.3])),
        (0.12, P_HOVER + [0.12, -0.2, 0.05], euler_zyx_to_rot(0.35, -0.25, 2.0), np.array([0.2, -0.1, 0.4])),
        (0.14, P_HOVER + [0.14, -0.2, 0.05], euler_zyx_to_rot(-0.5, 0.3, -1.2), np.array([-0.3, 0.2, 0.1])),
    ]
    for i, (t, p, R, wb) in enumerate(cases):
        q = rot_to_quat(R)
        R = quat_to_rot(q)  # the rotation the node decodes
        v_body = R.T @ v_world
        if i == 0:  # yawed 90°: world +x is body -y
            np.testing.assert_allclose(v_body, [0.0, -1.0, 0.0], atol=1e-12)
        w, r = h.send_odom(make_odom(T0 + t, p, R, v_body, wb, quat_wxyz=q))
        expected = core_command(core, t, p, v_world, R, wb, traj.sample(t))
        assert_matches_core(w, r, expected)
        # the test can tell: reading the body twist as a world velocity gives another thrust
        wrong = core_command(TrackingController(HOVER), t, p, v_body, R, wb, traj.sample(t))
        assert abs(wrong.thrust - expected.thrust) > 1e-3 or i > 0
    assert h.node.sup.mode == "tracking"
    # the conversion helper agrees with the hand-built message
    m = convert.state_to_odometry(stamp(T0), P_HOVER, v_world, rot_z(math.pi / 2), Z3, "world", "base_link")
    lin = m.twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], [0.0, -1.0, 0.0], atol=1e-12)


# -- 3 -----------------------------------------------------------------------------------
def test_hold_before_reference_keeps_the_first_position_and_yaw(harness):
    """Wiring: the quaternion's yaw reaches the hold (the decisions: test_supervisor.py)."""
    h = harness(overrides("hover"))
    h.set_clock(T0)
    p0, yaw0 = np.array([0.3, -0.2, 1.0]), 0.6
    R0 = quat_to_rot(rot_to_quat(rot_z(yaw0)))
    w, r = h.send_odom(make_odom(T0 + 0.5, p0, R0))
    sup = h.node.sup
    assert sup.mode == "hold"
    np.testing.assert_allclose(sup._hold.position, p0)
    assert sup._hold.yaw == pytest.approx(yaw0, abs=1e-12)
    f, tq = wrench_values(w)
    assert f[2] == pytest.approx(MG, rel=1e-6)
    np.testing.assert_allclose(tq, Z3, atol=1e-9)
    np.testing.assert_allclose(r.effort, [MG / 4] * 4, rtol=1e-6)
    h.wait(lambda: h.modes and h.modes[-1] == "hold", "mode 'hold' on ~/mode")


# -- 4 -----------------------------------------------------------------------------------
def test_odometry_timeout_engages_hover_failsafe_then_cut_then_recovers(harness):
    """Wiring: the node's timer publishes the Supervisor's failsafe commands on both topics at
    their stamps, says ERROR on /diagnostics and the mode on ~/mode (the decisions and their
    timing: test_supervisor.py)."""
    h = harness(overrides("hover", odom_timeout=0.2, cut_timeout=0.3, diagnostics_rate=20.0))
    sup = h.node.sup
    h.track_hover()
    n0 = len(h.wrenches)
    h.set_clock(T0 + 0.21)
    h.wait(lambda: sup.mode == "failsafe_hover" and len(h.wrenches) > n0, "failsafe_hover")
    w = h.wrenches[n0]
    f, tq = wrench_values(w)
    assert f[2] == pytest.approx(MG, rel=1e-12)
    np.testing.assert_array_equal(tq, Z3)
    assert stamp_key(w.header.stamp) == stamp_key(stamp(T0 + 0.21))
    h.wait(lambda: len(h.rotors) > n0, "rotor thrusts of the failsafe")
    np.testing.assert_allclose(h.rotors[n0].effort, [MG / 4] * 4, rtol=1e-9)
    n1 = len(h.wrenches)
    h.set_clock(T0 + 0.56)
    h.wait(
        lambda: (
            sup.mode == "failsafe_cut" and len(h.wrenches) > n1 and wrench_values(h.wrenches[-1])[0][2] == 0.0
        ),
        "failsafe_cut",
    )
    h.wait(lambda: len(h.rotors) >= len(h.wrenches), "rotor thrusts of the cut")
    assert list(h.rotors[-1].effort) == [0.0] * 4
    h.set_clock(T0 + 0.63)
    h.wait(
        lambda: any(
            s.level == DiagnosticStatus.ERROR and s.message.startswith("failsafe_cut") for s in h.diags
        ),
        "an ERROR diagnostic naming failsafe_cut",
    )
    err = next(s for s in h.diags if s.level == DiagnosticStatus.ERROR)
    assert diagnostics.parse_values(err.values)["mode"].startswith("failsafe")
    h.wait(lambda: "failsafe_hover" in h.modes and "failsafe_cut" in h.modes, "failsafe modes on ~/mode")
    w, r = h.send_odom(make_odom(T0 + 0.7, P_HOVER))
    assert sup.mode == "tracking" and wrench_values(w)[0][2] == pytest.approx(MG, rel=1e-6)
    h.wait(lambda: h.modes[-1] == "tracking", "mode 'tracking' again on ~/mode")
    h.set_clock(T0 + 0.75)
    h.wait(lambda: h.diags[-1].level == DiagnosticStatus.OK, "an OK diagnostic after recovery")


# -- 5 -----------------------------------------------------------------------------------
def test_bad_inputs_are_rejected_counted_and_never_commanded(harness):
    h = harness(overrides("hover"))
    sup = h.node.sup
    h.set_clock(T0)  # the clock stays: no failsafe in this test
    good = [h.send_odom(make_odom(T0 + 0.10, P_HOVER))[0]]
    assert sup.mode == "hold"
    nan, inf = float("nan"), float("inf")
    bad_odom = [
        ("odom.pose.pose.position", make_odom(T0 + 0.11, [0.0, nan, 1.5])),
        ("odom.twist.twist.linear", make_odom(T0 + 0.12, P_HOVER, v_body=[inf, 0.0, 0.0])),
        ("odom.pose.pose.orientation", make_odom(T0 + 0.13, P_HOVER, quat_wxyz=[0.0, 0.0, 0.0, 0.0])),
        ("odom.pose.pose.orientation", make_odom(T0 + 0.14, P_HOVER, quat_wxyz=[1.1, 0.0, 0.0, 0.0])),
        ("odom.header.frame_id", make_odom(T0 + 0.15, P_HOVER, frame="map")),
        ("odom.child_frame_id", make_odom(T0 + 0.16, P_HOVER, child="base_footprint")),
        ("odom.header.stamp", make_odom(T0 + 0.05, P_HOVER)),  # before the last (0.10)
    ]
    expected = {}
    for key, msg in bad_odom:
        h.send_bad_odom(msg, key)
        expected[key] = expected.get(key, 0) + 1
    good.append(h.send_odom(make_odom(T0 + 0.20, P_HOVER))[0])  # still working
    # a repeated stamp is a duplicate: counted apart, no command
    dup0 = sup.duplicates
    h.pub_odom.publish(make_odom(T0 + 0.20, P_HOVER))
    h.wait(lambda: sup.duplicates > dup0, "the duplicate counted")
    good.append(h.send_odom(make_odom(T0 + 0.30, P_HOVER))[0])
    assert {k: sup.rejected[k] for k in expected} == expected
    # only the good odometry was answered, each once
    assert [stamp_key(w.header.stamp) for w in h.wrenches] == [stamp_key(w.header.stamp) for w in good]

    # references: NaN, upside-down Rr, acceleration outside the (hover: zero) envelope, frame
    traj = make_trajectory(HOVER)
    r0 = traj.sample(0.0)
    t_ref = [T0 + 0.0, T0 + 0.5]
    ok = Reference(r0.position, Z3, Z3, Z3, Z3, r0.rotation, Z3, Z3)

    def ref_msg(refs, frame="world"):
        return convert.references_to_trajectory(Time(sec=T0), float(T0), t_ref, refs, frame, "base_link")

    nan_p = Reference(np.array([nan, 0.0, 1.5]), Z3, Z3, Z3, Z3, r0.rotation, Z3, Z3)
    flipped = Reference(r0.position, Z3, Z3, Z3, Z3, rot_x(math.pi), Z3, Z3)
    accel = Reference(r0.position, Z3, np.array([0.5, 0.0, 0.0]), Z3, Z3, r0.rotation, Z3, Z3)
    bad_refs = [
        ("reference.position", ref_msg([ok, nan_p])),
        ("reference.rotation", ref_msg([flipped, ok])),
        ("reference.acceleration", ref_msg([ok, accel])),
        ("reference.header.frame_id", ref_msg([ok, ok], frame="map")),
    ]
    for key, msg in bad_refs:
        h.send_reference(msg, rejected_key=key)
        assert sup.buffer.empty()
        expected[key] = expected.get(key, 0) + 1
    good.append(h.send_odom(make_odom(T0 + 0.40, P_HOVER))[0])
    assert sup.mode == "hold"  # nothing was buffered
    h.send_reference(ref_msg([ok, ok]))
    good.append(h.send_odom(make_odom(T0 + 0.50, P_HOVER))[0])
    assert sup.mode == "tracking"
    assert {k: v for k, v in sup.rejected.items() if k.startswith(("odom.", "reference."))} == expected
    assert [stamp_key(w.header.stamp) for w in h.wrenches] == [stamp_key(w.header.stamp) for w in good]
    assert all(finite_command(w) for w in h.wrenches)
    assert all(all(math.isfinite(x) for x in r.effort) for r in h.rotors)
    assert wrench_values(h.wrenches[-1])[0][2] == pytest.approx(MG, rel=1e-6)


# -- 6 -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "extra, condition",
    [
        ({"vehicle.torque_max": [0.01, 0.01, 0.01]}, "51a"),
        ({"controller.M_eps": 0.01}, "eps_capacity"),
    ],
)
def test_uncertified_parameters_are_refused_at_start(ros_context, harness, extra, condition):
    with pytest.raises(StartupError) as e:
        ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover", **extra))
    text = str(e.value)
    assert "not certified" in text and f"({condition})" in text and "allow_uncertified" in text
    h = harness(
        config_overrides("hover", allow_uncertified=True, diagnostics_rate=20.0, **extra), clock=False
    )  # wall time: diagnostics at 20 Hz
    assert not h.node.sup.certificate.certified
    h.wait(lambda: bool(h.diags), "diagnostics")
    s = h.diags[-1]
    assert s.level == DiagnosticStatus.WARN and "UNCERTIFIED" in s.message
    assert diagnostics.parse_values(s.values)["certified"] is False


@pytest.mark.parametrize(
    "extra, key",
    [
        ({"controller.k_p": "fast"}, "controller.k_p"),
        ({"controller.M_v": 0.5}, "controller.M_v"),
        ({"failsafe": "panic"}, "failsafe"),
        ({"odom_timeout": 1e300}, "'odom_timeout' = 1e+300"),
        ({"cut_timeout": 1e300}, "'cut_timeout' = 1e+300"),
        ({"envelope_tolerance": 1e300}, "'envelope_tolerance' = 1e+300"),
        ({"max_stamp_lead": 60.0}, "'max_stamp_lead' = 60.0"),
        ({"resync_count": 0}, "'resync_count' = 0"),
    ],
)
def test_bad_parameter_values_are_refused_at_start_naming_the_key(ros_context, extra, key):
    with pytest.raises(StartupError) as e:
        ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover", **extra))
    assert key in str(e.value)


# -- 7 -----------------------------------------------------------------------------------
def test_runtime_parameter_changes_are_recertified(ros_context):
    node = ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover"))
    try:
        sup = node.sup
        [res] = node.set_parameters([Parameter("controller.k_p", value=0.8)])
        assert res.successful, res.reason
        # accepted and staged; the control thread swaps it in before its next step (the tick)
        assert sup.staged and sup.cfg.controller.k_p != 0.8
        node._on_tick()
        assert not sup.staged
        assert sup.cfg.controller.k_p == 0.8 and sup.ctrl.cfg.controller.k_p == 0.8
        assert node.get_parameter("controller.k_p").value == 0.8
        tq = tuple(sup.cfg.vehicle.torque_max)
        cfg_before = sup.cfg

        [res] = node.set_parameters([Parameter("vehicle.torque_max", value=[0.01, 0.01, 0.01])])
        assert not res.successful
        assert "not certified" in res.reason and "(51a)" in res.reason
        assert sup.cfg is cfg_before and tuple(sup.cfg.vehicle.torque_max) == tq
        assert tuple(node.get_parameter("vehicle.torque_max").value) == tq

        [res] = node.set_parameters([Parameter("controller.M_v", value=0.5)])  # below M_p = 1
        assert not res.successful and "controller.M_v" in res.reason
        assert sup.cfg is cfg_before and node.get_parameter("controller.M_v").value == 4.0

        [res] = node.set_parameters([Parameter("odom_timeout", value=-1.0)])
        assert not res.successful and "odom_timeout" in res.reason
        assert sup.params.odom_timeout == 0.2

        [res] = node.set_parameters([Parameter("odom_timeout", value=0.3)])
        node._on_tick()
        assert res.successful and sup.params.odom_timeout == 0.3
        assert sup.cfg is cfg_before  # no config key: not reconfigured
    finally:
        node.destroy_node()


# -- 8 -----------------------------------------------------------------------------------
def test_flip_service_runs_a_flip_then_returns_to_hold_and_is_refused_disarmed(harness):
    """Wiring of ~/flip: the Supervisor's answers reach the caller, its mode ~/mode, and a
    parameter change re-reads the flip duration (the flip itself: test_supervisor.py)."""
    # hover.yaml's Λω (6.7 rad/s) is below the peak rate of a 1 s flip (11.8 rad/s)
    h = harness(overrides("hover", **{"simulation.flip_duration": 1.0}))
    sup = h.node.sup
    h.set_clock(T0)
    h.send_odom(make_odom(T0 + 0.0, P_HOVER))
    res = h.call(Trigger, "controller_node/flip", Trigger.Request())
    assert not res.success and "Λω" in res.message
    [p] = h.node.set_parameters([Parameter("simulation.flip_duration", value=2.0)])
    assert p.successful, p.reason
    res = h.call(Trigger, "controller_node/flip", Trigger.Request())
    assert res.success, res.message
    res2 = h.call(Trigger, "controller_node/flip", Trigger.Request())
    assert not res2.success and "already" in res2.message
    w, r = h.send_odom(make_odom(T0 + 0.05, P_HOVER))
    assert sup.mode == "flip" and finite_command(w)
    h.wait(lambda: h.modes[-2:] == ["hold", "flip"], "hold, flip on ~/mode")
    assert h.call(SetBool, "controller_node/enable", SetBool.Request(data=False)).success
    res = h.call(Trigger, "controller_node/flip", Trigger.Request())
    assert not res.success and "disarmed" in res.message
    w, r = h.send_odom(make_odom(T0 + 3.0, P_HOVER))
    assert sup.mode == "disarmed" and sup.flip is None


# -- 9 -----------------------------------------------------------------------------------
def test_reset_clears_integrals_and_hybrid_state_and_enable_gates_the_thrust(harness):
    """Wiring of ~/reset and ~/enable (the decisions: test_supervisor.py)."""
    h = harness(overrides("hover"))
    sup = h.node.sup
    h.set_clock(T0)
    h.send_odom(make_odom(T0 + 0.00, P_HOVER))
    for k in (1, 2):  # off the held point: ζ integrates from the second step
        h.send_odom(
            make_odom(
                T0 + 0.02 * k, P_HOVER + [0.3, 0.0, -0.2], rot_x(math.radians(60.0)), w_body=[1.0, 0.0, 0.0]
            )
        )
    assert np.abs(sup.ctrl.zeta).max() > 0
    assert h.call(Trigger, "controller_node/reset", Trigger.Request()).success
    assert not sup.ctrl.zeta.any() and not sup.ctrl.eps.any() and sup.ctrl.t_last is None
    p1 = P_HOVER + [0.5, 0.5, 0.0]
    n = len(h.wrenches)
    assert h.call(SetBool, "controller_node/enable", SetBool.Request(data=False)).success
    w, r = h.send_odom(make_odom(T0 + 0.3, p1))
    assert sup.mode == "disarmed" and not any(r.effort)
    assert all(wrench_values(m)[0][2] == 0.0 and not wrench_values(m)[1].any() for m in h.wrenches[n:])
    assert h.call(SetBool, "controller_node/enable", SetBool.Request(data=True)).success
    w, r = h.send_odom(make_odom(T0 + 0.5, p1))
    assert sup.mode == "hold"
    assert wrench_values(w)[0][2] == pytest.approx(MG, rel=1e-6)
    np.testing.assert_allclose(r.effort, [MG / 4] * 4, rtol=1e-6)


def test_disarm_mid_flight_publishes_one_command_per_stamp_and_zero_after_it(harness):
    """As in lockstep: /clock at each odometry's stamp. The disarm must not add a command at
    the stamp just answered (the clock's); the next stamps are answered with zero."""
    h = harness(overrides("hover"))
    sup = h.node.sup
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    dt, sent = 0.01, []
    for k in range(4):
        t = T0 + k * dt
        h.set_clock(t)
        w, _ = h.send_odom(make_odom(t, P_HOVER))
        assert wrench_values(w)[0][2] == pytest.approx(MG, rel=1e-6)
        sent.append(stamp_key(stamp(t)))
    assert sup.mode == "tracking"
    assert h.call(SetBool, "controller_node/enable", SetBool.Request(data=False)).success
    after = []
    for k in range(4, 7):
        t = T0 + k * dt
        h.set_clock(t)
        h.send_odom(make_odom(t, P_HOVER))
        after.append(stamp_key(stamp(t)))
    # every command published before the last answer has arrived (one reliable writer per topic)
    for msgs in (h.wrenches, h.rotors):
        keys = [stamp_key(m.header.stamp) for m in msgs]
        assert len(keys) == len(set(keys)), f"a stamp answered twice: {keys}"
        assert keys == sent + after  # one per odometry, nothing else
    for st in after:
        w, r = h.command_for(Time(sec=st[0], nanosec=st[1]))
        f, tq = wrench_values(w)
        assert not f.any() and not tq.any() and not any(r.effort)
    assert sup.mode == "disarmed" and sup.unanswered == 0
    h.wait(lambda: h.modes and h.modes[-1] == "disarmed", "mode 'disarmed' on ~/mode")


# -- 10 ----------------------------------------------------------------------------------
def test_sampled_paper_trajectory_is_tracked_like_the_core_with_the_same_samples(harness):
    cfg = load_config(CONFIG_DIR / "paper_sim.yaml")
    h = harness(overrides("paper_sim"))
    h.set_clock(T0)
    traj = make_trajectory(cfg)
    taus = np.arange(0, 101) * 0.02  # 2 s at 50 Hz
    msg = convert.references_to_trajectory(
        Time(sec=T0), float(T0), T0 + taus, [traj.sample(float(s)) for s in taus], "world", "base_link"
    )
    h.send_reference(msg)
    assert len(h.node.sup.buffer) == taus.size
    buf = ReferenceBuffer()
    buf.insert(convert.trajectory_to_points(msg, "world", T0))
    core_buf, core_exact = TrackingController(cfg), TrackingController(cfg)
    for k in range(5):
        tau = 0.5 + 0.013 * k  # between knots
        ref = traj.sample(tau)
        p = ref.position + [0.05, -0.03, 0.02]
        v = ref.velocity + [0.01, 0.0, -0.02]
        R = quat_to_rot(rot_to_quat(euler_zyx_to_rot(0.05, -0.04, 0.1)))
        wb = np.array([0.02, -0.01, 0.03])
        w, r = h.send_odom(make_odom(T0 + tau, p, R, R.T @ v, wb))
        assert h.node.sup.mode == "tracking" and h.node.epoch == T0
        assert_matches_core(w, r, core_command(core_buf, tau, p, v, R, wb, buf.sample(tau)), atol=1e-9)
        exact = core_command(core_exact, tau, p, v, R, wb, ref)
        f, tq = wrench_values(w)
        assert f[2] == pytest.approx(exact.thrust, rel=1e-6)
        np.testing.assert_allclose(tq, exact.torque, atol=1e-5)


# -- 11 ----------------------------------------------------------------------------------
def test_a_flip_scheduled_by_flip_start_time_starts_at_that_odometry(harness):
    """Wiring of the flip_start_time parameter, what the launcher sets in lockstep (the
    scheduling: test_supervisor.py)."""
    h = harness(overrides("hover", **{"simulation.flip_duration": 2.0}))
    sup = h.node.sup
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    h.send_odom(make_odom(T0 + 0.0, P_HOVER))
    [p] = h.node.set_parameters([Parameter("flip_start_time", value=T0 + 0.2)])
    assert p.successful, p.reason
    res = h.call(Trigger, "controller_node/flip", Trigger.Request())
    assert res.success and "scheduled at t = 0.200" in res.message, res.message
    modes = []
    for k in (3, 4):
        h.send_odom(make_odom(T0 + 0.05 * k, P_HOVER))
        modes.append(sup.mode)
    assert modes == ["tracking", "flip"] and sup.flip.t0 == pytest.approx(0.2, abs=1e-12)


def test_warm_up_leaves_the_node_as_it_was_and_the_next_command_like_the_core(harness):
    """run_node calls warm_up before spinning: it must not touch the integrators, the
    hybrid state, the counters or the mode, nor publish a command."""
    h = harness(overrides("hover"))
    h.node.warm_up()
    sup = h.node.sup
    assert (sup.mode, h.node.n_odom, h.node.n_cmd, sup.ctrl.t_last, sup.ctrl.hybrid.q_hat) == (
        "waiting",
        0,
        0,
        None,
        None,
    )
    assert not sup.ctrl.zeta.any() and not sup.ctrl.eps.any() and not h.wrenches
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    wrench, rotors = h.send_odom(make_odom(T0, P_HOVER))
    ctrl = TrackingController(sup.cfg)
    cmd = core_command(ctrl, 0.0, P_HOVER, Z3, np.eye(3), Z3, sup.buffer.sample(0.0))
    assert_matches_core(wrench, rotors, cmd)


# -- 12 ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name",
    [
        "odom_timeout",
        "cut_timeout",
        "envelope_tolerance",
        "max_stamp_lead",
        "wall_timeout",
        "max_angular_rate",
        "max_speed",
        "max_position",
        "position_jump_margin",
    ],
)
def test_a_safety_parameter_of_1e300_is_refused_at_run_time_naming_it(ros_context, name):
    node = ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover"))
    try:
        before = getattr(node.sup.params, name)
        [res] = node.set_parameters([Parameter(name, value=1e300)])
        assert not res.successful and name in res.reason and "1e+300" in res.reason, res.reason
        assert getattr(node.sup.params, name) == before == node.get_parameter(name).value
    finally:
        node.destroy_node()


def test_an_out_of_range_parameter_at_start_exits_1():
    from quad_mrp_control.nodes.controller_node import main

    assert (
        main(["--ros-args", "--params-file", str(CONFIG_DIR / "hover.yaml"), "-p", "odom_timeout:=1e300"])
        == 1
    )


def test_future_stamped_and_implausible_odometry_is_rejected_and_the_next_answered(harness):
    h = harness(overrides("hover", max_stamp_lead=0.5))
    sup = h.node.sup
    h.track_hover()
    future = make_odom(T0 + 0.01, P_HOVER)
    future.header.stamp = Time(sec=2_000_000_000)
    h.send_bad_odom(future, "odom.header.stamp")
    h.send_bad_odom(make_odom(T0 + 0.02, P_HOVER, w_body=[100.0, 0.0, 0.0]), "odom.twist.twist.angular")
    h.send_bad_odom(make_odom(T0 + 0.03, P_HOVER, v_body=[1e300, 0.0, 0.0]), "odom.twist.twist.linear")
    h.send_bad_odom(make_odom(T0 + 0.04, [1e300, 0.0, 1.5]), "odom.pose.pose.position")
    w, _ = h.send_odom(make_odom(T0 + 0.05, P_HOVER))  # not "goes backwards"
    assert sup.mode == "tracking" and finite_command(w)
    assert wrench_values(w)[0][2] == pytest.approx(MG, rel=1e-6)
    np.testing.assert_array_equal(sup.ctrl.eps, Z3)  # no spike reached ϵ̃
    h.wait(
        lambda: any(
            "rejected.odom.twist.twist.angular" in diagnostics.parse_values(s.values) for s in h.diags
        ),
        "the rejection counted on /diagnostics",
    )


def test_with_sim_time_and_the_clock_dead_the_node_still_fails_safe_and_says_error(harness):
    h = harness(overrides("hover", wall_timeout=0.3, cut_timeout=0.5, diagnostics_rate=20.0))
    sup = h.node.sup
    h.track_hover()
    n0 = len(h.wrenches)  # /clock and odometry stop here
    h.wait(lambda: sup.mode == "failsafe_hover" and len(h.wrenches) > n0, "failsafe_hover on wall time")
    f, tq = wrench_values(h.wrenches[n0])
    assert f[2] == pytest.approx(MG, rel=1e-12) and not tq.any()
    h.wait(
        lambda: any(s.level == DiagnosticStatus.ERROR and "wall time" in s.message for s in h.diags),
        "an ERROR status naming the wall time",
    )
    h.wait(lambda: sup.mode == "failsafe_cut" and wrench_values(h.wrenches[-1])[0][2] == 0.0, "failsafe_cut")
    keys = [stamp_key(w.header.stamp) for w in h.wrenches]
    assert keys == sorted(set(keys))  # one command per stamp


def test_a_tick_before_the_first_clock_fixes_no_epoch(harness):
    """With use_sim_time the steady tick can fire before the first /clock arrives: the
    node's epoch is then not taken from a clock at 0 (it was, now and then, and every time
    given to the core was off by the clock's start, T0 here)."""
    h = harness(overrides("hover"))
    assert h.node.get_clock().now().nanoseconds == 0
    h.node._on_tick()
    h.node.status()
    assert h.node.epoch is None
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    h.send_odom(make_odom(T0 + 0.01, P_HOVER))
    assert h.node.epoch == T0
