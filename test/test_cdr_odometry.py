"""The raw-CDR odometry decoder agrees bit for bit with rclpy's deserializer.

``decode_odometry`` reads the stamp, both frame ids, the pose and the twist of a
serialized nav_msgs/Odometry straight from the bytes; big-endian, truncated or
corrupt data must give None so that ``convert.odometry_fields`` falls back to
rclpy. Random messages are serialized with ``rclpy.serialization`` (no DDS
traffic, no rclpy.init) and both paths are compared field by field on the raw
float bits (NaN payloads, -0.0, subnormals, ±inf), for every alignment of the
pose (the two header strings decide how many of 0..7 padding bytes precede it).
Corrupt buffers must never make the decoder raise, the conversion may only
raise InputError, and errors name the same field whichever path ran.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from fractions import Fraction

import numpy as np
import pytest
from cdr_helpers import (
    FLIPS,
    INT32,
    PROPERTY,
    SPECIAL_BITS,
    STOMPS,
    TEXT,
    UINT32,
    bits_to_double,
    corrupt,
    double_bits,
    double_table,
    put_u32,
)
from hypothesis import event, given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message

from quad_mrp_control.core.law.controller import InputError, VehicleState
from quad_mrp_control.core.law.rotation import quat_to_rot
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.cdr_odometry import OdometryFields, decode_odometry, odometry_message_fields

FRAME_IDS = st.text(TEXT, max_size=12)
# characters by the length of their UTF-8 encoding
CHARS_OF_WIDTH = {
    1: st.characters(min_codepoint=0x01, max_codepoint=0x7F),
    2: st.characters(min_codepoint=0x80, max_codepoint=0x7FF),
    3: st.characters(min_codepoint=0x800, max_codepoint=0xFFFF, exclude_categories=("Cs",)),
    4: st.characters(min_codepoint=0x10000, max_codepoint=0x10FFFF),
}

TUPLE_FIELDS = {"position": 3, "quaternion_wxyz": 4, "linear": 3, "angular": 3}
STATE_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleState))
BODY_SIZE = (7 + 36 + 6 + 36) * 8  # pose, pose covariance, twist, twist covariance


# -- strategies --------------------------------------------------------------------------
def double_row(size: int, finite: bool = False):
    """(size,) float64, drawn as :func:`cdr_helpers.double_table`."""
    return double_table(1, size, finite).map(lambda a: a[0])


@st.composite
def text_of_utf8_size(draw, nbytes: int, max_chars: int = 12) -> str:
    """At most ``max_chars`` characters (of random UTF-8 widths) encoding to ``nbytes`` bytes."""
    chars, remaining = [], nbytes
    while remaining:
        w_min = max(1, -(-remaining // (max_chars - len(chars))))
        w = draw(st.integers(w_min, min(4, remaining)))
        chars.append(draw(CHARS_OF_WIDTH[w]))
        remaining -= w
    s = "".join(chars)
    assert len(s.encode()) == nbytes and len(s) <= max_chars
    return s


def pose_padding_class(frame_id: str, child_frame_id: str) -> int:
    """Where child_frame_id ends, mod 8, counted from the byte after the encapsulation header
    (XCDR1: stamp 8 bytes, frame_id, 4-aligned child_frame_id): the pose follows 8-aligned."""
    pos = 8 + 4 + len(frame_id.encode()) + 1
    pos = (pos + 3) // 4 * 4 + 4 + len(child_frame_id.encode()) + 1
    return pos % 8


def pose_offset(frame_id: str, child_frame_id: str) -> int:
    """Where pose.pose.position starts in the serialized bytes (header included)."""
    pos = 8 + 4 + len(frame_id.encode()) + 1
    pos = (pos + 3) // 4 * 4 + 4 + len(child_frame_id.encode()) + 1
    return 4 + (pos + 7) // 8 * 8


@st.composite
def header_strings(draw):
    """(frame_id, child_frame_id), 0-12 characters each, non-ASCII included; half of the time
    child_frame_id is sized to put its end in a drawn class mod 8 (every pose alignment)."""
    frame = draw(FRAME_IDS)
    if draw(st.booleans()):
        return frame, draw(FRAME_IDS)
    target = draw(st.integers(0, 7))
    pos4 = (8 + 4 + len(frame.encode()) + 1 + 3) // 4 * 4
    nbytes = (target - pos4 - 5) % 8 + 8 * draw(st.booleans())
    child = draw(text_of_utf8_size(nbytes))
    assert pose_padding_class(frame, child) == target
    return frame, child


def make_odom(
    frame_id="world",
    child_frame_id="base_link",
    sec=0,
    nanosec=0,
    pose=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
    twist=(0.0,) * 6,
    pose_cov=None,
    twist_cov=None,
) -> Odometry:
    """An Odometry: pose (x, y, z, qx, qy, qz, qw), twist (linear, angular), covariances."""
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    m.header.frame_id, m.child_frame_id = frame_id, child_frame_id
    p, q = m.pose.pose.position, m.pose.pose.orientation
    p.x, p.y, p.z, q.x, q.y, q.z, q.w = (float(v) for v in pose)
    lin, ang = m.twist.twist.linear, m.twist.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (float(v) for v in twist)
    if pose_cov is not None:
        m.pose.covariance = np.asarray(pose_cov, dtype=np.float64)
    if twist_cov is not None:
        m.twist.covariance = np.asarray(twist_cov, dtype=np.float64)
    return m


@st.composite
def any_odometry(draw) -> Odometry:
    """Any doubles in every pose and twist field and both covariances, random header."""
    frame, child = draw(header_strings())
    v = draw(double_row(7 + 6 + 36 + 36))
    return make_odom(
        frame, child, draw(INT32), draw(UINT32), v[0:7].tolist(), v[7:13].tolist(), v[13:49], v[49:85]
    )


@st.composite
def valid_odometry(draw) -> Odometry:
    """Odometry the conversion (convert._odometry_state) accepts: finite vectors, (nearly) unit quaternions; the
    covariances (ignored) hold any doubles."""
    frame, child = draw(header_strings())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    q = rng.standard_normal(4)
    if draw(st.booleans()):
        q = np.eye(4)[draw(st.integers(0, 3))] * draw(st.sampled_from([1.0, -1.0]))  # identity, half turns
    q = q / np.linalg.norm(q) * draw(st.sampled_from([1.0, 1.0, 1.0 - 9e-4, 1.0 + 9e-4]))
    vecs = draw(double_row(9, finite=True))
    cov = draw(double_row(72))
    return make_odom(
        frame,
        child,
        draw(INT32),
        draw(UINT32),
        vecs[0:3].tolist() + q.tolist(),
        vecs[3:9].tolist(),
        cov[:36],
        cov[36:],
    )


# -- helpers -------------------------------------------------------------------------------
def assert_same_fields(a: OdometryFields, b: OdometryFields) -> None:
    """Field by field, floats compared on their bits (NaN payloads and -0.0 count)."""
    assert isinstance(a, OdometryFields) and isinstance(b, OdometryFields), (type(a), type(b))
    assert (a.stamp_sec, a.stamp_nanosec) == (b.stamp_sec, b.stamp_nanosec)
    assert type(a.stamp_sec) is type(b.stamp_sec) is int
    assert type(a.stamp_nanosec) is type(b.stamp_nanosec) is int
    assert (a.frame_id, a.child_frame_id) == (b.frame_id, b.child_frame_id)
    for name, n in TUPLE_FIELDS.items():
        x, y = getattr(a, name), getattr(b, name)
        assert len(x) == len(y) == n, name
        assert all(type(v) is float for v in (*x, *y)), name
        assert [double_bits(v) for v in x] == [double_bits(v) for v in y], name


def assert_same_state(a, b) -> None:
    """(t, VehicleState) pairs: t and every array of the state, bit for bit."""
    (ta, sa), (tb, sb) = a, b
    assert double_bits(ta) == double_bits(tb)
    assert isinstance(sa, VehicleState) and isinstance(sb, VehicleState)
    for name in STATE_FIELDS:
        x, y = np.asarray(getattr(sa, name)), np.asarray(getattr(sb, name))
        assert x.shape == y.shape and x.dtype == y.dtype == np.float64, name
        assert np.array_equal(
            np.ascontiguousarray(x).view(np.uint64), np.ascontiguousarray(y).view(np.uint64)
        ), name


def cov_bits(a) -> list:
    return [double_bits(float(v)) for v in a]


def rclpy_fields(data: bytes) -> OdometryFields | None:
    """What rclpy deserializes from ``data``, or None when it refuses them."""
    try:
        msg = deserialize_message(data, Odometry)
    except Exception:  # noqa: BLE001 (rclpy raises several types for bad data)
        return None
    return odometry_message_fields(msg)


def decode_never_raises(data) -> OdometryFields | None:
    try:
        f = decode_odometry(data)
    except Exception as e:  # noqa: BLE001
        pytest.fail(f"decode_odometry raised {type(e).__name__}: {e} on {len(data)} bytes")
    assert f is None or isinstance(f, OdometryFields)
    return f


def fields_or_input_error(data):
    """convert.odometry_fields of ``data``: the fields, or the InputError it raised (any other
    exception fails the test)."""
    try:
        f = convert.odometry_fields(data)
    except InputError as e:
        return e
    except Exception as e:  # noqa: BLE001
        pytest.fail(f"convert.odometry_fields raised {type(e).__name__} (not InputError): {e}")
    assert isinstance(f, OdometryFields)
    return f


def has_nul(f: OdometryFields) -> bool:
    return "\x00" in f.frame_id or "\x00" in f.child_frame_id


def check_bytes(data: bytes) -> str:
    """Any bytes: the decoder does not raise, convert gives fields or InputError, and whatever the
    decoder returns is what rclpy deserializes (then convert returns it too); when the decoder
    declines, convert gives rclpy's fields or InputError('message'). Returns what happened.
    (A string holding a NUL before its terminating one is declined: rclpy stops at the first.)"""
    dec = decode_never_raises(data)
    ref = rclpy_fields(data)
    out = fields_or_input_error(data)
    if dec is not None:
        assert not has_nul(dec)
        if ref is not None:
            assert_same_fields(dec, ref)
        assert_same_fields(out, dec)
        return "decoded" if ref is not None else "decoded, rclpy refuses"
    if ref is not None:
        assert_same_fields(out, ref)
        return "declined, rclpy fallback"
    assert isinstance(out, InputError) and out.field == "message", out
    assert f"message of {len(data)} bytes could not be deserialized" in str(out)
    return "declined, InputError(message)"


# -- 1. the fast decoder equals rclpy bit for bit --------------------------------------------
@PROPERTY
@given(msg=any_odometry())
def test_any_odometry_decodes_bit_for_bit_like_rclpy(msg):
    """Any doubles, header strings and stamps: decoder = rclpy's deserializer = what was sent."""
    data = serialize_message(msg)
    frame, child = msg.header.frame_id, msg.child_frame_id
    event(f"pose padding class {pose_padding_class(frame, child)}")
    assert len(data) == pose_offset(frame, child) + BODY_SIZE
    f = decode_odometry(data)
    assert f is not None
    back = deserialize_message(data, Odometry)
    assert_same_fields(f, odometry_message_fields(back))
    assert_same_fields(f, odometry_message_fields(msg))  # and equals what was sent
    assert (f.frame_id, f.child_frame_id) == (frame, child)
    assert (f.stamp_sec, f.stamp_nanosec) == (msg.header.stamp.sec, msg.header.stamp.nanosec)
    # the covariances the decoder skips made the round trip too (so the twist offset is tested)
    assert cov_bits(back.pose.covariance) == cov_bits(msg.pose.covariance)
    assert cov_bits(back.twist.covariance) == cov_bits(msg.twist.covariance)
    assert_same_fields(convert.odometry_fields(data), f)


