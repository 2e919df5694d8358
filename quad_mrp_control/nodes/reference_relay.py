"""reference_relay: takes references in, in a process of its own, and forwards what may reach
the controller.

    ros2 run quad_mrp_control reference_relay
    ros2 run quad_mrp_control controller_node --ros-args --params-file F -r reference:=reference_relay/reference

Subscribes ``reference`` (trajectory_msgs/MultiDOFJointTrajectory, reliable,
``reference_durability``) as serialized bytes, and forwards each message, byte for byte, on
``~/reference`` (same type and QoS, depth 10) when it is at most ``max_reference_bytes``
long, decodes, and is in ``world_frame``; otherwise it is dropped, counted by the field it
fails (``rejected.points`` for the size, as the controller counts it) and logged (throttled)
naming the size or the field and the value.

Why a process: a message is delivered, reassembled and copied by the middleware of the
participant that subscribes to it before any callback can look at its length. A 184 MB
reference (1e6 points) to the controller stalled its odometry for 0.5-2 s in the transport,
whatever the controller did with it afterwards; here it stalls this process only, and the
controller's participant never sees it. The controller still checks what it is given (its
envelope, its own ``max_reference_bytes``); the launcher starts this relay and remaps the
controller's ``reference`` to ``reference_relay/reference``.

Status on ``/diagnostics`` (``<node>: relay``, wall-clock timer): messages forwarded and
rejected, the largest message seen.
"""

from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.law.controller import InputError
from ..core.reference.reference_buffer import ReferenceError
from ..ros import convert
from ..ros.cdr_trajectory import bytes_for_points, peek_stamp_sec
from ..ros.events import quiet_publisher
from ..ros.params import declare_own
from ..ros.run import StartupError, run_node
from ..ros.throttle import WarnThrottle

# name: (default, description); the names are the controller's, which documents them too
NODE_PARAMETERS = {
    "max_reference_bytes": (bytes_for_points(20000), "larger reference messages are dropped before decoding"),
    "reference_durability": ("transient_local", "QoS of the reference topics: transient_local | volatile"),
    "world_frame": ("world", "frame_id a reference must have (world ENU)"),
    "diagnostics_rate": (1.0, "Hz of /diagnostics (wall time)"),
}


class ReferenceRelay(Node):
    def __init__(self, **node_kwargs):
        super().__init__("reference_relay", **node_kwargs)
        from ..core.config import ConfigError

        try:
            for name, (default, text) in NODE_PARAMETERS.items():
                declare_own(self, name, default, text)
        except ConfigError as e:
            raise StartupError(f"parameter {e}") from None
        p = {k: self.get_parameter(k).value for k in NODE_PARAMETERS}
        self.cap = int(p["max_reference_bytes"])
        if self.cap < 1:
            raise StartupError(f"parameter 'max_reference_bytes' = {self.cap}: must be ≥ 1")
        dur = p["reference_durability"]
        if dur not in ("transient_local", "volatile"):
            raise StartupError(
                f"parameter 'reference_durability' = {dur!r}: must be transient_local|volatile"
            )
        if not p["diagnostics_rate"] > 0:
            raise StartupError(f"parameter 'diagnostics_rate' = {p['diagnostics_rate']!r}: must be > 0")
        self.world = p["world_frame"]
        durability = (
            DurabilityPolicy.TRANSIENT_LOCAL if dur == "transient_local" else DurabilityPolicy.VOLATILE
        )
        qos_in = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=durability)
        qos_out = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=durability)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, "~/reference", qos_out)
        self.create_subscription(MultiDOFJointTrajectory, "reference", self.on_reference, qos_in, raw=True)
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        self.create_timer(
            1.0 / p["diagnostics_rate"],
            self._publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.warn = WarnThrottle(self.get_logger(), prefix="dropped ")
        self.forwarded = 0
        self.rejected: dict[str, int] = {}
        self.largest = 0
        self.get_logger().info(
            f"relaying reference -> {self.pub.topic_name} (at most {self.cap} bytes, frame '{self.world}')"
        )

    def check(self, data) -> str | None:
        """Why ``data`` (a serialized reference) may not reach the controller, or None:
        over the byte cap (before anything decodes it), not decodable, not in the world
        frame, or empty (the controller's own rules, ros/convert.py)."""
        if len(data) > self.cap:
            return (
                f"points: message of {len(data)} bytes exceeds max_reference_bytes = {self.cap} "
                f"({len(data) // 184} points or so)"
            )
        try:
            sec = peek_stamp_sec(data)
            convert.trajectory_arrays_to_points(convert.trajectory_arrays(data), self.world, int(sec or 0))
        except (ReferenceError, InputError) as e:
            return f"{getattr(e, 'field', '') or 'message'}: {e}"
        return None

    def on_reference(self, data) -> None:
        self.largest = max(self.largest, len(data))
        why = self.check(data)
        if why is None:
            self.pub.publish(bytes(data))
            self.forwarded += 1
            return
        field = why.split(":", 1)[0]
        self.rejected[field] = self.rejected.get(field, 0) + 1
        self.warn.warn(f"reference.{field}", f"reference: {why}")

    def status(self) -> DiagnosticStatus:
        rejected = sum(self.rejected.values())
        values = {
            "forwarded": self.forwarded,
            "rejected_total": rejected,
            "largest_bytes": self.largest,
            "max_reference_bytes": self.cap,
            **{f"rejected.reference.{k}": n for k, n in sorted(self.rejected.items())},
        }
        level = DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK
        msg = f"{self.forwarded} forwarded, {rejected} dropped"
        return convert.diagnostic_status(f"{self.get_fully_qualified_name()}: relay", "", level, msg, values)

    def _publish_diagnostics(self) -> None:
        self.pub_diag.publish(convert.diagnostic_array(self.get_clock().now().to_msg(), self.status()))


def main(args=None) -> int:
    return run_node(ReferenceRelay, "reference_relay", args)


if __name__ == "__main__":
    sys.exit(main())
