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
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import (Quaternion, QuaternionStamped, Transform, Twist, Vector3,
                               Vector3Stamped, WrenchStamped)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.controller import InputError
from ..core.reference_buffer import ReferenceError, ReferencePoints
from ..core.rotation import quat_to_rot, rot_to_quat
from ..core.supervisor import state_from_odometry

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
def odometry_to_state(msg: Odometry, world_frame: str | None = None, body_frame: str | None = None,
                      epoch: int = 0):
    """(t, VehicleState) from an Odometry; :class:`InputError` names the bad field."""
    if world_frame is not None and msg.header.frame_id != world_frame:
        raise InputError(f"header.frame_id is '{msg.header.frame_id}', expected '{world_frame}'",
                         field="header.frame_id")
    if body_frame is not None and msg.child_frame_id != body_frame:
        raise InputError(f"child_frame_id is '{msg.child_frame_id}', expected '{body_frame}'",
                         field="child_frame_id")
    pose, tw = msg.pose.pose, msg.twist.twist
    state = state_from_odometry(_xyz(pose.position), _quat_wxyz(pose.orientation),
                                _xyz(tw.linear), _xyz(tw.angular))
    return stamp_to_sec(msg.header.stamp, epoch), state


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
def trajectory_to_points(msg: MultiDOFJointTrajectory, world_frame: str | None = None,
                         epoch: int = 0) -> ReferencePoints:
    """Reference points at times since ``epoch``; :class:`ReferenceError` names the bad field."""
    if world_frame is not None and msg.header.frame_id not in (world_frame, ""):
        raise ReferenceError("header.frame_id", None, msg.header.frame_id,
                             f"is '{msg.header.frame_id}', expected '{world_frame}'")
    n = len(msg.points)
    if n == 0:
        raise ReferenceError("points", None, 0, "is empty")
    t0 = stamp_to_sec(msg.header.stamp, epoch)
    t = np.empty(n)
    arr = {k: np.zeros((n, 3)) for k in ("p", "v", "a", "w", "wd")}
    Rs = np.empty((n, 3, 3))
    for i, pt in enumerate(msg.points):
        if len(pt.transforms) < 1:
            raise ReferenceError("points.transforms", i, 0, "is empty")
        t[i] = t0 + pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec
        tf = pt.transforms[0]
        arr["p"][i] = _xyz(tf.translation)
        q = np.array(_quat_wxyz(tf.rotation), float)
        nq = math.sqrt(float(q @ q)) if np.isfinite(q).all() else float("nan")
        if not abs(nq - 1.0) <= 1e-3:
            raise ReferenceError("points.transforms.rotation", i, nq,
                                 f"must be a unit quaternion, got norm {nq:.6g}")
        Rs[i] = quat_to_rot(q / nq)
        if pt.velocities:
            arr["v"][i], arr["w"][i] = _xyz(pt.velocities[0].linear), _xyz(pt.velocities[0].angular)
        if pt.accelerations:
            arr["a"][i], arr["wd"][i] = (_xyz(pt.accelerations[0].linear),
                                         _xyz(pt.accelerations[0].angular))
    return ReferencePoints(t, arr["p"], arr["v"], arr["a"], Rs, arr["w"], arr["wd"])


def references_to_trajectory(stamp: Time, t0: float, times, refs, frame_id: str,
                             joint: str) -> MultiDOFJointTrajectory:
    """A MultiDOFJointTrajectory of core References sampled at absolute ``times`` (≥ t0)."""
    m = MultiDOFJointTrajectory()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.joint_names = [joint]
    for t, r in zip(times, refs):
        pt = MultiDOFJointTrajectoryPoint()
        pt.transforms = [Transform(translation=_vec(r.position), rotation=_quat_msg(r.rotation))]
        pt.velocities = [Twist(linear=_vec(r.velocity), angular=_vec(r.angular_velocity))]
        pt.accelerations = [Twist(linear=_vec(r.acceleration), angular=_vec(r.angular_acceleration))]
        pt.time_from_start = sec_to_duration(t - t0)
        m.points.append(pt)
    return m


# -- commands ------------------------------------------------------------------
def command_to_wrench(cmd, stamp: Time, frame_id: str) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.wrench.force.z = float(cmd.thrust)
    m.wrench.torque = _vec(cmd.torque)
    return m


def command_to_rotors(cmd, stamp: Time, frame_id: str) -> JointState:
    m = JointState()
    m.header.stamp, m.header.frame_id = stamp, frame_id
    m.name = list(ROTOR_NAMES)
    m.effort = [float(x) for x in cmd.rotor_thrusts]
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
    return float(f[2]), tau


# -- diagnostics ------------------------------------------------------------------
def diagnostic_status(name: str, hardware_id: str, level, message: str, values: dict) -> DiagnosticStatus:
    """``level``: DiagnosticStatus.OK/WARN/ERROR (bytes) or an int."""
    s = DiagnosticStatus(name=name, hardware_id=hardware_id, message=message)
    s.level = level if isinstance(level, bytes) else bytes([level])
    s.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return s


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_fmt(float(x)) if not isinstance(x, str) else x for x in v) + "]"
    return str(v)


def diagnostic_values(status: DiagnosticStatus) -> dict:
    return {kv.key: kv.value for kv in status.values}
