"""The raw-CDR reference decoder agrees bit for bit with rclpy's deserializer.

``decode_trajectory`` reads serialized trajectory_msgs/MultiDOFJointTrajectory
in the common layout (one transform, velocity and acceleration per point)
straight from the bytes; anything else must give None so that
``convert.trajectory_arrays`` falls back to rclpy. Here random messages are
serialized with ``rclpy.serialization`` (no DDS traffic, no rclpy.init) and
both paths are compared field by field on the raw float bits (NaN payloads,
-0.0, subnormals, ±inf), for both alignments of the first point (the header
strings decide whether it starts 8-aligned or 4 mod 8). Corrupt buffers must
never make the decoder raise, and the conversion may only raise
ReferenceError; errors name the same field and index whichever path ran.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from cdr_helpers import (
    FLIPS,
    INT32,
    PROPERTY,
    STOMPS,
    TEXT,
    UINT32,
    bits_to_double,
    corrupt,
    double_table,
    put_u32,
)
from geometry_msgs.msg import Quaternion, Transform, Twist, Vector3
from hypothesis import event, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_mrp_control.core.law.rotation import quat_to_rot
from quad_mrp_control.core.reference.reference_buffer import ReferenceError, ReferencePoints
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.cdr_trajectory import (
    POINT_BYTES,
    TrajectoryArrays,
    TrajectoryWindows,
    bytes_for_points,
    decode_trajectory,
    peek_stamp_sec,
    trajectory_message_arrays,
)

FEW = settings(PROPERTY, max_examples=60)

FRAME_IDS = st.text(TEXT, max_size=9)
JOINT_NAMES = st.lists(st.text(TEXT, max_size=12), max_size=3)

FLOAT_FIELDS = ("translation", "rotation_xyzw", "linear", "angular", "linear_acc", "angular_acc")
WIDTHS = {"translation": 3, "rotation_xyzw": 4, "linear": 3, "angular": 3, "linear_acc": 3, "angular_acc": 3}
POINT_FIELDS = (
    "t",
    "position",
    "velocity",
    "acceleration",
    "rotation",
    "angular_velocity",
    "angular_acceleration",
)


# -- strategies --------------------------------------------------------------------------
def vec(v) -> Vector3:
    return Vector3(x=v[0], y=v[1], z=v[2])


def make_point(tfs, vels, accs, sec=0, nanosec=0) -> MultiDOFJointTrajectoryPoint:
    """A point from rows of floats: transforms (x, y, z, qx, qy, qz, qw), twists (lin, ang)."""
    p = MultiDOFJointTrajectoryPoint()
    p.transforms = [
        Transform(translation=vec(r[:3]), rotation=Quaternion(x=r[3], y=r[4], z=r[5], w=r[6])) for r in tfs
    ]
    p.velocities = [Twist(linear=vec(r[:3]), angular=vec(r[3:6])) for r in vels]
    p.accelerations = [Twist(linear=vec(r[:3]), angular=vec(r[3:6])) for r in accs]
    p.time_from_start = Duration(sec=sec, nanosec=nanosec)
    return p


def make_msg(points, frame_id="world", joint_names=(), sec=0, nanosec=0) -> MultiDOFJointTrajectory:
    m = MultiDOFJointTrajectory()
    m.header.stamp, m.header.frame_id = Time(sec=sec, nanosec=nanosec), frame_id
    m.joint_names = list(joint_names)
    m.points = list(points)
    return m


def common_points(values: np.ndarray, times) -> list:
    """Common-layout points from (N, 19) rows: transform 0:7, velocity 7:13, acceleration 13:19."""
    return [make_point([r[0:7]], [r[7:13]], [r[13:19]], s, ns) for r, (s, ns) in zip(values.tolist(), times)]


@st.composite
def common_messages(draw, max_points=40):
    """Random messages in the common layout, any doubles, random header strings and times."""
    n = draw(st.integers(0, max_points))
    values = draw(double_table(n, 19))
    times = draw(st.lists(st.tuples(INT32, UINT32), min_size=n, max_size=n))
    return make_msg(
        common_points(values, times), draw(FRAME_IDS), draw(JOINT_NAMES), draw(INT32), draw(UINT32)
    )


COUNTS = st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 3))  # transforms, vel, acc


@st.composite
def other_layout_messages(draw, max_points=12):
    """Messages where at least one point has 0 or 2+ transforms, velocities or accelerations:
    a few odd points among common ones, or any counts everywhere."""
    n = draw(st.integers(1, max_points))
    sparse = draw(st.booleans())
    counts = [(1, 1, 1)] * n if sparse else draw(st.lists(COUNTS, min_size=n, max_size=n))
    odd_points = st.tuples(st.integers(0, n - 1), st.integers(0, 2), st.sampled_from([0, 2, 3]))
    for i, k, c in draw(st.lists(odd_points, min_size=1, max_size=3)):
        odd = list(counts[i])
        odd[k] = c
        counts[i] = tuple(odd)
    values = draw(double_table(len(counts), 3 * 7 + 6 * 6))
    times = draw(st.lists(st.tuples(INT32, UINT32), min_size=len(counts), max_size=len(counts)))
    pts = []
    for (ntf, nv, na), r, (s, ns) in zip(counts, values.tolist(), times):
        tfs = [r[7 * j : 7 * j + 7] for j in range(ntf)]
        twists = [r[21 + 6 * j : 27 + 6 * j] for j in range(nv + na)]
        pts.append(make_point(tfs, twists[:nv], twists[nv:], s, ns))
    return make_msg(pts, draw(FRAME_IDS), draw(JOINT_NAMES), draw(INT32), draw(UINT32))


@st.composite
def unit_quaternions_xyzw(draw, n: int) -> np.ndarray:
    """(n, 4) unit quaternions in ROS order, including axis-aligned and half-turn ones."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    q = rng.standard_normal((n, 4))
    for i in draw(st.lists(st.integers(0, n - 1), max_size=3)) if n else ():
        q[i] = np.eye(4)[draw(st.integers(0, 3))]  # identity or a half turn
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@st.composite
def valid_messages(draw, max_points=40):
    """Messages trajectory_to_points accepts: unit quaternions, finite values; either the common
    layout (fast decoder) or extra joints and missing twists (rclpy fallback)."""
    n = draw(st.integers(1, max_points))
    q = draw(unit_quaternions_xyzw(n))
    values = draw(double_table(n, 2 * 7 + 4 * 6, finite=True))
    values[:, 3:7] = q
    times = draw(st.lists(st.tuples(INT32, UINT32), min_size=n, max_size=n))
    common = draw(st.booleans())
    counts = (
        [(1, 1, 1)] * n
        if common
        else draw(
            st.lists(
                st.tuples(st.integers(1, 2), st.integers(0, 2), st.integers(0, 2)), min_size=n, max_size=n
            )
        )
    )
    if not common and set(counts) == {(1, 1, 1)}:
        counts[-1] = (2, 1, 1)  # at least one point off the layout
    pts = []
    for (ntf, nv, na), r, (s, ns) in zip(counts, values.tolist(), times):
        twists = [r[14 + 6 * j : 20 + 6 * j] for j in range(nv + na)]
        pts.append(make_point([r[0:7], r[7:14]][:ntf], twists[:nv], twists[nv:], s, ns))
    msg = make_msg(pts, draw(st.sampled_from(["world", ""])), draw(JOINT_NAMES), draw(INT32), draw(UINT32))
    return msg, common