def test_every_pose_alignment_is_decoded():
    """Header strings (non-ASCII: bytes != characters) putting 0..7 padding bytes before the
    pose; distinct doubles everywhere, so reading at a wrong offset cannot go unnoticed."""
    values = np.arange(1.0, 86.0) * np.pi
    seen = set()
    for frame in ("", "w", "é", "wé", "map", "world", "wörld", "€", "\U0001f681", "odomé" * 2):
        for n in range(13):
            child = ("bé\u20ac" * 5)[:n]
            msg = make_odom(
                frame, child, -7, 999_999_999, values[:7], values[7:13], values[13:49], values[49:85]
            )
            data = serialize_message(msg)
            assert len(data) == pose_offset(frame, child) + BODY_SIZE
            seen.add(pose_padding_class(frame, child))
            f = decode_odometry(data)
            assert_same_fields(f, odometry_message_fields(msg))
            assert_same_fields(f, odometry_message_fields(deserialize_message(data, Odometry)))
            assert f.position == tuple(values[:3]) and f.angular == tuple(values[10:13])
            assert f.quaternion_wxyz == (values[6], values[3], values[4], values[5])
    assert seen == set(range(8))


def test_decoder_accepts_bytearray_and_memoryview():
    msg = make_odom("world", "base_link", 3, 4, [1.0, 2.0, 3.0, 0.5, -0.5, 0.5, -0.5], np.arange(6.0) - 3)
    data = serialize_message(msg)
    expected = odometry_message_fields(msg)
    for view in (bytearray(data), memoryview(data)):
        assert_same_fields(decode_odometry(view), expected)
        assert_same_fields(convert.odometry_fields(view), expected)
        assert_same_state(
            convert.odometry_to_state(view, "world", "base_link"),
            convert.odometry_to_state(msg, "world", "base_link"),
        )


