"""Messages ↔ core types. Quaternions: ROS (x, y, z, w), core (w, x, y, z).

Conventions of the topics (REP-103: world ENU, body FLU):

* ``odom`` (nav_msgs/Odometry): pose in ``header.frame_id`` (the world),
  twist in ``child_frame_id`` (the body), as nav_msgs defines it.
* ``reference`` (trajectory_msgs/MultiDOFJointTrajectory): one joint (the
  body); per point ``transforms[0]`` = (pd, Rr), ``velocities[0]`` = (ṗd
  world, ωr in the body frame of Rr), ``accelerations[0]`` = (p̈d, ω̇r);
  each point at ``header.stamp + time_from_start``.
* ``cmd_wrench`` (geometry_msgs/WrenchStamped): body frame, ``force.z`` = T.
* ``cmd_rotor_thrusts`` (sensor_msgs/JointState): ``name`` rotor_1..rotor_4
  in the paper's rotor order, ``effort`` = thrust of each rotor in N.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Quaternion,
    QuaternionStamped,
    Transform,
    Twist,
    Vector3,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .. import diagnostics
from ..core.config import MAX_MAGNITUDE
from ..core.law.controller import CheckedState, InputError
from ..core.law.rotation import quat_to_rot, quat_to_rot_many, rot_to_quat
from ..core.reference.reference_buffer import ReferenceError, ReferencePoints
from .cdr_odometry import OdometryFields, decode_odometry, odometry_message_fields
from .cdr_trajectory import TrajectoryArrays, decode_trajectory, trajectory_message_arrays

ROTOR_NAMES = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]


# -- time ------------------------------------------------------------------
def stamp_to_sec(stamp, epoch: int = 0) -> float:
    """Seconds since ``epoch`` (integer seconds), exact to the nanosecond near it.

    The nodes pass their epoch (the first stamp's second) so that the core
    works on small times: float64 Unix time has only 0.24 µs resolution.
    """
    return (stamp.sec - epoch) + 1e-9 * stamp.nanosec


def sec_to_stamp(t: float, epoch: int = 0) -> Time:
    ns = int(round(t * 1e9)) + epoch * 1_000_000_000
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sec_to_duration(t: float) -> Duration:
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# -- small pieces ------------------------------------------------------------
def _xyz(v) -> list:
    return [v.x, v.y, v.z]


def _vec(a) -> Vector3:
    return Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def _quat_wxyz(q) -> list:
    return [q.w, q.x, q.y, q.z]


def _quat_msg(R) -> Quaternion:
    q = rot_to_quat(R)
    return Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))


def fill_vector3(m: Vector3, a) -> Vector3:
    """Set a Vector3 in place (reused messages: no constructor per publish)."""
    m.x, m.y, m.z = float(a[0]), float(a[1]), float(a[2])
    return m


def fill_quaternion(m: Quaternion, R) -> Quaternion:
    """Set a Quaternion in place from a rotation matrix."""
    q = rot_to_quat(R)
    m.w, m.x, m.y, m.z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return m


def vector3_stamped(v, stamp: Time, frame_id: str) -> Vector3Stamped:
    m = Vector3Stamped()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.vector = _vec(v)
    return m


def quaternion_stamped(R, stamp: Time, frame_id: str) -> QuaternionStamped:
    m = QuaternionStamped()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.quaternion = _quat_msg(R)
    return m


# -- odometry ------------------------------------------------------------------
def odometry_fields(msg) -> OdometryFields:
    """The fields the controller reads, from an Odometry or its serialized bytes (decoded
    by :mod:`.cdr_odometry`, with rclpy's deserializer as the fallback)."""
    return _decoded(
        msg,
        decode_odometry,
        Odometry,
        odometry_message_fields,
        lambda e: InputError(f"message of {len(msg)} bytes could not be deserialized ({e})", field="message"),
    )


def _decoded(msg, decode, msg_type, from_message, error):
    """``from_message(msg)`` of a message; of serialized bytes, ``decode(bytes)``, or when it
    declines ``from_message`` of rclpy's deserialization; ``error(exception)`` is raised for
    bytes that rclpy cannot read either."""
    if not isinstance(msg, (bytes, bytearray, memoryview)):
        return from_message(msg)
    out = decode(msg)
    if out is not None:
        return out
    try:
        return from_message(deserialize_message(bytes(msg), msg_type))
    except Exception as e:  # noqa: BLE001 (rclpy raises several types for bad data)
        raise error(e) from None


def odometry_to_state(msg, world_frame: str | None = None, body_frame: str | None = None, epoch: int = 0):
    """(t, VehicleState) from an Odometry or its bytes; :class:`InputError` names the bad field."""
    return odometry_fields_to_state(odometry_fields(msg), world_frame, body_frame, epoch)


def odometry_fields_to_state(
    f: OdometryFields, world_frame: str | None = None, body_frame: str | None = None, epoch: int = 0
):
    """(t, VehicleState) of :class:`OdometryFields`; :class:`InputError` names the bad field."""
    if world_frame is not None and f.frame_id != world_frame:
        raise InputError(
            f"header.frame_id is '{f.frame_id}', expected '{world_frame}'", field="header.frame_id"
        )
    if body_frame is not None and f.child_frame_id != body_frame:
        raise InputError(
            f"child_frame_id is '{f.child_frame_id}', expected '{body_frame}'", field="child_frame_id"
        )
    return (f.stamp_sec - epoch) + 1e-9 * f.stamp_nanosec, _odometry_state(f)


_QUAT_NORM_TOL = 1e-3
_ODOMETRY_VALUES = (
    ("pose.pose.position", "position", 3),
    ("pose.pose.orientation", "quaternion_wxyz", 4),
    ("twist.twist.linear", "linear", 3),
    ("twist.twist.angular", "angular", 3),
)


def _odometry_state(f: OdometryFields) -> CheckedState:
    """The state an Odometry carries, checked here once for the law (finite values, a unit
    quaternion), each error naming the message field. ``pose`` is world, the quaternion
    body → world (scalar first); the twist is in the child (body) frame, as
    nav_msgs/Odometry defines it: the world velocity is ``R v_body``."""
    arrs = [np.asarray(getattr(f, attr), dtype=float) for _, attr, _ in _ODOMETRY_VALUES]
    shapes_ok = all(a.shape == (n,) for a, (_, _, n) in zip(arrs, _ODOMETRY_VALUES))
    if not (shapes_ok and np.isfinite(np.concatenate(arrs)).all()):  # one test on every odometry
        for a, (name, attr, n) in zip(arrs, _ODOMETRY_VALUES):
            if a.shape != (n,) or not np.isfinite(a).all():
                raise InputError(
                    f"{name} must be {n} finite numbers, got {np.asarray(getattr(f, attr)).tolist()}",
                    field=name,
                )
    p, q, v_b, w_b = arrs
    nq = math.sqrt(float(q @ q))
    if abs(nq - 1.0) > _QUAT_NORM_TOL:
        raise InputError(
            f"pose.pose.orientation must be a unit quaternion, got norm {nq:.6g}",
            field="pose.pose.orientation",
        )
    R = quat_to_rot(q / nq)
    return CheckedState(p, R @ v_b, R, w_b)


def state_to_odometry(stamp: Time, p, v_world, R, w_body, frame_id: str, child_frame_id: str) -> Odometry:
    """An Odometry with the twist in the body frame (``v_body = Rᵀ v``)."""
    m = Odometry()
    m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, frame_id, child_frame_id
    pp = m.pose.pose
    pp.position.x, pp.position.y, pp.position.z = (float(x) for x in p)
    pp.orientation = _quat_msg(R)
    m.twist.twist.linear = _vec(np.asarray(R).T @ np.asarray(v_world))
    m.twist.twist.angular = _vec(w_body)
    return m


# -- reference ------------------------------------------------------------------
def trajectory_arrays(msg) -> TrajectoryArrays:
    """:class:`TrajectoryArrays` of a MultiDOFJointTrajectory, or of its serialized bytes
    (decoded by :mod:`.cdr_trajectory`, with rclpy's deserializer as the fallback)."""
    return _decoded(
        msg,
        decode_trajectory,
        MultiDOFJointTrajectory,
        trajectory_message_arrays,
        lambda e: ReferenceError("message", None, len(msg), f"could not be deserialized ({e})"),
    )


def trajectory_to_points(msg, world_frame: str | None = None, epoch: int = 0) -> ReferencePoints:
    """Reference points at times since ``epoch``; :class:`ReferenceError` names the bad field."""
    return trajectory_arrays_to_points(trajectory_arrays(msg), world_frame, epoch)


def trajectory_arrays_to_points(
    arr: TrajectoryArrays, world_frame: str | None = None, epoch: int = 0
) -> ReferencePoints:
    """:class:`ReferencePoints` of :class:`TrajectoryArrays` (whole arrays, no per-point loop)."""
    if world_frame is not None and arr.frame_id not in (world_frame, ""):
        raise ReferenceError(
            "header.frame_id", None, arr.frame_id, f"is '{arr.frame_id}', expected '{world_frame}'"
        )
    n = arr.sec.size
    if n == 0:
        raise ReferenceError("points", None, 0, "is empty")
    q = arr.rotation_xyzw
    with np.errstate(invalid="ignore", over="ignore"):
        nq = np.sqrt(np.einsum("ij,ij->i", q, q))
    bad_q = ~(np.abs(nq - 1.0) <= 1e-3)  # also NaN and inf
    bad = ~arr.has_transform | bad_q
    if bad.any():
        i = int(np.argmax(bad))
        if not arr.has_transform[i]:
            raise ReferenceError("points.transforms", i, 0, "is empty")
        raise ReferenceError(
            "points.transforms.rotation", i, float(nq[i]), f"must be a unit quaternion, got norm {nq[i]:.6g}"
        )
    R = quat_to_rot_many((q / nq[:, None])[:, [3, 0, 1, 2]])
    t0 = (arr.stamp_sec - epoch) + 1e-9 * arr.stamp_nanosec  # stamp_to_sec
    t = t0 + arr.sec + 1e-9 * arr.nanosec
    return ReferencePoints(
        t,
        arr.translation.copy(),
        arr.linear.copy(),
        arr.linear_acc.copy(),
        R,
        arr.angular.copy(),
        arr.angular_acc.copy(),
    )


def reference_point(tau: float, ref) -> MultiDOFJointTrajectoryPoint:
    """One trajectory point of a core Reference, ``tau`` s after the message stamp."""
    pt = MultiDOFJointTrajectoryPoint()
    pt.transforms = [Transform(translation=_vec(ref.position), rotation=_quat_msg(ref.rotation))]
    pt.velocities = [Twist(linear=_vec(ref.velocity), angular=_vec(ref.angular_velocity))]
    pt.accelerations = [Twist(linear=_vec(ref.acceleration), angular=_vec(ref.angular_acceleration))]
    pt.time_from_start = sec_to_duration(tau)
    return pt


def trajectory_message(stamp: Time, frame_id: str, joint: str, points) -> MultiDOFJointTrajectory:
    """A MultiDOFJointTrajectory of (possibly shared, already built) points."""
    m = MultiDOFJointTrajectory()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.joint_names = [joint]
    m.points = list(points)
    return m


def references_to_trajectory(
    stamp: Time, t0: float, times, refs, frame_id: str, joint: str
) -> MultiDOFJointTrajectory:
    """A MultiDOFJointTrajectory of core References sampled at absolute ``times`` (≥ t0)."""
    return trajectory_message(
        stamp, frame_id, joint, [reference_point(t - t0, r) for t, r in zip(times, refs)]
    )


# -- commands ------------------------------------------------------------------
def command_to_wrench(cmd, stamp: Time, frame_id: str, out: WrenchStamped | None = None) -> WrenchStamped:
    """The wrench of ``cmd`` (body frame, force.z = T); fills ``out`` in place when given
    (the node reuses one message: a constructor costs more than the publish)."""
    m = WrenchStamped() if out is None else out
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.wrench.force.z = float(cmd.thrust)
    fill_vector3(m.wrench.torque, cmd.torque)
    return m


def command_to_rotors(cmd, stamp: Time, frame_id: str, out: JointState | None = None) -> JointState:
    """Per-rotor thrusts (N) in ``effort``, rotors named :data:`ROTOR_NAMES`; ``out`` as above."""
    m = JointState() if out is None else out
    m.header.stamp = stamp
    if m.header.frame_id != frame_id or len(m.name) != 4:
        m.header.frame_id, m.name = frame_id, list(ROTOR_NAMES)
    m.effort = np.asarray(cmd.rotor_thrusts, dtype=float).tolist()
    return m


def rotors_from_msg(msg: JointState) -> np.ndarray:
    """Rotor thrusts (N) from a JointState; :class:`InputError` names the bad field."""
    eff = np.asarray(msg.effort, float)
    if eff.shape != (4,):
        raise InputError(f"effort must hold 4 rotor thrusts, got {len(msg.effort)}", field="effort")
    if msg.name and list(msg.name) != ROTOR_NAMES:
        raise InputError(f"name must be {ROTOR_NAMES} (paper order), got {list(msg.name)}", field="name")
    if not np.isfinite(eff).all():
        raise InputError(f"effort must be finite, got {eff.tolist()}", field="effort")
    return eff


def wrench_from_msg(msg: WrenchStamped):
    """(T, τ) from a body-frame WrenchStamped; :class:`InputError` names the bad field."""
    w = msg.wrench
    f, tau = np.array(_xyz(w.force)), np.array(_xyz(w.torque))
    if not (np.isfinite(f).all() and np.isfinite(tau).all()):
        raise InputError("wrench must be finite", field="wrench")
    big = max(float(np.max(np.abs(f))), float(np.max(np.abs(tau))))
    if big > MAX_MAGNITUDE:  # finite, but it would integrate the vehicle out of the doubles
        raise InputError(
            f"wrench components must be at most {MAX_MAGNITUDE:g} in magnitude, got {big:.6g}", field="wrench"
        )
    return float(f[2]), tau


# -- diagnostics ------------------------------------------------------------------
def diagnostic_array(stamp, *statuses: DiagnosticStatus) -> DiagnosticArray:
    """A /diagnostics message of ``statuses`` stamped ``stamp`` (builtin_interfaces/Time)."""
    arr = DiagnosticArray(status=list(statuses))
    arr.header.stamp = stamp
    return arr


def diagnostic_status(name: str, hardware_id: str, level, message: str, values: dict) -> DiagnosticStatus:
    """``level``: DiagnosticStatus.OK/WARN/ERROR (bytes) or an int; ``values`` written by the
    typed schema of :mod:`quad_mrp_control.diagnostics`."""
    s = DiagnosticStatus(name=name, hardware_id=hardware_id, message=message)
    s.level = level if isinstance(level, bytes) else bytes([level])
    s.values = [KeyValue(key=k, value=text) for k, text in diagnostics.format_values(values, strict=False)]
    return s