# -- helpers -------------------------------------------------------------------------------
def first_point_offset(frame_id: str, joint_names) -> int:
    """Where the first point starts, counted from the byte after the encapsulation header
    (XCDR1: stamp, frame_id, joint_names, then the point count)."""

    def string(pos, s):
        return (pos + 3) // 4 * 4 + 4 + len(s.encode()) + 1

    pos = string(8, frame_id)
    pos = (pos + 3) // 4 * 4 + 4
    for name in joint_names:
        pos = string(pos, name)
    return (pos + 3) // 4 * 4 + 4


def unit_msg(n: int, frame="world", quats=None) -> MultiDOFJointTrajectory:
    """n common-layout points at t = 0, 1, ... s: zero vectors, identity (or the given) quaternions."""
    values = np.zeros((n, 19))
    values[:, 6] = 1.0
    if quats is not None:
        values[:, 3:7] = quats
    return make_msg(common_points(values, [(i, 0) for i in range(n)]), frame)


def bits(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    assert a.dtype == np.float64
    return a.view(np.uint64)


def assert_same_arrays(a: TrajectoryArrays, b: TrajectoryArrays) -> None:
    """Field by field, floats compared on their bits (NaN payloads and -0.0 count)."""
    assert isinstance(a, TrajectoryArrays) and isinstance(b, TrajectoryArrays)
    assert a.frame_id == b.frame_id
    assert (a.stamp_sec, a.stamp_nanosec) == (b.stamp_sec, b.stamp_nanosec)
    n = b.sec.size
    for name in ("sec", "nanosec"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape == (n,) and x.dtype.kind == y.dtype.kind == "i", name
        assert np.array_equal(x, y), name
    for name in FLOAT_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape == (n, WIDTHS[name]), name
        assert np.array_equal(bits(x), bits(y)), name
    assert a.has_transform.dtype == b.has_transform.dtype == bool
    assert np.array_equal(a.has_transform, b.has_transform)


def assert_same_points(a: ReferencePoints, b: ReferencePoints) -> None:
    for name in POINT_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.array_equal(bits(x), bits(y)), name


def arrays_or_reference_error(data):
    """convert.trajectory_arrays of ``data``: the arrays, or the ReferenceError it raised."""
    try:
        arr = convert.trajectory_arrays(data)
    except ReferenceError as e:
        return e
    assert isinstance(arr, TrajectoryArrays)
    return arr


def assert_consistent(arr: TrajectoryArrays) -> None:
    """Every array describes the same number of points."""
    n = arr.sec.size
    assert arr.nanosec.shape == arr.has_transform.shape == (n,)
    for name in FLOAT_FIELDS:
        assert getattr(arr, name).shape == (n, WIDTHS[name])


# -- 1. common layout: the fast decoder equals rclpy bit for bit ------------------------------
@PROPERTY
@given(msg=common_messages())
def test_common_layout_decodes_bit_for_bit_like_rclpy(msg):
    """Any doubles, header strings and times: the decoder equals rclpy's deserializer."""
    data = serialize_message(msg)
    offset = first_point_offset(msg.header.frame_id, msg.joint_names)
    event(f"first point at {offset % 8} mod 8")
    event("no points" if not msg.points else "points")
    arr = decode_trajectory(data)
    assert arr is not None
    expected = trajectory_message_arrays(deserialize_message(data, MultiDOFJointTrajectory))
    assert_same_arrays(arr, expected)
    assert_same_arrays(arr, trajectory_message_arrays(msg))  # and equals what was sent
    assert arr.frame_id == msg.header.frame_id
    assert arr.has_transform.all()


def test_both_first_point_alignments_are_decoded():
    """Header strings of every length put the first point 8-aligned or at 4 mod 8; both decode."""
    rng = np.random.default_rng(7)
    seen = set()
    for length in range(10):
        for joints in ([], ["j"], ["ab", "cde"], ["é", "", "joint_3"]):
            frame = ("wé" * 5)[:length]  # non-ASCII: bytes != chars
            offset = first_point_offset(frame, joints)
            n = 3
            msg = make_msg(
                common_points(rng.standard_normal((n, 19)), [(i, 7 * i) for i in range(n)]),
                frame,
                joints,
                -5,
                999_999_999,
            )
            data = serialize_message(msg)
            # the layout the decoder assumes: a 180-byte first point at 4 mod 8, else 184 bytes each
            assert len(data) == 4 + offset + 184 * n - (4 if offset % 8 else 0)
            seen.add(offset % 8)
            assert_same_arrays(decode_trajectory(data), trajectory_message_arrays(msg))
    assert seen == {0, 4}


def test_decoder_accepts_bytearray_and_memoryview():
    msg = make_msg(common_points(np.arange(38.0).reshape(2, 19), [(0, 0), (1, 5)]))
    data = serialize_message(msg)
    expected = trajectory_message_arrays(msg)
    for view in (bytearray(data), memoryview(data)):
        assert_same_arrays(decode_trajectory(view), expected)
        assert_same_arrays(convert.trajectory_arrays(view), expected)


# -- 2. other layouts: None from the decoder, rclpy's result from convert ----------------------
@PROPERTY
@given(msg=other_layout_messages())
def test_points_without_exactly_one_of_each_fall_back_to_rclpy(msg):
    """0 or 2+ transforms, velocities or accelerations anywhere: decoder None, convert = rclpy."""
    data = serialize_message(msg)
    event(f"first point at {first_point_offset(msg.header.frame_id, msg.joint_names) % 8} mod 8")
    assert decode_trajectory(data) is None
    expected = trajectory_message_arrays(msg)
    assert_same_arrays(convert.trajectory_arrays(data), expected)
    assert_same_arrays(convert.trajectory_arrays(msg), expected)
    assert np.array_equal(expected.has_transform, [len(p.transforms) > 0 for p in msg.points])


DECOY = bits_to_double(1)  # 5e-324: its low word reads as a count of 1


@pytest.mark.parametrize("count", [0, 2, 3])
@pytest.mark.parametrize("kind", ["transforms", "velocities", "accelerations"])
def test_one_odd_point_anywhere_is_refused_even_when_its_bytes_look_common(kind, count):
    """A single point off the layout (first, middle or last; both alignments), its extra
    elements filled with doubles whose low word reads as a count of 1."""
    seen = set()
    for frame in ("world", "é"):
        seen.add(first_point_offset(frame, []) % 8)
        for n in (1, 2, 4):
            for i in range(n):
                msg = unit_msg(n, frame)
                pt = msg.points[i]
                decoy = (
                    Transform(
                        translation=vec([DECOY] * 3), rotation=Quaternion(x=DECOY, y=DECOY, z=DECOY, w=DECOY)
                    )
                    if kind == "transforms"
                    else Twist(linear=vec([DECOY] * 3), angular=vec([DECOY] * 3))
                )
                setattr(pt, kind, (list(getattr(pt, kind)) + [decoy] * 2)[:count])
                data = serialize_message(msg)
                assert decode_trajectory(data) is None, (frame, n, i)
                assert_same_arrays(convert.trajectory_arrays(data), trajectory_message_arrays(msg))
    assert seen == {0, 4}


# -- 3. robustness: corrupt input never raises from the decoder --------------------------------
def _robust_messages() -> list:
    nan = bits_to_double(0x7FF4000000000123)
    row = [1.5, -0.0, nan, 0.0, 0.0, 0.0, 1.0] + [math.inf, -math.inf, 5e-324, 1e308, -1e-308, 2.0] * 2
    rows = np.array([row, row, row])
    other = [
        make_point([row[:7], row[:7]], [], [row[7:13]], 1, 2),
        make_point([], [row[7:13]], [row[7:13]], 3, 4),
        make_point([row[:7]], [row[7:13]], [row[7:13]], 5, 6),
    ]
    return [
        make_msg([], "world"),
        make_msg(common_points(rows[:1], [(1, 2)]), "world", ["body"], 10, 20),
        make_msg(common_points(rows, [(0, 0), (1, 0), (2, 500)]), "é", [], 7, 8),
        make_msg(common_points(rows, [(0, 0), (1, 0), (2, 500)]), "world", [], 7, 8),
        make_msg(other, "map", ["a", "bc"]),
    ]


ROBUST = _robust_messages()
ROBUST_BYTES = [serialize_message(m) for m in ROBUST]


def test_robust_messages_cover_both_alignments():
    offsets = {first_point_offset(m.header.frame_id, m.joint_names) % 8 for m in ROBUST if m.points}
    assert offsets == {0, 4}


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_every_truncation_is_refused_by_the_decoder_and_never_crashes_convert(k):
    """Every strict prefix: decoder None (nothing raised); convert gives arrays or ReferenceError."""
    data = ROBUST_BYTES[k]
    assert_same_arrays(convert.trajectory_arrays(data), trajectory_message_arrays(ROBUST[k]))
    for length in range(len(data)):
        prefix = data[:length]
        assert decode_trajectory(prefix) is None, length
        out = arrays_or_reference_error(prefix)
        if isinstance(out, TrajectoryArrays):
            assert_consistent(out)


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00", b"\x00\x01", b"\x00\x01\x00", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 16],
)
def test_empty_and_tiny_buffers_are_reported_as_undeserializable(data):
    assert decode_trajectory(data) is None
    with pytest.raises(ReferenceError) as e:
        convert.trajectory_arrays(data)
    assert e.value.field == "message" and e.value.index is None


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_big_endian_encapsulation_is_left_to_rclpy(k):
    data = ROBUST_BYTES[k]
    big = data[:1] + b"\x00" + data[2:]
    assert decode_trajectory(big) is None
    out = arrays_or_reference_error(big)
    if isinstance(out, TrajectoryArrays):
        assert_consistent(out)


@pytest.mark.parametrize("count", [1, 2, 4, 1000, 2**16, 2**31 - 1, 2**31, 2**32 - 1])
@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_absurd_counts_and_lengths_never_raise_from_the_decoder(k, count):
    """The point count, joint_names count or frame_id length overwritten with any uint32."""
    msg, data = ROBUST[k], ROBUST_BYTES[k]
    points_at = first_point_offset(msg.header.frame_id, msg.joint_names)  # + 4 header - 4 count
    joints_at = 4 + (8 + 4 + len(msg.header.frame_id.encode()) + 1 + 3) // 4 * 4
    for pos in (points_at, joints_at, 12):  # 12: frame_id length
        bad = put_u32(data, pos, count)
        arr = decode_trajectory(bad)
        if arr is not None:
            assert_consistent(arr)
            if pos == points_at:
                assert count <= len(msg.points)  # fewer points than sent: a prefix
        out = arrays_or_reference_error(bad)
        if isinstance(out, TrajectoryArrays):
            assert_consistent(out)
    if count > len(msg.points):
        assert decode_trajectory(put_u32(data, points_at, count)) is None


@PROPERTY
@given(k=st.integers(0, len(ROBUST) - 1), flips=FLIPS, stomps=STOMPS)
def test_corrupt_bytes_never_raise_from_the_decoder_and_only_reference_error_from_convert(k, flips, stomps):
    """Random byte flips and 4-byte words overwritten with extreme counts."""
    data = corrupt(ROBUST_BYTES[k], flips, stomps)
    arr = decode_trajectory(data)
    event("decoded" if arr is not None else "decoder refused")
    if arr is not None:
        assert_consistent(arr)
    out = arrays_or_reference_error(data)
    event(type(out).__name__)
    if arr is not None:
        assert_same_arrays(out, arr)  # convert returns the decoder's result when there is one
    elif isinstance(out, TrajectoryArrays):
        assert_consistent(out)


# -- 4. reference points: the bytes path equals the message path --------------------------------
@PROPERTY
@given(case=valid_messages(), epoch=INT32)
def test_points_from_bytes_equal_points_from_the_message(case, epoch):
    """Same ReferencePoints either way; t = stamp - epoch + time_from_start, to float rounding."""
    msg, common = case
    data = serialize_message(msg)
    assert (decode_trajectory(data) is not None) == common
    event("fast decoder" if common else "rclpy fallback")
    from_bytes = convert.trajectory_to_points(data, "world", epoch)
    from_msg = convert.trajectory_to_points(msg, "world", epoch)
    assert_same_points(from_bytes, from_msg)
    st_ = msg.header.stamp
    for i, p in enumerate(msg.points):
        d = p.time_from_start
        exact = Fraction(st_.sec - epoch) + Fraction(st_.nanosec, 10**9) + d.sec + Fraction(d.nanosec, 10**9)
        bound = abs(st_.sec - epoch) + abs(d.sec) + 10.0  # every partial sum is below
        assert abs(Fraction(from_bytes.t[i]) - exact) <= 2 * math.ulp(bound) + 1e-15, i
        tf, v, a = p.transforms[0], p.velocities, p.accelerations
        assert from_bytes.position[i].tolist() == [tf.translation.x, tf.translation.y, tf.translation.z]
        lin, ang = (v[0].linear, v[0].angular) if v else (Vector3(), Vector3())
        assert from_bytes.velocity[i].tolist() == [lin.x, lin.y, lin.z]
        assert from_bytes.angular_velocity[i].tolist() == [ang.x, ang.y, ang.z]
        lin, ang = (a[0].linear, a[0].angular) if a else (Vector3(), Vector3())
        assert from_bytes.acceleration[i].tolist() == [lin.x, lin.y, lin.z]
        assert from_bytes.angular_acceleration[i].tolist() == [ang.x, ang.y, ang.z]


def test_times_near_the_epoch_are_exact_to_the_nanosecond():
    pts = [
        make_point([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]], [], [], s, ns)
        for s, ns in [(0, 0), (0, 20_000_000), (1, 999_999_999)]
    ]
    msg = make_msg(pts, "world", [], 1_700_000_123, 456_000_000)
    t = convert.trajectory_to_points(serialize_message(msg), "world", 1_700_000_123).t
    assert np.allclose(t, [0.456, 0.476, 2.455999999], rtol=0, atol=2e-15)


