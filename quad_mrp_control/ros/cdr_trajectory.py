"""Fast decoding of serialized trajectory_msgs/MultiDOFJointTrajectory into arrays.

Why: rclpy turns a received MultiDOFJointTrajectory into a Python object per
point, transform and twist, and reading a window back into arrays takes as long
again, while the controller's single thread answers no odometry: missed cycles at
every window (figures: docs/performance.md). The controller therefore takes the
reference raw (serialized) and decodes the common layout here with one numpy
view: every point holding exactly one transform, one velocity and one
acceleration (the single-body trajectories this package publishes and most
planners send). Anything else (several joints per point, missing velocities,
big-endian data, a truncated buffer) returns None, and the caller falls back
to rclpy's deserializer and :func:`trajectory_message_arrays`, so the result
never depends on which path ran (the tests compare both, bit for bit).

Layout: see :mod:`.cdr`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .cdr import Reader

# one point starting 8-aligned: transforms[1] (count, pad, 7 f8), velocities[1] (count, pad,
# 6 f8), accelerations[1] (count, pad, 6 f8), time_from_start (i4 sec, u4 nanosec): 184 bytes,
# so the next point starts 8-aligned again
_POINT = np.dtype(
    {
        "names": ["n_tf", "tf", "n_vel", "vel", "n_acc", "acc", "sec", "nanosec"],
        "formats": ["<u4", ("<f8", 7), "<u4", ("<f8", 6), "<u4", ("<f8", 6), "<i4", "<u4"],
        "offsets": [0, 8, 64, 72, 120, 128, 176, 180],
        "itemsize": 184,
    }
)
POINT_BYTES = _POINT.itemsize  # serialized size of one point in the common layout
HEADER_BYTES = 4096  # room for the header and the joint names in a size cap


def bytes_for_points(n: int) -> int:
    """A byte cap that admits a common-layout trajectory of ``n`` points (a 20k-point
    cap: 3,684,096 bytes); other layouts (several joints per point, ...) take more per point."""
    return int(n) * POINT_BYTES + HEADER_BYTES


def peek_stamp_sec(data) -> int | None:
    """``header.stamp.sec`` of a serialized message that starts with a std_msgs/Header,
    read without decoding anything else (little- or big-endian CDR; else None)."""
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    return struct.unpack_from("<i" if data[1] == 1 else ">i", data, 4)[0]


@dataclass(frozen=True)
class TrajectoryArrays:
    """A MultiDOFJointTrajectory's first joint as arrays (N points).

    ``translation`` and ``rotation_xyzw`` are the transforms (ROS order
    x, y, z, w), ``linear``/``angular`` the velocities and
    ``linear_acc``/``angular_acc`` the accelerations (zero where a point has
    none); ``has_transform[i]`` is False for a point without transforms.
    """

    frame_id: str
    stamp_sec: int
    stamp_nanosec: int
    sec: np.ndarray  # time_from_start.sec, (N,) int
    nanosec: np.ndarray  # time_from_start.nanosec, (N,) int
    translation: np.ndarray  # (N, 3)
    rotation_xyzw: np.ndarray  # (N, 4)
    linear: np.ndarray  # (N, 3)
    angular: np.ndarray  # (N, 3)
    linear_acc: np.ndarray  # (N, 3)
    angular_acc: np.ndarray  # (N, 3)
    has_transform: np.ndarray  # (N,) bool


def decode_trajectory(data) -> TrajectoryArrays | None:
    """Arrays of a serialized MultiDOFJointTrajectory in the common layout, else None."""
    data = bytes(data)
    if not Reader.accepts(data):
        return None
    r = Reader(data)
    try:
        stamp_sec, stamp_nanosec, frame_id = r.header()
        for _ in range(r.u32()):  # joint_names
            r.string()
        n = r.u32()
        if n > (len(data) - r.pos) // 176:  # cannot hold n points: corrupt count
            return None
        rows = []
        # a point that starts 4 mod 8 is 180 bytes; afterwards every point starts 8-aligned
        if n and (r.pos - 4) % 8:
            if r.u32() != 1:
                return None
            tf = r.doubles(7)
            if r.u32() != 1:
                return None
            vel = r.doubles(6)
            if r.u32() != 1:
                return None
            acc = r.doubles(6)
            rows.append((tf, vel, acc, r.i32(), r.u32()))
        rest = n - len(rows)
        if r.pos + rest * _POINT.itemsize > len(data):
            return None
        pts = np.frombuffer(data, dtype=_POINT, count=rest, offset=r.pos)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    if not ((pts["n_tf"] == 1).all() and (pts["n_vel"] == 1).all() and (pts["n_acc"] == 1).all()):
        return None
    tf, vel, acc = pts["tf"], pts["vel"], pts["acc"]
    sec, nanosec = pts["sec"].astype(np.int64), pts["nanosec"].astype(np.int64)
    if rows:
        tf0, vel0, acc0, s0, ns0 = rows[0]
        tf, vel, acc = (
            np.vstack((np.asarray(a, float)[None], b)) for a, b in ((tf0, tf), (vel0, vel), (acc0, acc))
        )
        sec, nanosec = np.concatenate(([s0], sec)), np.concatenate(([ns0], nanosec))
    return TrajectoryArrays(
        frame_id,
        stamp_sec,
        stamp_nanosec,
        sec,
        nanosec,
        tf[:, :3].copy(),
        tf[:, 3:].copy(),
        vel[:, :3].copy(),
        vel[:, 3:].copy(),
        acc[:, :3].copy(),
        acc[:, 3:].copy(),
        np.ones(n, bool),
    )


class TrajectoryWindows:
    """Serialized windows (runs of consecutive points) of one serialized trajectory.

    The reference node serializes its whole trajectory once and publishes each
    moving window as bytes cut from it, instead of building and serializing a
    message of a few hundred points every time.
    The header and joint names are the whole trajectory's; a window's bytes
    equal rclpy's serialization of that message with ``points[i0:i1 + 1]``
    (tested). Only the common layout (see :func:`decode_trajectory`) is
    supported: anything else raises ValueError.
    """

    def __init__(self, data):
        data = bytes(data)
        if decode_trajectory(data) is None:
            raise ValueError(
                "not a little-endian trajectory of one transform, velocity and acceleration per point"
            )
        r = Reader(data)
        r.header()
        for _ in range(r.u32()):  # joint_names
            r.string()
        r.align(4)
        self._prefix = data[: r.pos]  # everything before the point count
        self.n = r.u32()
        first = r.pos
        # store every point in its 8-aligned form (184 bytes); a first point at 4 mod 8 has
        # no padding after its transforms count: 180 bytes
        self._misaligned = (first - 4) % 8 == 4 and self.n > 0
        if self._misaligned:
            self._body = (
                data[first : first + 4] + bytes(4) + data[first + 4 : first + 180 + (self.n - 1) * 184]
            )
        else:
            self._body = data[first : first + self.n * 184]

    def window(self, i0: int, i1: int) -> bytes:
        """The serialized trajectory of points ``i0..i1`` (inclusive, 0 ≤ i0 ≤ i1 < n)."""
        if not 0 <= i0 <= i1 < self.n:
            raise IndexError(f"window [{i0}, {i1}] outside the {self.n} points")
        body = self._body[i0 * 184 : (i1 + 1) * 184]
        if self._misaligned:
            body = body[:4] + body[8:]
        return self._prefix + struct.pack("<I", i1 - i0 + 1) + body


def trajectory_message_arrays(msg) -> TrajectoryArrays:
    """The same arrays from a deserialized message (any layout; first joint of each point)."""
    n = len(msg.points)
    tf, vel, acc = np.zeros((n, 7)), np.zeros((n, 6)), np.zeros((n, 6))
    tf[:, 6] = 1.0
    has_tf = np.zeros(n, bool)
    sec, nanosec = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for i, pt in enumerate(msg.points):
        sec[i], nanosec[i] = pt.time_from_start.sec, pt.time_from_start.nanosec
        if pt.transforms:
            t, q = pt.transforms[0].translation, pt.transforms[0].rotation
            tf[i] = (t.x, t.y, t.z, q.x, q.y, q.z, q.w)
            has_tf[i] = True
        for src, dst in ((pt.velocities, vel), (pt.accelerations, acc)):
            if src:
                lin, ang = src[0].linear, src[0].angular
                dst[i] = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    return TrajectoryArrays(
        msg.header.frame_id,
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
        sec,
        nanosec,
        tf[:, :3],
        tf[:, 3:],
        vel[:, :3],
        vel[:, 3:],
        acc[:, :3],
        acc[:, 3:],
        has_tf,
    )