# -- 2. (t, VehicleState): the bytes path equals the message path ------------------------------
@PROPERTY
@given(msg=valid_odometry(), epochs=st.lists(INT32, min_size=1, max_size=3), check_frames=st.booleans())
def test_state_from_bytes_equals_state_from_the_message(msg, epochs, check_frames):
    data = serialize_message(msg)
    assert decode_odometry(data) is not None  # the fast path is the one tested
    event(f"pose padding class {pose_padding_class(msg.header.frame_id, msg.child_frame_id)}")
    world, body = (msg.header.frame_id, msg.child_frame_id) if check_frames else (None, None)
    s = msg.header.stamp
    for epoch in [0, s.sec, *epochs]:
        from_bytes = convert.odometry_to_state(data, world, body, epoch)
        from_msg = convert.odometry_to_state(msg, world, body, epoch)
        assert_same_state(from_bytes, from_msg)
        assert_same_state(
            convert.odometry_fields_to_state(decode_odometry(data), world, body, epoch), from_msg
        )
        t, state = from_bytes
        exact = Fraction(s.sec - epoch) + Fraction(s.nanosec, 10**9)
        assert abs(Fraction(t) - exact) <= 2 * math.ulp(abs(s.sec - epoch) + 5.0) + 1e-15
    # and the state is the sent one: p, ω as sent, R of the normalised quaternion, v = R v_body
    _, state = from_bytes
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    assert state.position.tolist() == [p.x, p.y, p.z]
    assert state.angular_velocity.tolist() == [ang.x, ang.y, ang.z]
    qw = np.array([q.w, q.x, q.y, q.z])
    R = quat_to_rot(qw / np.linalg.norm(qw))
    assert np.max(np.abs(state.rotation - R)) <= 1e-12
    v_body = np.array([lin.x, lin.y, lin.z])
    v = R @ v_body
    assert np.all(np.abs(state.velocity - v) <= 1e-12 * (1.0 + np.abs(v_body).sum()))


