"""reference_node: publishes the configured trajectory for the controller.

    ros2 run quad_mrp_control reference_node --ros-args --params-file config/paper_sim.yaml

On ``reference`` (trajectory_msgs/MultiDOFJointTrajectory, reliable,
transient-local, depth 1): the whole trajectory sampled at ``sample_rate``
over ``horizon`` seconds once at start, then a moving window of ``window``
seconds every ``1/window_rate`` s while it runs, so that a controller that
starts late still gets the reference (the latest window) and a long run
never runs out. Trajectory time τ = 0 is at ``start_time`` on the node's
clock (sim time with ``use_sim_time``); a negative ``start_time`` means "when
the node starts". The samples come from the core's trajectories
(:func:`quad_mrp_control.core.reference.trajectory.make_trajectory`), exactly.

Status: a DiagnosticArray on ``/diagnostics`` every ``1/diagnostics_rate``
s (wall time, so that it comes while a simulation's clock is stopped), named
``<node>: reference``: the trajectory kind, messages and windows published,
the points and trajectory times of the last message, its node-clock time and
age, the horizon, the subscribers. WARN while the windows run past the
horizon: they are then built point by point instead of cut from the first
message's bytes (far more CPU each, beside the loop).
"""

from __future__ import annotations

import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.reference.trajectory import make_trajectory
from ..ros import convert
from ..ros.cdr_trajectory import TrajectoryWindows
from ..ros.events import quiet_publisher
from ..ros.params import declare_node
from ..ros.run import StartupError, run_node

NODE_PARAMETERS = {
    "sample_rate": (50.0, "Hz of the published samples"),
    "horizon": (-1.0, "s of trajectory in the first, whole message (negative: simulation.duration)"),
    "window": (3.0, "s ahead in each moving-window message"),
    "window_rate": (1.0, "Hz of the moving-window messages (0: none)"),
    "start_time": (0.0, "node-clock time of τ = 0, s (negative: when the node starts)"),
    "world_frame": ("world", "frame_id of the trajectory (world ENU)"),
    "body_frame": ("base_link", "joint name of the trajectory (the body)"),
    "diagnostics_rate": (1.0, "Hz of /diagnostics (wall time)"),
}


class ReferenceNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("reference_node", **node_kwargs)
        self.cfg = declare_node(self, NODE_PARAMETERS)
        self.p = {k: self.get_parameter(k).value for k in NODE_PARAMETERS}
        for k in ("sample_rate", "window", "diagnostics_rate"):
            if not self.p[k] > 0:
                raise StartupError(f"parameter '{k}' = {self.p[k]!r}: must be > 0")
        if not self.p["window_rate"] >= 0:
            raise StartupError(f"parameter 'window_rate' = {self.p['window_rate']!r}: must be >= 0")
        self.traj = make_trajectory(self.cfg)
        st = float(self.p["start_time"])
        self.t0 = st if st >= 0 else self.get_clock().now().nanoseconds * 1e-9
        horizon = float(self.p["horizon"])
        self.horizon = horizon if horizon > 0 else self.cfg.simulation.duration
        qos = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub = self.create_publisher(MultiDOFJointTrajectory, "reference", qos)
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        self.n_published = 0
        self.n_past_horizon = 0  # messages built point by point (beyond the first message)
        self.last = None  # (node-clock ns, points, τ first, τ last, past the horizon)
        self._points: dict = {}  # k -> the point at τ = k/sample_rate
        self._whole: TrajectoryWindows | None = None  # the first message, serialized
        self.publish_span(0.0, self.horizon)
        if self.p["window_rate"] > 0:
            self.create_timer(1.0 / self.p["window_rate"], self._on_window)
        self.create_timer(
            1.0 / self.p["diagnostics_rate"],
            self._publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.get_logger().info(
            f"{self.cfg.trajectory.type} trajectory from t = {self.t0:.3f} s, "
            f"{self.horizon:.1f} s at {self.p['sample_rate']} Hz"
        )

    def publish_span(self, tau0: float, tau1: float) -> bytes:
        """Publish samples at τ = k/sample_rate in [tau0, tau1] (trajectory time); returns
        the serialized message.

        The first (whole) message is built once and kept serialized; a window inside it
        is published as bytes cut from it (:class:`~quad_mrp_control.ros.cdr_trajectory.TrajectoryWindows`),
        one beyond it is built from points made once and shared by the messages that
        hold them (points before the window are forgotten)."""
        h = 1.0 / self.p["sample_rate"]
        k0, k1 = int(np.floor(max(tau0, 0.0) / h)), int(np.ceil(tau1 / h))
        past = False
        if self._whole is not None and k1 < self._whole.n:
            data = self._whole.window(k0, k1)
        else:
            past = self._whole is not None
            for k in [k for k in self._points if k < k0]:
                del self._points[k]
            pts = []
            for k in range(k0, k1 + 1):
                pt = self._points.get(k)
                if pt is None:
                    pt = self._points[k] = convert.reference_point(k * h, self.traj.sample(k * h))
                pts.append(pt)
            data = serialize_message(
                convert.trajectory_message(
                    convert.sec_to_stamp(self.t0), self.p["world_frame"], self.p["body_frame"], pts
                )
            )
            if self._whole is None and k0 == 0:
                self._whole = TrajectoryWindows(data)
                self._points.clear()  # windows inside it are cut from its bytes
        self.pub.publish(data)
        self.n_published += 1
        self.n_past_horizon += past
        self.last = (self.get_clock().now().nanoseconds, k1 - k0 + 1, k0 * h, k1 * h, past)
        return data

    def _on_window(self) -> None:
        tau = self.get_clock().now().nanoseconds * 1e-9 - self.t0
        self.publish_span(tau - 0.1, tau + self.p["window"])

    # -- status -------------------------------------------------------------------------
    def status(self) -> DiagnosticStatus:
        """The reference node's DiagnosticStatus (also published on /diagnostics)."""
        now = self.get_clock().now().nanoseconds
        t_ns, points, tau_first, tau_last, past = self.last
        kind = self.cfg.trajectory.type
        values = {
            "trajectory": kind,
            "messages_published": self.n_published,
            "windows_published": self.n_published - 1,  # after the first, whole message
            "windows_past_horizon": self.n_past_horizon,
            "last_points": points,
            "last_tau_s": [tau_first, tau_last],
            "last_message_time_ns": t_ns,
            "last_message_age_s": (now - t_ns) * 1e-9,
            "trajectory_time_s": now * 1e-9 - self.t0,
            "horizon_s": self.horizon,
            "window_s": self.p["window"],
            "window_rate_hz": self.p["window_rate"],
            "sample_rate_hz": self.p["sample_rate"],
            "subscribers": self.pub.get_subscription_count(),
            "callback_errors": getattr(self, "callback_errors", 0),
        }
        if past:
            level = DiagnosticStatus.WARN
            msg = (
                f"{kind}: window up to τ = {tau_last:.2f} s is past the horizon "
                f"({self.horizon:.2f} s): built point by point"
            )
        else:
            level, msg = DiagnosticStatus.OK, f"{kind}: {self.n_published} messages, τ = {tau_last:.2f} s"
        return convert.diagnostic_status(
            f"{self.get_fully_qualified_name()}: reference", self.p["body_frame"], level, msg, values
        )

    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(convert.diagnostic_array(self.get_clock().now().to_msg(), self.status()))


def main(args=None) -> int:
    return run_node(ReferenceNode, "reference_node", args)


if __name__ == "__main__":
    sys.exit(main())
