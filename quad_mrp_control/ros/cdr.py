"""A sequential reader of serialized ROS 2 messages (OMG XCDR1, as Fast DDS writes them),
for the decoders in :mod:`.cdr_trajectory` and :mod:`.cdr_odometry`.

Layout: a 4-byte encapsulation header (``00 01`` = little endian), then the
fields in declaration order, each primitive aligned to its size relative to
the byte after the header; strings are a uint32 length (including the NUL)
and the bytes; sequences a uint32 count and the elements.
"""

from __future__ import annotations

import struct

CDR_LE = b"\x00\x01"  # encapsulation of little-endian CDR


class Reader:
    """Reads ``data`` from the first byte after the encapsulation header; ``pos`` counts
    from the start of ``data``. Raises ValueError or struct.error on malformed data."""

    def __init__(self, data: bytes):
        self.data, self.pos = data, 4

    @staticmethod
    def accepts(data: bytes) -> bool:
        """Little-endian CDR, the only encoding the decoders read (else: rclpy's)."""
        return len(data) >= 4 and data[:2] == CDR_LE

    def align(self, n: int) -> None:
        self.pos = 4 + (self.pos - 4 + n - 1) // n * n

    def u32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from("<I", self.data, self.pos)
        self.pos += 4
        return v

    def i32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from("<i", self.data, self.pos)
        self.pos += 4
        return v

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data) or self.data[self.pos + n - 1] != 0:
            raise ValueError("bad string (length or terminating NUL)")
        raw = self.data[self.pos : self.pos + n - 1]
        if b"\0" in raw:  # rclpy stops at the first NUL: let it decide
            raise ValueError("NUL inside a string")
        s = raw.decode("utf-8")
        self.pos += n
        return s

    def doubles(self, n: int) -> tuple:
        self.align(8)
        v = struct.unpack_from(f"<{n}d", self.data, self.pos)
        self.pos += 8 * n
        return v

    def header(self) -> tuple[int, int, str]:
        """std_msgs/Header: (stamp.sec, stamp.nanosec, frame_id)."""
        return self.i32(), self.u32(), self.string()