# -- 3. robustness: corrupt input never raises from the decoder --------------------------------
def _robust_messages() -> list:
    nan = bits_to_double(0x7FF4000000000123)
    specials = [bits_to_double(int(u)) for u in SPECIAL_BITS]
    cov = (specials * 3)[:36]
    return [
        make_odom("world", "base_link"),
        make_odom(
            "",
            "",
            0,
            0,
            [1.5, -0.0, nan, 0.0, 0.0, 0.0, 1.0],
            [math.inf, -math.inf, 5e-324, 1e308, -1e-308, 2.0],
            cov,
            cov[::-1],
        ),
        make_odom("é", "bé", -5, 2**32 - 1, specials[:7], specials[7:13], cov, cov),
        make_odom("odom", "wörld\U0001f681", 2**31 - 1, 7, np.arange(7.0), np.arange(6.0)),
        make_odom("map", "x", -(2**31), 1, [0.1, 0.2, 0.3, 0.5, 0.5, 0.5, 0.5], [1, 2, 3, 4, 5, 6]),
    ]


ROBUST = _robust_messages()
ROBUST_BYTES = [serialize_message(m) for m in ROBUST]


def test_robust_messages_cover_several_pose_alignments():
    classes = {pose_padding_class(m.header.frame_id, m.child_frame_id) for m in ROBUST}
    assert len(classes) >= 4, classes
    for m, data in zip(ROBUST, ROBUST_BYTES):
        assert_same_fields(decode_odometry(data), odometry_message_fields(m))


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_every_strict_prefix_is_refused_and_never_crashes_convert(k):
    """Every strict prefix: decoder None (nothing raised); convert gives rclpy's fields or
    InputError('message')."""
    data = ROBUST_BYTES[k]
    assert check_bytes(data) == "decoded"
    for length in range(len(data)):
        prefix = data[:length]
        assert decode_never_raises(prefix) is None, length
        check_bytes(prefix)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x00",
        b"\x00\x01",
        b"\x00\x01\x00",
        b"\x00\x01\x00\x00",
        b"\x01\x00\x00\x00",
        b"\x00\x01\x00\x00" + b"\xff" * 16,
        b"\x00\x01\x00\x00" + b"\x00" * 8,
    ],
)
def test_empty_and_tiny_buffers_are_reported_as_undeserializable(data):
    assert decode_never_raises(data) is None
    assert check_bytes(data) == "declined, InputError(message)"
    with pytest.raises(InputError) as e:
        convert.odometry_to_state(data, "world", "base_link")
    assert e.value.field == "message"


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_big_endian_encapsulation_is_left_to_rclpy(k):
    data = ROBUST_BYTES[k]
    big = data[:1] + b"\x00" + data[2:]
    assert decode_never_raises(big) is None
    check_bytes(big)


