"""Bag recording without ROS: segmented rosbag2 (MCAP, version 9) writing, metadata, QoS, types.

The recorder node (:mod:`quad_mrp_control.nodes.recorder_node`) hands raw CDR bytes
to :class:`SegmentedBag`; everything that decides what goes on disk is here,
without an rclpy import, so it can be tested with a fake clock.

Layout on disk (a multi-file rosbag2 bag, as ``ros2 bag record`` writes
splits)::

    output/
      metadata.yaml          version 9, storage mcap, lists the CLOSED segments only
      output_0.mcap          each segment a complete MCAP file (footer, summary, index)
      output_1.mcap
      .open_segment/output_2/output_2.mcap   the segment being written (no footer yet)
      .open_segment/metadata.reserve         spare bytes for the metadata rewrites on a full disk

Why this design:

- **A hard kill loses at most the open segment.** rosbags' writer keeps the
  current chunk (up to 1 MiB) in memory and writes the MCAP summary only on
  close, so an unclosed file is not readable by ``ros2 bag``/rosbags. Each
  segment is therefore written by its own :class:`rosbags.rosbag2.Writer` in
  a staging directory and closed every ``segment_s`` seconds (or at shutdown);
  only then is its ``.mcap`` fsynced and moved (``os.replace``, same file
  system) into the bag directory, and ``metadata.yaml`` rewritten atomically
  (temporary file, fsync, ``os.replace``, fsync of the directory). At every
  instant ``metadata.yaml`` lists complete files only; an interrupted rename
  leaves at most an unlisted file, never a listed broken one. The staging
  directory is hidden inside the bag so the bag stays one directory; rosbag2
  reads ``metadata.yaml`` and never looks into it. A killed recorder leaves
  the partial file there (``mcap recover`` can salvage its flushed chunks).
- **A full disk loses what did not fit, never what was closed.** A segment
  whose file write fails (rosbags flushes a chunk, or the summary at close)
  is given up at once: its file may hold half a record, so it is never
  closed, moved or listed; its messages are counted lost per topic with the
  reason. Its staging file is deleted (it holds the space the next segment
  needs) unless complete chunks were flushed before the failure: then it is
  cut after its last complete record and kept in the staging directory for
  ``mcap recover``, and :meth:`SegmentedBag.report` names it. When only
  rosbags' own per-segment ``metadata.yaml`` (written after the MCAP
  summary) fails, the ``.mcap`` is complete and is closed as usual.
  ``metadata.yaml`` is rewritten after every close from the closed segments,
  so it lists every closed file; a spare file in the staging directory
  (:data:`METADATA_RESERVE` bytes at least, twice the metadata once that is
  larger) is given up to let that rewrite succeed on a full disk. If it
  still fails, the temporary file is removed, the last good
  ``metadata.yaml`` stays (it lists complete files only) and the complete
  segments it lacks are named (``ros2 bag reindex`` lists them). ``close``
  leaves no temporary file: no ``metadata.yaml.tmp``, no reserve, no
  staging directory unless it holds a kept partial segment.
- **Segments open lazily** (at their first message) so an idle recorder does
  not produce empty files; a segment's age is measured from its first
  message, and the node's timer closes it when due even if no further message
  arrives.
- **One QoS list per topic for the whole bag.** rosbags' multi-file reader
  matches each file's channel to the ``metadata.yaml`` topic by name, type
  *and* offered QoS; a file whose channel QoS differed would be skipped
  silently. The offered profiles are fixed when the topic is added (the
  publishers present at subscription time, which is what ``ros2 bag record``
  stores too) and every segment writes exactly those.
- **Metadata as rosbag2 Jazzy writes it**: the v9 QoS form (policy names,
  ``history: unknown``/``depth: 0`` for remote endpoints, infinite durations
  as ``9223372036 s 854775807 ns``), ``type_description_hash`` per topic,
  per-file ``starting_time``/``duration``/``message_count``, empty
  compression, ``ros_distro: jazzy``; ``custom_data`` holds the count of messages the
  publishers sent that the recorder never got (``quad_mrp_control.messages_missed``, and
  ``quad_mrp_control.missed.<topic>`` per topic: :meth:`SegmentedBag.see`). Topics that got
  no message are listed with count 0, as rosbag2 lists subscribed topics.
- Message definitions and RIHS01 hashes come from rosbags' Jazzy typestore
  (identical to rclpy's); a type missing there is parsed from its ``.msg``
  file in the ament index (``share/<pkg>/msg/<Name>.msg`` under
  ``AMENT_PREFIX_PATH``), dependencies included. The hash must equal the one
  the publishers announce, else the topic is refused (its bytes could not be
  decoded with the stored definition).
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import Nodetype

BAG_VERSION = 9
ROS_DISTRO = "jazzy"
STAGING_DIR = ".open_segment"
RESERVE_NAME = "metadata.reserve"  # in STAGING_DIR: space kept for the last metadata.yaml rewrites
METADATA_RESERVE = 64 * 1024  # bytes, at least; twice the latest metadata.yaml when larger


class RecordingError(RuntimeError):
    """A recording step failed; the text names what (topic, file) and why."""


class UnknownType(RecordingError):
    """No usable message definition for a topic's type."""