# -- 5. errors through the bytes path name the field and the point ------------------------------
def reference_error(source, world="world", epoch=0) -> ReferenceError:
    with pytest.raises(ReferenceError) as e:
        convert.trajectory_to_points(source, world, epoch)
    return e.value


@pytest.mark.parametrize("n", [0, 1, 3])
@pytest.mark.parametrize("frame", ["map", "World", "world ", "wörld"])
def test_wrong_frame_id_is_reported_as_header_frame_id(frame, n):
    msg = unit_msg(n, frame)
    e = reference_error(serialize_message(msg))
    assert (e.field, e.index, e.value) == ("header.frame_id", None, frame)
    assert "expected 'world'" in str(e)


def test_invalid_utf8_frame_id_is_left_to_rclpy():
    """The decoder declines; rclpy's string (replacement characters) is what convert returns."""
    msg = unit_msg(3, "world")
    data = bytearray(serialize_message(msg))
    data[16] = 0xFF  # first byte of "world"
    data = bytes(data)
    assert decode_trajectory(data) is None
    arr = convert.trajectory_arrays(data)
    assert arr.frame_id == deserialize_message(data, MultiDOFJointTrajectory).header.frame_id == "\ufffdorld"
    e = reference_error(data)
    assert (e.field, e.value) == ("header.frame_id", "\ufffdorld")