HUGE = [0, 1, 2, 3, 4, 5, 8, 13, 64, 1000, 2**16, 2**31 - 1, 2**31, 2**32 - 8, 2**32 - 1]


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_string_lengths_overwritten_never_raise_from_the_decoder(k):
    """frame_id's or child_frame_id's length overwritten with any uint32 (a length that runs
    past the buffer is refused)."""
    msg, data = ROBUST[k], ROBUST_BYTES[k]
    frame_at = 12
    child_at = 4 + (8 + 4 + len(msg.header.frame_id.encode()) + 1 + 3) // 4 * 4
    assert struct.unpack_from("<I", data, child_at)[0] == len(msg.child_frame_id.encode()) + 1
    for pos in (frame_at, child_at):
        for value in HUGE + [len(data), len(data) - pos - 4, len(data) - pos - 3]:
            bad = put_u32(data, pos, value)
            check_bytes(bad)
            if pos + 4 + value > len(data):
                assert decode_odometry(bad) is None, (pos, value)


@pytest.mark.parametrize("which", ["frame_id", "child_frame_id"])
@pytest.mark.parametrize("k", [0, 2, 3])
def test_string_without_its_terminating_nul_is_left_to_rclpy(k, which):
    """The NUL after a header string overwritten: the decoder declines (no NUL where the length
    says) and convert returns rclpy's reading of the string (the length's bytes)."""
    msg, data = ROBUST[k], bytearray(ROBUST_BYTES[k])
    frame_b = msg.header.frame_id.encode()
    if which == "frame_id":
        nul = 16 + len(frame_b)
    else:
        child_at = 4 + (8 + 4 + len(frame_b) + 1 + 3) // 4 * 4
        nul = child_at + 4 + len(msg.child_frame_id.encode())
    assert data[nul] == 0
    data[nul] = ord("X")
    data = bytes(data)
    assert decode_odometry(data) is None
    assert check_bytes(data) == "declined, rclpy fallback"
    f = convert.odometry_fields(data)
    got = f.frame_id if which == "frame_id" else f.child_frame_id
    want = msg.header.frame_id if which == "frame_id" else msg.child_frame_id
    assert got == want + "X"
    with pytest.raises(InputError) as e:
        convert.odometry_to_state(data, msg.header.frame_id, msg.child_frame_id)
    assert e.value.field == ("header.frame_id" if which == "frame_id" else "child_frame_id")