# -- QoS ----------------------------------------------------------------------


def _policy(enum, value):
    """rclpy policy (IntEnum, or anything with ``.name``) -> the rosbags enum of the same name."""
    name = getattr(value, "name", None)
    if name is None:
        return enum(int(value))
    return enum.__members__.get(name.upper(), enum.UNKNOWN)


def _time(duration) -> QosTime:
    ns = duration if isinstance(duration, int) else int(duration.nanoseconds)
    sec, nsec = divmod(ns, 10**9)
    return QosTime(sec, nsec)


def qos_from_profile(profile) -> Qos:
    """An endpoint's QoS (an rclpy ``QoSProfile``) as rosbags stores it.

    rclpy's infinite duration (2^63 - 1 ns) becomes ``9223372036 s
    854775807 ns``, which is ``RMW_DURATION_INFINITE`` and what rosbag2 Jazzy
    writes for it.
    """
    return Qos(
        history=_policy(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=_policy(QosReliability, profile.reliability),
        durability=_policy(QosDurability, profile.durability),
        deadline=_time(profile.deadline),
        lifespan=_time(profile.lifespan),
        liveliness=_policy(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_to_v9(q: Qos) -> dict:
    """One offered profile as rosbag2 Jazzy (bag version 9) writes it in metadata.yaml."""

    def t(x: QosTime) -> dict:
        return {"sec": x.sec, "nsec": x.nsec}

    return {
        "history": q.history.name.lower(),
        "depth": q.depth,
        "reliability": q.reliability.name.lower(),
        "durability": q.durability.name.lower(),
        "deadline": t(q.deadline),
        "lifespan": t(q.lifespan),
        "liveliness": q.liveliness.name.lower(),
        "liveliness_lease_duration": t(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": q.avoid_ros_namespace_conventions,
    }


@dataclass(frozen=True)
class RequestedQos:
    """What a recording subscription asks for, given the publishers' offers."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "transient_local" | "volatile"
    note: str = ""  # why a mixed set of offers was resolved this way


def requested_qos(offered: Sequence[Qos]) -> RequestedQos:
    """Reliable if every publisher is, transient_local if every publisher is (as rosbag2 does).

    Asking for more than one publisher offers makes the pair incompatible and
    that publisher's messages would not arrive; asking for less only loses the
    guarantee.
    """
    rel = all(q.reliability == QosReliability.RELIABLE for q in offered) and bool(offered)
    tl = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered) and bool(offered)
    notes = []
    if not rel and any(q.reliability == QosReliability.RELIABLE for q in offered):
        notes.append("some publishers are best effort: subscribing best effort")
    if not tl and any(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered):
        notes.append("some publishers are volatile: subscribing volatile, latched samples are not replayed")
    return RequestedQos(
        "reliable" if rel else "best_effort", "transient_local" if tl else "volatile", "; ".join(notes)
    )


# -- message types ------------------------------------------------------------


def _names_in(node) -> Iterable[str]:
    kind, arg = node
    if kind == Nodetype.NAME:
        yield arg
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        yield from _names_in(arg[0])


def ament_prefixes(environ=None, prefix: str | None = None) -> list[str]:
    """``AMENT_PREFIX_PATH``, then this interpreter's prefix if it is an ament prefix.

    The ROS 2 wheels from PyPI install their ``share/`` (message definitions, the
    package index) into the venv without putting it on ``AMENT_PREFIX_PATH``; a
    sourced Jazzy install sets the path, and its entries come first.
    """
    environ = os.environ if environ is None else environ
    prefix = sys.prefix if prefix is None else prefix
    out = [p for p in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if (Path(prefix) / "share" / "ament_index").is_dir() and not any(
        Path(p).resolve() == Path(prefix).resolve() for p in out
    ):
        out.append(prefix)
    return out


class TypeCatalog:
    """Message definition and RIHS01 hash of a type name, as stored in a rosbag2 bag."""

    def __init__(self, prefixes: Sequence[str] | None = None):
        self.store = get_typestore(Stores.ROS2_JAZZY)  # a private copy: register() is local
        self.prefixes = list(ament_prefixes() if prefixes is None else prefixes)
        self.source: dict[str, str] = {}  # type -> .msg file it was read from

    def resolve(self, msgtype: str, expected_hash: str | None = None) -> tuple[str, str]:
        """``(msgdef, rihs01)``; raises :class:`UnknownType` with the reason."""
        if msgtype not in self.store.fielddefs:
            self._load(msgtype)
        rihs01 = self.store.hash_rihs01(msgtype)
        if expected_hash and rihs01 != expected_hash:
            where = self.source.get(msgtype, "rosbags' Jazzy typestore")
            raise UnknownType(
                f"type {msgtype}: the publishers' definition (hash {expected_hash}) "
                f"differs from the one known here ({rihs01}, from {where})"
            )
        msgdef, _ = self.store.generate_msgdef(msgtype, ros_version=2)
        return msgdef, rihs01

    def _find_msg(self, msgtype: str) -> Path:
        parts = msgtype.split("/")
        if len(parts) != 3 or parts[1] != "msg":
            raise UnknownType(f"type {msgtype}: not a message type (pkg/msg/Name)")
        pkg, _, name = parts
        for prefix in self.prefixes:
            f = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
            if f.is_file():
                return f
        raise UnknownType(
            f"type {msgtype}: not in rosbags' Jazzy typestore and no {pkg}/msg/{name}.msg "
            f"in the ament index ({os.pathsep.join(self.prefixes) or 'AMENT_PREFIX_PATH empty'})"
        )

    def _load(self, msgtype: str) -> None:
        typs: dict = {}
        pending = [msgtype]
        while pending:
            t = pending.pop()
            if t in typs or t in self.store.fielddefs:
                continue
            f = self._find_msg(t)
            try:
                parsed = get_types_from_msg(f.read_text(), t)
            except Exception as e:  # a parse error of someone's .msg file
                raise UnknownType(f"type {t}: cannot parse {f}: {e}") from None
            typs.update(parsed)
            self.source[t] = str(f)
            for _consts, fields in parsed.values():
                for _name, node in fields:
                    pending.extend(_names_in(node))
        try:
            self.store.register(typs)
        except Exception as e:
            raise UnknownType(f"type {msgtype}: cannot register its definition: {e}") from None


# -- the segmented bag ----------------------------------------------------------


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    msgdef: str
    rihs01: str
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class SegmentInfo:
    path: str  # file name, relative to the bag directory
    starting_time: int  # ns since epoch, earliest message
    duration: int  # ns, latest - earliest
    message_count: int
    topic_counts: dict[str, int] = field(default_factory=dict)


MISSED_KEY = "quad_mrp_control.messages_missed"  # custom_data: the total missed (a string)
MISSED_TOPIC_KEY = "quad_mrp_control.missed."  # custom_data: + topic name, its missed count


def missed_custom_data(missed: dict[str, int]) -> dict[str, str]:
    """The bag's ``custom_data`` entries of the messages the publishers sent that the recorder
    never got (rosbag2's custom_data maps strings to strings): the total under
    :data:`MISSED_KEY` and one entry per topic that missed any."""
    out = {MISSED_KEY: str(sum(missed.values()))}
    for t, n in sorted(missed.items()):
        out[MISSED_TOPIC_KEY + t] = str(n)
    return out


def read_missed(metadata: dict) -> dict[str, int] | None:
    """``{topic: missed}`` from a ``metadata.yaml`` document written here; None when it
    carries no count (another recorder's bag)."""
    info = (metadata or {}).get("rosbag2_bagfile_information") or {}
    custom = info.get("custom_data") or {}
    if MISSED_KEY not in custom:
        return None
    return {k[len(MISSED_TOPIC_KEY) :]: int(v) for k, v in custom.items() if k.startswith(MISSED_TOPIC_KEY)}


def bag_metadata(
    topics: Iterable[TopicInfo], segments: Sequence[SegmentInfo], missed: dict[str, int] | None = None
) -> dict:
    """The ``metadata.yaml`` document of a bag made of ``segments`` (rosbag2 Jazzy, version 9);
    with ``missed`` (per topic, see :meth:`SegmentedBag.see`), its ``custom_data`` says how many
    messages the publishers sent that are not in the bag because the recorder never got them."""
    counts: dict[str, int] = {}
    for s in segments:
        for t, n in s.topic_counts.items():
            counts[t] = counts.get(t, 0) + n
    total = sum(s.message_count for s in segments)
    start = min((s.starting_time for s in segments), default=0)
    end = max((s.starting_time + s.duration for s in segments), default=0)
    return {
        "rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [qos_to_v9(q) for q in t.offered_qos],
                        "type_description_hash": t.rihs01,
                    },
                    "message_count": counts.get(t.name, 0),
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [s.path for s in segments],
            "files": [
                {
                    "path": s.path,
                    "starting_time": {"nanoseconds_since_epoch": s.starting_time},
                    "duration": {"nanoseconds": s.duration},
                    "message_count": s.message_count,
                }
                for s in segments
            ],
            "custom_data": None if missed is None else missed_custom_data(missed),
            "ros_distro": ROS_DISTRO,
        }
    }


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def check_output(path: Path) -> None:
    """Raise :class:`RecordingError` unless ``path`` is absent or an empty directory."""
    if path.exists() and not path.is_dir():
        raise RecordingError(f"{path} exists and is not a directory")
    if path.is_dir() and any(path.iterdir()):
        raise RecordingError(f"{path} exists and is not empty")


def _u(buf, off: int, n: int) -> int:
    return int.from_bytes(buf[off : off + n], "little")


def scan_partial_mcap(path: Path) -> tuple[int, dict[str, int]]:
    """What ``mcap recover`` could read from an unclosed MCAP file (no summary, maybe cut).

    ``(end, counts)``: the byte offset after the last complete top-level
    record, and the messages per topic in the complete, uncompressed chunks
    (rosbags' writer puts every record of the data section, schemas and
    channels included, into chunks). ``(0, {})`` when the file is not MCAP.
    """
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89MCAP0\r\n":
        return 0, {}
    pos, end = 8, 8
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    while pos + 9 <= len(data):
        op, length = data[pos], _u(data, pos + 1, 8)
        body = pos + 9
        if body + length > len(data):
            break  # cut inside this record
        if op == 0x06:  # chunk
            clen = _u(data, body + 28, 4)
            compression = data[body + 32 : body + 32 + clen]
            rec_len = _u(data, body + 32 + clen, 8)
            q = body + 40 + clen
            if compression:  # not written here: cannot count, keep the file
                counts["?"] = counts.get("?", 0) + 1
            else:
                stop = min(q + rec_len, body + length)
                while q + 9 <= stop:
                    iop, ilen = data[q], _u(data, q + 1, 8)
                    ib = q + 9
                    if iop == 0x04:  # channel: id, schema id, topic
                        topics[_u(data, ib, 2)] = data[ib + 8 : ib + 8 + _u(data, ib + 4, 4)].decode(
                            "utf-8", "replace"
                        )
                    elif iop == 0x05:  # message: channel id first
                        t = topics.get(_u(data, ib, 2), "?")
                        counts[t] = counts.get(t, 0) + 1
                    q = ib + ilen
        elif op == 0x02:  # footer: a closed file
            end = body + length
            break
        pos = end = body + length
    return end, counts


def _remove(path: Path) -> None:
    """Delete a file or a directory tree; absent is fine."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


class SegmentedBag:
    """A rosbag2 directory written as a sequence of closed MCAP segments.

    ``write`` rotates when the open segment is ``segment_s`` old (by
    ``clock``, monotonic seconds); call :meth:`rotate_if_due` periodically so
    a quiet topic set still closes its segment on time. Failures to close a
    segment are reported through ``on_error(key, text)`` and recording goes on
    in a new segment; a failure to write one message raises
    :class:`RecordingError` (the caller decides how loudly to say so). A write
    that fails in the file (``OSError``: a full disk) also gives the open
    segment up, with the messages it held (module docstring).

    The bag counts what it did (:meth:`stats`, :meth:`health`): messages
    written per topic, lost with a segment that failed, write errors
    per topic, failed segments and metadata writes, the last error's text, and
    the bytes of its files; :meth:`report` says what the bag lacks and why,
    :attr:`incomplete` whether it lacks anything. A successful write costs one
    counter increment as before; everything else is counted on the failure
    paths or computed when asked.
    """

    def __init__(
        self,
        path: str | Path,
        segment_s: float,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_error: Callable[[str, str], None] | None = None,
        fsync: bool = True,
    ):
        if not segment_s > 0:
            raise ValueError(f"segment_s must be > 0, got {segment_s!r}")
        self.path = Path(path).absolute()
        self.name = self.path.name
        self.segment_s = float(segment_s)
        self.clock = clock
        self.on_error = on_error or (lambda key, text: None)
        self.fsync = fsync
        self.topics: dict[str, TopicInfo] = {}
        self.segments: list[SegmentInfo] = []
        self.written: dict[str, int] = {}  # per topic, into any segment (closed or open)
        self.lost: dict[str, int] = {}  # per topic, in segments that failed (to close or to write)
        self.write_errors: dict[str, int] = {}  # per topic, messages that could not be written
        self.segments_failed = 0  # segments given up with messages in them
        self.metadata_errors = 0  # metadata.yaml rewrites that failed
        self.last_error = ""  # text of the latest failure of any kind
        self.reasons: dict[str, int] = {}  # why messages were lost or dropped -> how many
        self.kept_partial: dict[str, dict[str, int]] = {}  # kept unclosed file -> recoverable per topic
        self.segments_listed = 0  # closed segments the metadata.yaml on disk lists
        self.last_metadata_error = ""  # why the latest metadata.yaml rewrite failed
        self._metadata_size = 0  # bytes of the latest metadata.yaml written
        self.bytes_closed = 0  # bytes of the closed segment files
        self._written_at_failure = -1  # sum(written) at the latest write error
        self._index = 0
        self._writer: Writer | None = None
        self._conns: dict = {}
        self._opened_at = 0.0
        self._is_open = False
        # the publishers' sequence numbers (see): per topic the last one seen, the ones
        # skipped, and the topics whose numbers are not one writer's (no count)
        self.last_seq: dict[str, int] = {}
        self.missed: dict[str, int] = {}
        self.unchecked: dict[str, str] = {}

    # -- lifecycle ---------------------------------------------------------
    def open(self) -> None:
        check_output(self.path)
        try:
            (self.path / STAGING_DIR).mkdir(parents=True, exist_ok=True)
            self._write_metadata()
        except OSError as e:
            self._remove_temporaries()
            raise RecordingError(f"cannot create the bag {self.path}: {e}") from None
        self._ensure_reserve(METADATA_RESERVE)
        self._is_open = True

    def close(self) -> None:
        """Close the open segment, write the final metadata, remove the temporary files; idempotent."""
        if not self._is_open:
            return
        self._is_open = False
        self._close_segment()
        self._update_metadata()
        self._remove_temporaries()

    @property
    def is_open(self) -> bool:
        return self._is_open

    # -- topics and messages -------------------------------------------------
    def add_topic(self, info: TopicInfo) -> None:
        if info.name in self.topics:
            raise RecordingError(f"topic {info.name} added twice")
        self.topics[info.name] = info
        self.written.setdefault(info.name, 0)

    def see(self, topic: str, seq: int | None) -> int:
        """Count the publisher's sequence number ``seq`` of a message of ``topic`` (the DDS
        writer's, 1, 2, 3, ... per writer: rmw's ``publication_sequence_number``): numbers it
        skipped since the last one seen are messages the publisher sent that never reached
        the recorder (its writer history overwrote them before the recorder acknowledged
        them, or the subscription's queue did), counted in ``missed``. What went before
        the first message seen is not counted (a latched topic's older samples, or a
        recorder started later). Only a topic of one writer can be checked: a number that
        does not grow (a second writer, a restarted one) ends the check of that topic
        (:meth:`uncheck`); so does the node on seeing a second publisher. The number of
        messages it counted missed this time."""
        if seq is None or seq <= 0 or topic in self.unchecked:
            return 0
        last = self.last_seq.get(topic)
        if last is not None and seq <= last:
            self.uncheck(topic, f"sequence number {seq} after {last}: more than one writer")
            return 0
        self.last_seq[topic] = seq
        gap = 0 if last is None else seq - last - 1
        if gap:
            self.missed[topic] = self.missed.get(topic, 0) + gap
            self.last_error = (
                f"{topic}: {gap} messages the publisher sent never reached the recorder "
                f"(sequence {last} -> {seq})"
            )
        return gap

    def uncheck(self, topic: str, why: str) -> None:
        """No further sequence check of ``topic`` (it has more than one writer); what it
        counted missed so far stays."""
        self.unchecked.setdefault(topic, why)

    def write(self, topic: str, timestamp: int, data: bytes) -> None:
        """Append one message to the open segment; :class:`RecordingError` (counted) if it cannot."""
        if not self._is_open:
            raise self._write_failed(topic, f"{topic}: the bag {self.path} is closed", "the bag is closed")
        info = self.topics.get(topic)
        if info is None:
            raise self._write_failed(topic, f"{topic}: not a topic of this bag", "not a topic of the bag")
        self.rotate_if_due()
        try:
            if self._writer is None:
                self._open_segment()
            conn = self._conns.get(topic)
            if conn is None:
                conn = self._conns[topic] = self._writer.add_connection(
                    info.name,
                    info.msgtype,
                    msgdef=info.msgdef,
                    rihs01=info.rihs01,
                    serialization_format="cdr",
                    offered_qos_profiles=info.offered_qos,
                )
            self._writer.write(conn, timestamp, data)
        except Exception as e:
            index = self._index
            if isinstance(e, OSError):  # the file may hold half a record now: give the segment up
                w, self._writer = self._writer, None
                self._give_up_segment(w, e)
            raise self._write_failed(
                topic, f"{topic}: cannot write to segment {index} of {self.path}: {e}", _reason(e)
            ) from None
        self.written[topic] += 1

    def rotate_if_due(self) -> bool:
        """Close the open segment if it is ``segment_s`` old; True if one was closed."""
        if self._writer is not None and self.clock() - self._opened_at >= self.segment_s:
            self._close_segment()
            self._update_metadata()
            return True
        return False

    # -- what the bag did --------------------------------------------------
    def stats(self) -> dict:
        """Counts of the whole recording (plain values; O(topics), for a 1 Hz status).

        ``messages_written`` were handed to a segment writer without error (the
        open segment included); ``messages_closed`` are in closed segments;
        ``messages_lost`` were in segments that failed (to close, or a write
        into them failed in the file); so ``messages_written = messages_closed
        + messages_lost + open_segment_messages``. ``messages_missed``: sent by
        the publishers, never received (:meth:`see`). ``segments_unlisted``: closed
        segments the ``metadata.yaml`` on disk does not list yet (its rewrite
        failed); what a hard kill now would leave is the listed ones.
        ``bytes_on_disk``: the closed segment files, plus the open one as far as
        its writer has flushed it (rosbags keeps the current chunk in memory).
        """
        written = sum(self.written.values())
        lost = sum(self.lost.values())
        closed = sum(s.message_count for s in self.segments)
        return {
            "open": self._is_open,
            "writing": not self.failing,
            "messages_written": written,
            "messages_closed": closed,
            "messages_lost": lost,
            "messages_missed": sum(self.missed.values()),
            "open_segment_messages": written - closed - lost,
            "segments_closed": len(self.segments),
            "segments_failed": self.segments_failed,
            "segments_unlisted": len(self.segments) - self.segments_listed,
            "write_errors": sum(self.write_errors.values()),
            "metadata_errors": self.metadata_errors,
            "last_error": self.last_error,
            "bytes_on_disk": self.bytes_closed + self._open_segment_bytes(),
        }

    @property
    def errors(self) -> int:
        """Failures of any kind so far (messages not written, segments not closed, metadata)."""
        return (
            sum(self.write_errors.values())
            + self.segments_failed
            + self.metadata_errors
            + sum(self.missed.values())
        )

    @property
    def failing(self) -> bool:
        """The bag can no longer write: it is not open, or the latest write failed and no
        message has been written since."""
        return not self._is_open or self._written_at_failure == sum(self.written.values())

    @property
    def incomplete(self) -> bool:
        """The bag lacks something it was given or that was sent for it: a message lost or
        not written, a message a publisher sent that never arrived (:meth:`see`), or a
        closed segment its ``metadata.yaml`` does not list."""
        return bool(self.lost or self.write_errors or self.missed) or self.segments_listed < len(
            self.segments
        )

    def missing(self) -> dict[str, int]:
        """Per topic, messages given to the bag that it does not hold: lost with a segment, or
        not written (a closed segment the metadata does not list is counted by :meth:`report`)."""
        out: dict[str, int] = {}
        for counts in (self.lost, self.write_errors):  # neither holds a zero
            for t, n in counts.items():
                out[t] = out.get(t, 0) + n
        return out

    def report(self) -> list[str]:
        """What the bag lacks and why, one line each; empty when it holds everything it got."""
        lines = []
        for f, counts in self.kept_partial.items():
            lines.append(
                f"kept {f} (unclosed, not listed): {sum(counts.values())} of the lost messages "
                f"are in its complete chunks, `mcap recover` can salvage them"
            )
        unlisted = self.segments[self.segments_listed :]
        if unlisted:
            lines.append(
                f"metadata.yaml could not be rewritten ({self.last_metadata_error}); the last "
                f"good one stays and lists {self.segments_listed} of {len(self.segments)} "
                f"segments: {', '.join(s.path for s in unlisted)} "
                f"({sum(s.message_count for s in unlisted)} messages) are complete but not "
                f"listed (`ros2 bag reindex` lists them)"
            )
        if self.missed:
            lines.append(
                f"MISSED {sum(self.missed.values())} messages the publishers sent, never received "
                "(gaps in their sequence numbers; the writers' history overwrote them before the "
                "recorder took them): " + ", ".join(f"{t} {n}" for t, n in sorted(self.missed.items()))
            )
        missing = self.missing()
        if missing:  # last: the line a reader of the log sees first
            total = sum(missing.values())
            given = sum(self.written.values()) + sum(self.write_errors.values())
            why = "; ".join(f"{r} ({n})" for r, n in sorted(self.reasons.items(), key=lambda x: -x[1]))
            lines.append(
                f"LOST {total} of {given} messages: "
                + ", ".join(f"{t} {n}" for t, n in sorted(missing.items()))
                + f"; why: {why or self.last_error}"
            )
        return lines

    def health(self) -> tuple[str, str]:
        """``("ok" | "warn" | "error", text)``: error while :attr:`failing`, warn once
        anything failed (a message, a segment or the metadata that could not be written)."""
        if not self._is_open:
            return "error", f"the bag {self.path} is closed" + (
                f"; last error: {self.last_error}" if self.last_error else ""
            )
        if self.failing:
            return "error", f"cannot write: {self.last_error}"
        if self.errors:
            return "warn", (
                f"missed: {sum(self.missed.values())}, write errors: {sum(self.write_errors.values())}, "
                f"segments lost: {self.segments_failed}, metadata errors: {self.metadata_errors}; "
                f"last: {self.last_error}"
            )
        return "ok", f"{sum(self.written.values())} messages, {len(self.segments)} segments closed"

    # -- internals ---------------------------------------------------------
    def _write_failed(self, topic: str, text: str, reason: str) -> RecordingError:
        """Count a message that could not be written; the error to raise."""
        self.write_errors[topic] = self.write_errors.get(topic, 0) + 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        self.last_error = text
        self._written_at_failure = sum(self.written.values())
        return RecordingError(text)

    def _open_segment_bytes(self) -> int:
        if self._writer is None:
            return 0
        name = self._segment_name(self._index)
        try:
            return (self.path / STAGING_DIR / name / f"{name}.mcap").stat().st_size
        except OSError:
            return 0

    def _segment_name(self, index: int) -> str:
        return f"{self.name}_{index}"

    def _open_segment(self) -> None:
        staging = self.path / STAGING_DIR / self._segment_name(self._index)
        if staging.exists():  # left by an earlier failure of this index
            shutil.rmtree(staging, ignore_errors=True)
        w = Writer(staging, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            w.open()
        except BaseException:
            _remove(staging)  # a full disk: not even the header fitted
            raise
        self._writer, self._conns, self._opened_at = w, {}, self.clock()

    def _give_up_segment(self, w: Writer | None, e: BaseException) -> None:
        """Abandon the segment of writer ``w`` (taken from the bag) after a failure in its file:
        its messages are lost; its file is deleted unless it has complete chunks, which are
        kept for ``mcap recover``."""
        if w is None:
            return
        name = self._segment_name(self._index)
        staging = self.path / STAGING_DIR / name
        counts = {c.topic: w.counts[c.id] for c in w.connections if w.counts[c.id]}
        try:
            w.abort()
        except Exception:  # its buffered bytes cannot be written either
            pass
        n = sum(counts.values())
        if not n:  # nothing in it: nothing lost, its name is reused
            _remove(staging)
            return
        self._index += 1
        for t, k in counts.items():
            self.lost[t] = self.lost.get(t, 0) + k
        reason = _reason(e)
        self.reasons[reason] = self.reasons.get(reason, 0) + n
        self.segments_failed += 1
        kept = self._keep_recoverable(staging / f"{name}.mcap")
        self.last_error = (
            f"segment {name}.mcap of {self.path} could not be closed, "
            f"{n} messages lost: {e}"
            + (f"; {sum(kept.values())} of them kept in an unclosed file for `mcap recover`" if kept else "")
        )
        self.on_error("segment", self.last_error)

    def _keep_recoverable(self, mcap: Path) -> dict[str, int]:
        """Cut an unclosed segment file after its last complete record and keep it if its
        complete chunks hold messages; else delete its staging directory. What is kept."""
        staging = mcap.parent
        try:
            end, counts = scan_partial_mcap(mcap)
        except OSError:
            end, counts = 0, {}
        if not counts:
            _remove(staging)
            return {}
        try:
            os.truncate(mcap, end)  # the half record is of no use and holds space
            for p in staging.iterdir():  # rosbags' own metadata of it, if any
                if p != mcap:
                    _remove(p)
        except OSError:
            pass
        rel = str(mcap.relative_to(self.path))
        self.kept_partial[rel] = counts
        return counts

    def _close_segment(self) -> None:
        w, self._writer = self._writer, None
        if w is None:
            return
        name = self._segment_name(self._index)
        counts = {c.topic: w.counts[c.id] for c in w.connections}
        staging = self.path / STAGING_DIR / name
        src = staging / f"{name}.mcap"
        try:
            try:
                w.close()
            except Exception:
                # rosbags sets storage to None once the MCAP file is complete (footer written
                # and file closed); what fails after it is its own metadata.yaml of the
                # staging directory, which the bag does not need
                if w.storage is not None:
                    raise
            if self.fsync:
                _fsync(src)
            os.replace(src, self.path / f"{name}.mcap")
        except Exception as e:
            self._give_up_segment(w, e)  # as a failed write does
            return
        self._index += 1
        _remove(staging)
        try:
            self.bytes_closed += (self.path / f"{name}.mcap").stat().st_size
        except OSError:
            pass
        self.segments.append(
            SegmentInfo(
                path=f"{name}.mcap",
                starting_time=w.min_timestamp,
                duration=max(0, w.max_timestamp - w.min_timestamp),
                message_count=sum(counts.values()),
                topic_counts=counts,
            )
        )

    def _update_metadata(self) -> None:
        """Rewrite metadata.yaml; on a full disk give the reserve up and retry once."""
        try:
            self._write_metadata()
        except OSError as e:
            reserve = self.path / STAGING_DIR / RESERVE_NAME
            if not reserve.exists():
                return self._metadata_failed(e)
            _remove(reserve)
            try:
                self._write_metadata()
            except OSError as e2:
                return self._metadata_failed(e2)
        if self._is_open:
            self._ensure_reserve(max(METADATA_RESERVE, 2 * self._metadata_size))

    def _metadata_failed(self, e: OSError) -> None:
        self.metadata_errors += 1
        self.last_metadata_error = _reason(e)
        self.last_error = (
            f"cannot write {self.path / 'metadata.yaml'}: {e}; it lists "
            f"{self.segments_listed} of {len(self.segments)} closed segments"
        )
        self.on_error("metadata", self.last_error)

    def _ensure_reserve(self, size: int) -> None:
        """The spare file for the metadata rewrites, ``size`` bytes if the disk has them."""
        reserve = self.path / STAGING_DIR / RESERVE_NAME
        try:
            if reserve.exists() and reserve.stat().st_size >= size:
                return
            fd = os.open(reserve, os.O_WRONLY | os.O_CREAT, 0o644)
            try:
                os.posix_fallocate(fd, 0, size)
            except OSError:  # no room (or no fallocate): written blocks count
                try:
                    os.ftruncate(fd, 0)
                    os.write(fd, b"\0" * size)
                except OSError:
                    pass
            finally:
                os.close(fd)
        except OSError:
            pass

    def _remove_temporaries(self) -> None:
        """What close leaves: the metadata and the closed segments (and a kept partial segment).
        A failed metadata write removed its own temporary file (:meth:`_write_metadata`)."""
        staging = self.path / STAGING_DIR
        kept = {Path(k).parts[1] for k in self.kept_partial}  # .open_segment/<name>/<name>.mcap
        try:
            for p in staging.iterdir():
                if p.name not in kept:
                    _remove(p)
            staging.rmdir()  # only if empty: a kept partial segment stays
        except OSError:
            pass

    def _write_metadata(self) -> None:
        doc = bag_metadata(self.topics.values(), self.segments, self.missed)
        target = self.path / "metadata.yaml"
        tmp = self.path / "metadata.yaml.tmp"
        text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                if self.fsync:
                    os.fsync(f.fileno())
            os.replace(tmp, target)
        except OSError:
            _remove(tmp)
            raise
        self.segments_listed = len(self.segments)
        self._metadata_size = len(text.encode())
        if self.fsync:
            _fsync(self.path)


def _reason(e: BaseException) -> str:
    """The cause of a failure, short, to count the losses by (``No space left on device``)."""
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return f"{type(e).__name__}: {e}"
