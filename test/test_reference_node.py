"""reference_node: the whole trajectory once, then moving windows cut from its serialized bytes;
its status on /diagnostics says what it sent."""

import numpy as np
import pytest
import rclpy
from conftest import config_overrides
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from node_helpers import Harness
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_mrp_control import diagnostics
from quad_mrp_control.nodes.reference_node import ReferenceNode
from quad_mrp_control.ros import convert

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

STATUS_NAME = "/reference_node: reference"
LATCHED = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def _points(data):
    msg = deserialize_message(data, MultiDOFJointTrajectory)
    return msg, convert.trajectory_to_points(msg, "world")


def test_windows_inside_and_past_the_horizon_hold_the_trajectory_samples(ros_context):
    node = ReferenceNode(
        context=ros_context,
        parameter_overrides=config_overrides("paper_sim", start_time=0.0, horizon=4.0, window_rate=0.0),
    )
    try:
        h = 1.0 / node.p["sample_rate"]
        for tau0, tau1 in ((0.9, 3.0), (2.0, 4.0), (3.5, 6.0), (7.0, 8.0)):  # inside, across, past
            msg, pts = _points(node.publish_span(tau0, tau1))
            k = np.arange(int(np.floor(tau0 / h)), int(np.ceil(tau1 / h)) + 1)
            np.testing.assert_allclose(pts.t, k * h, rtol=0, atol=1e-9)
            assert msg.header.frame_id == "world" and list(msg.joint_names) == ["base_link"]
            for i in (0, len(k) // 2, len(k) - 1):
                r = node.traj.sample(k[i] * h)
                np.testing.assert_allclose(pts.position[i], r.position, rtol=0, atol=1e-12)
                np.testing.assert_allclose(pts.velocity[i], r.velocity, rtol=0, atol=1e-12)
                np.testing.assert_allclose(pts.rotation[i], r.rotation, rtol=0, atol=1e-9)
        assert node.n_published == 5  # the whole one too
    finally:
        node.destroy_node()


# -- /diagnostics ------------------------------------------------------------------------


class _Listener:
    """A node that keeps the reference node's statuses (level, message, parsed values) and,
    if asked, every reference message (serialized) in the order they arrive."""

    def __init__(self, ctx, reference: bool = False):
        self.node = rclpy.create_node("ref_test_listener", context=ctx)
        self.statuses: list[tuple[bytes, str, dict]] = []
        self.references: list[bytes] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)
        if reference:
            self.node.create_subscription(
                MultiDOFJointTrajectory, "reference", self.references.append, LATCHED, raw=True
            )

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name == STATUS_NAME:
                assert st.hardware_id == "base_link"
                vals = diagnostics.parse_values(st.values)
                self.statuses.append((st.level, st.message, vals))

    def status_where(self, h: Harness, cond, timeout: float = 20.0):
        """The first status received from now on whose values satisfy ``cond``."""
        start = len(self.statuses)
        assert h.spin_until(lambda: any(cond(v) for _, _, v in self.statuses[start:]), timeout=timeout), (
            self.statuses[-3:]
        )
        return next(s for s in self.statuses[start:] if cond(s[2]))


def _tau_span(data):
    """(points, τ of the first, τ of the last): trajectory times, from the message's time_from_start."""
    pts = deserialize_message(data, MultiDOFJointTrajectory).points
    tau = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in (pts[0], pts[-1])]
    return len(pts), tau[0], tau[1]


def test_status_reports_the_messages_sent_and_the_points_of_the_last_one(ros_context):
    listener = _Listener(ros_context, reference=True)
    node = ReferenceNode(
        context=ros_context,
        parameter_overrides=config_overrides(
            "paper_sim", start_time=-1.0, horizon=4.0, window=1.0, window_rate=5.0, diagnostics_rate=5.0
        ),
    )
    h = Harness(ros_context, listener.node)
    try:
        # the whole message first (latched), before the node's timers run: every message it
        # publishes afterwards reaches the listener too, so the listener holds all it sent
        assert h.spin_until(lambda: len(listener.references) == 1, timeout=30.0)
        h.add(node)
        level, text, v = listener.status_where(h, lambda v: v["messages_published"] >= 4)
        m = v["messages_published"]
        assert h.spin_until(lambda: len(listener.references) >= m, timeout=20.0)
    finally:
        h.close()
    assert level == DiagnosticStatus.OK and text.startswith("paper: ")
    assert v["trajectory"] == "paper" == node.cfg.trajectory.type
    assert v["windows_published"] == m - 1 and v["windows_past_horizon"] == 0
    assert (v["horizon_s"], v["window_s"], v["window_rate_hz"], v["sample_rate_hz"]) == (4, 1, 5, 50)
    assert v["subscribers"] == 1 and v["callback_errors"] == 0
    assert 0.0 <= v["last_message_age_s"] < 1.0 and v["last_message_time_ns"] > 0
    assert 0.0 < v["trajectory_time_s"] < 20.0
    assert _tau_span(listener.references[0]) == (201, 0.0, 4.0)  # the whole one
    n, tau_first, tau_last = _tau_span(listener.references[m - 1])  # the last one it reported
    assert v["last_points"] == n and n < 201
    np.testing.assert_allclose(v["last_tau_s"], [tau_first, tau_last], rtol=1e-5, atol=1e-9)


def test_windows_past_the_horizon_are_a_warning_on_diagnostics(ros_context):
    listener = _Listener(ros_context)
    node = ReferenceNode(
        context=ros_context,
        parameter_overrides=config_overrides(
            "paper_sim", start_time=-1.0, horizon=1.0, window_rate=0.0, diagnostics_rate=5.0
        ),
    )
    h = Harness(ros_context, listener.node, node)
    try:
        level, text, v = listener.status_where(h, lambda v: True)
        assert level == DiagnosticStatus.OK and v["messages_published"] == 1
        assert v["windows_past_horizon"] == 0 and v["last_points"] == 51
        past = node.publish_span(2.0, 3.0)  # beyond the whole message
        level, text, v = listener.status_where(h, lambda v: v["messages_published"] == 2)
        assert level == DiagnosticStatus.WARN and "past the horizon" in text, text
        assert v["windows_past_horizon"] == 1 and v["windows_published"] == 1
        n, tau_first, tau_last = _tau_span(past)
        assert v["last_points"] == n == 51
        np.testing.assert_allclose(v["last_tau_s"], [tau_first, tau_last], rtol=1e-5, atol=1e-9)
        node.publish_span(0.2, 0.9)  # inside again: OK again
        level, text, v = listener.status_where(h, lambda v: v["messages_published"] == 3)
        assert level == DiagnosticStatus.OK and v["windows_past_horizon"] == 1
        assert v["last_points"] == 36
    finally:
        h.close()