def test_frame_id_without_its_terminating_nul_decodes_like_rclpy():
    data = bytearray(serialize_message(unit_msg(1, "world")))
    assert data[12:22] == b"\x06\x00\x00\x00world\x00"
    data[21] = ord("X")  # the NUL after "world"
    data = bytes(data)
    expected = deserialize_message(data, MultiDOFJointTrajectory).header.frame_id  # 'worldX'
    arr = decode_trajectory(data)
    assert arr is None or arr.frame_id == expected  # the decoder declines


def test_empty_frame_id_is_accepted_as_the_world():
    pts = convert.trajectory_to_points(serialize_message(unit_msg(2, "")), "world")
    assert pts.t.tolist() == [0.0, 1.0]


@pytest.mark.parametrize("frame", ["world", ""])
def test_zero_points_are_reported_as_points(frame):
    data = serialize_message(unit_msg(0, frame))
    assert decode_trajectory(data) is not None
    e = reference_error(data)
    assert (e.field, e.index) == ("points", None)


BAD_SCALES = [0.0, 0.5, 1.0 - 2e-3, 1.0 + 2e-3, 2.0, math.nan, math.inf, -math.inf]


@FEW
@given(n=st.integers(1, 40), data=st.data())
def test_non_unit_quaternion_is_reported_with_its_index(n, data):
    """One non-unit quaternion at i (fast decoder): points.transforms.rotation[i] on both paths."""
    i = data.draw(st.integers(0, n - 1), label="i")
    scale = data.draw(st.sampled_from(BAD_SCALES), label="scale")
    q = data.draw(unit_quaternions_xyzw(n), label="q")
    with np.errstate(invalid="ignore"):
        q[i] = q[i] * scale  # inf * 0 is NaN: also bad
    msg = unit_msg(n, "world", q)
    raw = serialize_message(msg)
    assert decode_trajectory(raw) is not None
    e = reference_error(raw)
    assert (e.field, e.index) == ("points.transforms.rotation", i)
    assert f"points.transforms.rotation[{i}] must be a unit quaternion" in str(e)
    m = reference_error(msg)
    assert (m.field, m.index) == (e.field, e.index)
    assert np.array_equal(bits(np.array([e.value])), bits(np.array([m.value])))


