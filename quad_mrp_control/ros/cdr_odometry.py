"""Fast decoding of serialized nav_msgs/Odometry: the fields the controller reads.

Why: rclpy builds a Python message per odometry (a header, two strings, two
poses' worth of nested messages and two 36-double covariances), and the
controller then reads a dozen attributes back out of it, in the latency path
(figures: docs/performance.md). The controller takes ``odom`` raw and reads
the few fields it needs here with one ``struct`` call. Big-endian or
malformed data returns None and the caller falls back to rclpy's
deserializer, with the same result (the tests compare both, bit for bit).

Layout (XCDR1, see :mod:`.cdr`): header (stamp i32 + u32,
frame_id), child_frame_id, then 8-aligned: pose.pose (position 3 f8,
orientation x y z w 4 f8), pose.covariance (36 f8), twist.twist (linear 3 f8,
angular 3 f8), twist.covariance (36 f8).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .cdr import Reader

_POSE = struct.Struct("<7d")  # position, orientation (x, y, z, w)
_TWIST = struct.Struct("<6d")  # linear, angular
_COVARIANCE = 36 * 8


@dataclass(frozen=True)
class OdometryFields:
    """What the controller reads of a nav_msgs/Odometry (quaternion scalar first)."""

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    child_frame_id: str
    position: tuple  # world, m
    quaternion_wxyz: tuple  # body → world
    linear: tuple  # twist.twist.linear, body, m/s
    angular: tuple  # twist.twist.angular, body, rad/s


def decode_odometry(data) -> OdometryFields | None:
    """The fields of a serialized Odometry, or None when it is not little-endian CDR
    or is too short (then deserialize with rclpy)."""
    data = bytes(data)
    if not Reader.accepts(data):
        return None
    r = Reader(data)
    try:
        sec, nanosec, frame_id = r.header()
        child = r.string()
        r.align(8)
        pose = _POSE.unpack_from(data, r.pos)
        tw = _TWIST.unpack_from(data, r.pos + _POSE.size + _COVARIANCE)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    if r.pos + _POSE.size + 2 * _COVARIANCE + _TWIST.size > len(data):
        return None
    return OdometryFields(
        sec, nanosec, frame_id, child, pose[0:3], (pose[6], pose[3], pose[4], pose[5]), tw[0:3], tw[3:6]
    )


def odometry_message_fields(msg) -> OdometryFields:
    """The same fields from a deserialized message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    return OdometryFields(
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
        msg.header.frame_id,
        msg.child_frame_id,
        (p.x, p.y, p.z),
        (q.w, q.x, q.y, q.z),
        (lin.x, lin.y, lin.z),
        (ang.x, ang.y, ang.z),
    )