def test_invalid_utf8_frame_id_is_left_to_rclpy():
    """The decoder declines; rclpy's string (replacement character) is what convert returns."""
    data = bytearray(ROBUST_BYTES[0])
    assert data[16:22] == b"world\x00"
    data[16] = 0xFF
    data = bytes(data)
    assert decode_odometry(data) is None
    assert convert.odometry_fields(data).frame_id == "\ufffdorld"
    with pytest.raises(InputError) as e:
        convert.odometry_to_state(data, "world")
    assert e.value.field == "header.frame_id"


def _embedded_nul_cases():
    data = ROBUST_BYTES[0]  # frame_id "world", child "base_link"
    assert data[12:22] == b"\x06\x00\x00\x00world\x00"
    inner = bytearray(data)
    inner[18] = 0  # "wo\0ld\0"
    padded = bytearray(data)
    padded[22] = 0  # the padding byte after "world\0"
    padded[12:16] = struct.pack("<I", 7)  # length 7: "world\0\0"
    return [
        pytest.param(bytes(inner), "wo", id="nul-inside"),
        pytest.param(bytes(padded), "world", id="length-over-nul-padding"),
    ]


@pytest.mark.parametrize("data, rclpy_frame", _embedded_nul_cases())
def test_string_with_an_embedded_nul_decodes_like_rclpy(data, rclpy_frame):
    """A frame_id whose bytes hold a NUL before the terminating one: rclpy reads up to the first
    NUL; the decoder must return that too (or decline and leave it to rclpy)."""
    ref = rclpy_fields(data)
    assert ref is not None and ref.frame_id == rclpy_frame
    assert_same_fields(convert.odometry_fields(data), ref)
    dec = decode_odometry(data)
    assert dec is None or dec.frame_id == rclpy_frame


@PROPERTY
@given(
    k=st.integers(0, len(ROBUST) - 1),
    flips=FLIPS,
    stomps=STOMPS,
    cut=st.one_of(st.none(), st.integers(0, 800)),
)
def test_corrupt_bytes_never_raise_from_the_decoder_and_only_input_error_from_convert(k, flips, stomps, cut):
    """Random byte flips, 4-byte words overwritten with extreme values, optionally truncated."""
    data = corrupt(ROBUST_BYTES[k], flips, stomps)
    data = data if cut is None else data[:cut]
    event(check_bytes(data))


# -- 4. errors through the bytes path name the same field as through the message --------------
def input_error(source, world="world", body="base_link", epoch=0) -> InputError:
    with pytest.raises(InputError) as e:
        convert.odometry_to_state(source, world, body, epoch)
    return e.value


GOOD_POSE = [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]
GOOD_TWIST = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]


def _bad(index, value, pose=GOOD_POSE, twist=GOOD_TWIST):
    values = list(pose) + list(twist)
    values[index] = value
    return values[:7], values[7:]