@FEW
@given(n=st.integers(1, 20), data=st.data())
def test_point_without_transforms_is_reported_with_its_index(n, data):
    """A point without transforms (rclpy fallback) reports points.transforms[i]; the first bad
    point wins over a later non-unit quaternion."""
    i = data.draw(st.integers(0, n - 1), label="i")
    later_bad_q = data.draw(st.one_of(st.none(), st.integers(i + 1, n)), label="later bad quaternion")
    msg = unit_msg(n)
    msg.points[i].transforms = []
    if later_bad_q is not None and later_bad_q < n:
        msg.points[later_bad_q].transforms[0].rotation.w = 3.0
    raw = serialize_message(msg)
    assert decode_trajectory(raw) is None
    e = reference_error(raw)
    assert (e.field, e.index, e.value) == ("points.transforms", i, 0)
    assert str(e) == f"points.transforms[{i}] is empty"


def test_first_of_several_bad_points_is_reported():
    q = np.tile([0.0, 0.0, 0.0, 1.0], (6, 1))
    q[2] = [0.0, 0.0, 0.0, 0.9]
    msg = unit_msg(6, "world", q)
    msg.points[4].transforms = []
    e = reference_error(serialize_message(msg))
    assert (e.field, e.index) == ("points.transforms.rotation", 2)
    q[2] = [0.0, 0.0, 0.0, 1.0]
    msg = unit_msg(6, "world", q)
    msg.points[4].transforms = []
    msg.points[5].transforms[0].rotation.w = math.nan
    e = reference_error(serialize_message(msg))
    assert (e.field, e.index) == ("points.transforms", 4)


