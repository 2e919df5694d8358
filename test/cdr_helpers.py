"""Shared by the tests of the CDR decoders (test_cdr_trajectory.py, test_cdr_odometry.py):
hypothesis settings, the integer and header-string strategies, and doubles by bit pattern."""

import struct

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

PROPERTY = settings(
    max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)

INT32 = st.integers(-(2**31), 2**31 - 1)
UINT32 = st.integers(0, 2**32 - 1)
# header strings: anything UTF-8 can carry except NUL (a C string ends there)
TEXT = st.characters(exclude_categories=("Cs",), exclude_characters="\x00")

# raw bit patterns the float paths must carry unchanged
SPECIAL_BITS = np.array(
    [
        0x0000000000000000,
        0x8000000000000000,  # +0.0, -0.0
        0x7FF0000000000000,
        0xFFF0000000000000,  # +inf, -inf
        0x7FF8000000000000,
        0xFFF8000000000000,  # quiet NaN, negative quiet NaN
        0x7FF0000000000001,
        0x7FF4000000000000,  # signalling NaNs
        0x7FFFFFFFFFFFFFFF,
        0xFFF8DEADBEEF0001,  # NaN payloads
        0x0000000000000001,
        0x800FFFFFFFFFFFFF,  # smallest subnormal, largest negative subnormal
        0x0010000000000000,
        0x7FEFFFFFFFFFFFFF,  # smallest normal, largest finite
        0xFFEFFFFFFFFFFFFF,
        0x3FF0000000000000,  # most negative finite, 1.0
    ],
    dtype=np.uint64,
)


def bits_to_double(u: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", u))[0]


def double_bits(x: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", x))[0]


ANY_DOUBLE = st.one_of(
    st.floats(width=64),
    st.sampled_from([bits_to_double(int(u)) for u in SPECIAL_BITS]),
    st.integers(0, 2**64 - 1).map(bits_to_double),
)


def put_u32(data: bytes, pos: int, value: int) -> bytes:
    return data[:pos] + struct.pack("<I", value) + data[pos + 4 :]


# corruption: bytes flipped by a mask, 4-byte words overwritten with extreme counts
FLIPS = st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), min_size=1, max_size=8)
STOMPS = st.lists(
    st.tuples(st.integers(0, 10**6), st.sampled_from([0, 1, 2, 3, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF])),
    max_size=3,
)


def corrupt(data: bytes, flips, stomps) -> bytes:
    out = bytearray(data)
    for pos, mask in flips:
        out[pos % len(out)] ^= mask
    for pos, value in stomps:
        pos = pos % (len(out) // 4) * 4
        out[pos : pos + 4] = struct.pack("<I", value)
    return bytes(out)


@st.composite
def double_table(draw, rows: int, cols: int, finite: bool = False) -> np.ndarray:
    """(rows, cols) float64: a seeded mix of random bit patterns, wide-range normals and
    special values (or finite values only), plus a few values drawn by hypothesis."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    size = rows * cols
    wide = rng.standard_normal(size) * 10.0 ** rng.integers(-320, 300, size)
    if finite:
        a = np.where(rng.random(size) < 0.8, rng.standard_normal(size) * 10.0, wide)
        override = st.floats(allow_nan=False, allow_infinity=False, width=64)
    else:
        raw = np.frombuffer(rng.bytes(8 * size), np.uint64)
        special = SPECIAL_BITS[rng.integers(0, SPECIAL_BITS.size, size)]
        bits = np.choose(rng.integers(0, 3, size), [raw, wide.view(np.uint64), special])
        a = bits.view(np.float64)
        override = ANY_DOUBLE
    a = a.reshape(rows, cols).copy()
    if size:
        for idx, v in draw(st.lists(st.tuples(st.integers(0, size - 1), override), max_size=6)):
            a.flat[idx] = v
    return a