BAD_CASES = {
    # name: (frame_id, child_frame_id, pose, twist, field)
    "wrong frame_id": ("map", "base_link", GOOD_POSE, GOOD_TWIST, "header.frame_id"),
    "non-ASCII frame_id": ("wörld", "base_link", GOOD_POSE, GOOD_TWIST, "header.frame_id"),
    "empty frame_id": ("", "base_link", GOOD_POSE, GOOD_TWIST, "header.frame_id"),
    "wrong child_frame_id": ("world", "body", GOOD_POSE, GOOD_TWIST, "child_frame_id"),
    "empty child_frame_id": ("world", "", GOOD_POSE, GOOD_TWIST, "child_frame_id"),
    "NaN in position": ("world", "base_link", *_bad(1, math.nan), "pose.pose.position"),
    "NaN payload in position": (
        "world",
        "base_link",
        *_bad(2, bits_to_double(0xFFF8DEADBEEF0001)),
        "pose.pose.position",
    ),
    "zero quaternion": (
        "world",
        "base_link",
        [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0],
        GOOD_TWIST,
        "pose.pose.orientation",
    ),
    "long quaternion": ("world", "base_link", *_bad(6, 1.002), "pose.pose.orientation"),
    "inf in quaternion": ("world", "base_link", *_bad(3, math.inf), "pose.pose.orientation"),
    "-inf in twist.linear": ("world", "base_link", *_bad(8, -math.inf), "twist.twist.linear"),
    "inf in twist.angular": ("world", "base_link", *_bad(12, math.inf), "twist.twist.angular"),
    "NaN in twist.angular": ("world", "base_link", *_bad(10, math.nan), "twist.twist.angular"),
    # the first bad field wins: frames before values, position before the twist
    "wrong frame_id and NaN": ("map", "body", *_bad(0, math.nan), "header.frame_id"),
    "wrong child and zero quaternion": ("world", "body", [0.0] * 7, GOOD_TWIST, "child_frame_id"),
    "NaN position and inf twist": (
        "world",
        "base_link",
        *_bad(0, math.nan, twist=[math.inf] * 6),
        "pose.pose.position",
    ),
}


@pytest.mark.parametrize("name", list(BAD_CASES))
def test_errors_name_the_same_field_through_bytes_and_message(name):
    frame, child, pose, twist, field = BAD_CASES[name]
    for epoch in (0, 1_700_000_000):
        msg = make_odom(frame, child, 1_700_000_123, 5, pose, twist)
        data = serialize_message(msg)
        assert decode_odometry(data) is not None  # the fast path reports it
        e = input_error(data, epoch=epoch)
        m = input_error(msg, epoch=epoch)
        assert e.field == m.field == field
        assert str(e) == str(m)
        assert field in str(e)
    if field == "header.frame_id":
        assert str(e) == f"header.frame_id is '{frame}', expected 'world'"
    elif field == "child_frame_id":
        assert str(e) == f"child_frame_id is '{child}', expected 'base_link'"
    elif name == "zero quaternion":
        assert str(e) == "pose.pose.orientation must be a unit quaternion, got norm 0"


def test_frames_are_not_checked_when_not_given():
    msg = make_odom("anything", "else", 10, 20, GOOD_POSE, GOOD_TWIST)
    data = serialize_message(msg)
    assert_same_state(convert.odometry_to_state(data), convert.odometry_to_state(msg))
    t, state = convert.odometry_to_state(data, None, None, 10)
    assert t == 20e-9 and state.position.tolist() == [1.0, 2.0, 3.0]
    assert input_error(data, "world", None).field == "header.frame_id"
    assert input_error(data, None, "base_link").field == "child_frame_id"


@pytest.mark.parametrize("k", range(len(ROBUST)))
def test_errors_through_the_rclpy_fallback_name_the_same_field(k):
    """Bytes the decoder declines (frame_id without its NUL) still report the value fields."""
    msg = ROBUST[k]
    data = bytearray(serialize_message(msg))
    nul = 16 + len(msg.header.frame_id.encode())
    data[nul] = ord("X")
    data = bytes(data)
    assert decode_odometry(data) is None
    fixed = make_odom(
        msg.header.frame_id + "X", msg.child_frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec
    )
    fixed.pose, fixed.twist = msg.pose, msg.twist
    try:
        want = convert.odometry_to_state(fixed, msg.header.frame_id + "X", msg.child_frame_id)
    except InputError as m:
        e = input_error(data, msg.header.frame_id + "X", msg.child_frame_id)
        assert (e.field, str(e)) == (m.field, str(m))
    else:
        assert_same_state(
            convert.odometry_to_state(data, msg.header.frame_id + "X", msg.child_frame_id), want
        )