@pytest.mark.parametrize("norm", [1.0 - 9e-4, 1.0 + 9e-4])
def test_nearly_unit_quaternions_give_the_rotation_of_the_normalised_one(norm):
    rng = np.random.default_rng(11)
    q = rng.standard_normal((5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = convert.trajectory_to_points(serialize_message(unit_msg(5, "world", q * norm)), "world").rotation
    for i, (x, y, z, w) in enumerate(q):
        assert np.max(np.abs(R[i] - quat_to_rot([w, x, y, z]))) <= 1e-12, i


# -- 6. rotations: ROS (x, y, z, w) to the core's quat_to_rot (w, x, y, z) ----------------------
@PROPERTY
@given(n=st.integers(1, 30), data=st.data())
def test_rotations_equal_quat_to_rot_of_each_point(n, data):
    q = data.draw(unit_quaternions_xyzw(n), label="q")
    raw = serialize_message(unit_msg(n, "world", q))
    R = convert.trajectory_to_points(raw, "world").rotation
    assert R.shape == (n, 3, 3)
    for i, (x, y, z, w) in enumerate(q):
        assert np.max(np.abs(R[i] - quat_to_rot([w, x, y, z]))) <= 1e-12, i


# -- windows cut from a serialized trajectory (the reference node's moving window) ------------


@settings(max_examples=150, deadline=None, derandomize=True)
@given(common_messages(max_points=12), st.data())
def test_a_window_cut_from_the_bytes_deserializes_to_the_points_it_names(msg, data):
    """Any [i0, i1] of any common-layout trajectory, either first-point alignment: the bytes
    deserialize (rclpy) to the same header and joints with points[i0:i1 + 1], and decode alike."""
    n = len(msg.points)
    if n == 0:
        assert TrajectoryWindows(serialize_message(msg)).n == 0
        return
    w = TrajectoryWindows(serialize_message(msg))
    i0 = data.draw(st.integers(0, n - 1))
    i1 = data.draw(st.integers(i0, n - 1))
    got = w.window(i0, i1)
    want = make_msg(
        msg.points[i0 : i1 + 1],
        msg.header.frame_id,
        list(msg.joint_names),
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
    )
    assert len(got) == len(serialize_message(want))
    back = deserialize_message(got, MultiDOFJointTrajectory)
    assert_same_arrays(trajectory_message_arrays(back), trajectory_message_arrays(want))
    assert back.header == want.header and list(back.joint_names) == list(want.joint_names)
    assert_same_arrays(decode_trajectory(got), trajectory_message_arrays(want))


def test_windows_refuse_other_layouts_and_ranges_outside_the_trajectory():
    odd = make_msg([make_point([], [], [])], "world", ["base_link"])
    with pytest.raises(ValueError):
        TrajectoryWindows(serialize_message(odd))
    w = TrajectoryWindows(serialize_message(unit_msg(5)))
    for i0, i1 in ((-1, 2), (2, 1), (0, 5)):
        with pytest.raises(IndexError):
            w.window(i0, i1)


# -- the size cap and the stamp, read before decoding ----------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 30),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(0, 10**9 - 1),
    st.sampled_from(["", "world", "a_much_longer_frame_name"]),
)
def test_common_layout_size_is_points_times_point_bytes_within_the_cap_and_the_stamp_peeks(
    n, sec, nanosec, frame
):
    """bytes_for_points(n) admits any common-layout trajectory of n points (one joint name),
    and peek_stamp_sec reads header.stamp.sec without decoding, in either byte order."""
    msg = make_msg(unit_msg(n).points, frame_id=frame, joint_names=["base_link"], sec=sec, nanosec=nanosec)
    data = serialize_message(msg)
    assert len(data) <= bytes_for_points(n) and len(data) > n * POINT_BYTES - 4
    assert peek_stamp_sec(data) == sec
    big = data[:1] + b"\x00" + data[2:4] + int(sec).to_bytes(4, "big", signed=True) + data[8:]
    assert peek_stamp_sec(big) == sec
    assert peek_stamp_sec(bytearray(data)) == sec and peek_stamp_sec(memoryview(data)) == sec


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01\x00\x00", b"\x01\x00\x00\x00\x01\x00\x00\x00", b"\x00\x07\x00\x00\x01\x00\x00\x00"],
)
def test_stamp_of_short_or_unknown_encodings_is_not_guessed(data):
    assert peek_stamp_sec(data) is None
