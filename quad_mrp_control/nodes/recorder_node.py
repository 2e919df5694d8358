"""recorder: a rosbag2 (MCAP, version 9) recorder of the flight's topics, usable beside a real rig.

    ros2 run quad_mrp_control recorder --ros-args -p output:=/path/bag [-p topics:="[odom, /clock]"]
    python -m quad_mrp_control.nodes.recorder_node --ros-args -r __ns:=/uav1 -p segment_s:=5.0

Subscribes each topic of ``topics`` (relative names resolve in the node's
namespace, so ``-r __ns:=/uav1`` records that vehicle) once a publisher of it
is discovered, with ``raw=True``: the CDR bytes go to the bag unchanged,
stamped with the wall-clock receive time (the middleware's
``received_timestamp``, system clock, like ``ros2 bag record`` without
``--use-sim-time``; ``time.time_ns()`` where the middleware gives none). The type comes from the
publishers, the subscription QoS from their offers (reliable / transient_local
only if all of them are; latched topics are recorded), the offers themselves
go into the bag's metadata. A timer repeats the discovery, so topics that
appear later are picked up.

The bag is written in closed segments of ``segment_s`` seconds
(:mod:`quad_mrp_control.tools.recording` explains the layout): on SIGINT or
SIGTERM the node takes what the middleware already received, then closes the
bag completely; a hard kill loses at most the open segment. An unknown
type, publishers that disagree on the type, a write error: a throttled
warning naming the topic, never a crash. On shutdown the node logs what it
wrote per topic, and where.

Exit status: 0 when the bag holds every message the recorder received; 1
when it cannot start (a bad parameter, an output that is not empty);
:data:`EXIT_INCOMPLETE` (3) when it ran but the bag lacks something: a
message lost with a segment that could not be written (a full disk), a
message that could not be written, or a closed segment that ``metadata.yaml``
does not list because its rewrite failed, or a message a publisher sent
that never reached the recorder: a gap in the publisher's sequence numbers
(rmw's ``publication_sequence_number``; a recorder stalled past the writers'
history, :mod:`quad_mrp_control.ros.qos`), counted per topic of one publisher
(``MISSED 1700 messages the publishers sent, never received ...: /odom 170,
...``) and written into the bag's ``metadata.yaml`` (``custom_data``:
``quad_mrp_control.messages_missed``, ``quad_mrp_control.missed.<topic>``).
The last log line then says, at
ERROR, how many messages were lost per topic and why (``LOST 472 of 708
messages: /big 236, /odom 236; why: No space left on device (472)``),
preceded by what is kept for ``mcap recover`` and the complete segments the
metadata lacks (:meth:`~quad_mrp_control.tools.recording.SegmentedBag.report`).
Why 3 and not 1: a caller can tell "no bag" from "a bag with a hole"; both
are failures to the launcher, which prints the recorder's last log lines. Topics that could not be recorded at all (an
unknown type, publishers that disagree) are named in the summary but do not
change the status: nothing of theirs was given to the bag.

Status: a DiagnosticArray on ``/diagnostics`` every ``1/diagnostics_rate``
s (wall time), named ``<node>: recorder``, with the bag's own counts
(:meth:`~quad_mrp_control.tools.recording.SegmentedBag.stats`): messages written
(in total and ``written.<topic>``), in closed segments, lost, missed (sent by
a publisher, never received: ``messages_missed`` and ``missed.<topic>``), segments closed
and failed, write errors (``write_errors.<topic>``) and the last error's
text, bytes on disk, the bag path; topics that cannot be recorded as
``problem.<topic>``. OK; WARN once anything failed; ERROR while the bag cannot
write (the latest write failed and nothing was written since). The recorder
records ``/diagnostics`` too, its own status included: a status counts the
messages written before it was published, so the one it reports for
``/diagnostics`` never includes itself.

Signals: run as a program, the node replaces rclpy's SIGINT/SIGTERM handling
with its own. With rclpy's (7.1.6), SIGINT also raises KeyboardInterrupt in
the main thread, which then tears down (and closes the bag) while rclpy's
signal thread is still at work; about half of such runs here died with
SIGSEGV in a native thread during the close (SIGTERM, which raises nothing,
never did). Here a signal only sets a flag and triggers a guard condition;
the executor runs the shutdown in the main thread, ``run_node`` then destroys
the node, which closes the bag: one thread does it all. A Python signal
handler runs once the executor wakes, which a timer bounds to 0.1 s. A second
signal during the close changes nothing.
"""

from __future__ import annotations

import importlib
import math
import signal
import socket
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import uninstall_signal_handlers

from ..ros import convert
from ..ros.events import quiet_publisher
from ..ros.qos import STREAM_DEPTH
from ..ros.run import StartupError, run_node
from ..ros.throttle import WarnThrottle
from ..tools.recording import (
    RecordingError,
    SegmentedBag,
    TopicInfo,
    TypeCatalog,
    UnknownType,
    check_output,
    qos_from_profile,
    requested_qos,
)
from ..topics import RECORDED_TOPICS

# name: (default, description)
PARAMETERS = {
    "topics": (list(RECORDED_TOPICS), "topics to record; relative names resolve in the node's namespace"),
    "output": ("", "bag directory (absent or empty); default bag_<YYYYmmdd_HHMMSS> in the cwd"),
    "segment_s": (10.0, "s; the bag is closed and re-listed every segment_s (a hard kill loses at most one)"),
    "discovery_period": (0.25, "s between graph discoveries of the topics not yet recorded"),
    "depth": (STREAM_DEPTH, "queue depth of each subscription (KEEP_LAST; the writers' history, ros/qos.py)"),
    "diagnostics_rate": (1.0, "Hz of the recorder's status on /diagnostics (wall time)"),
}
WARN_PERIOD = 10.0
TAKE_PERIOD = (
    0.02  # s between the batches taken from the subscriptions (a depth of 5000 holds 10 s at 500 Hz)
)
EXIT_INCOMPLETE = 3  # the recorder ran, but the bag lacks messages it received (module docstring)
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def _by_time(item) -> int:
    return item[0]


class PolledGroup(CallbackGroup):
    """The recorder's subscriptions and their QoS event handlers: never in the executor's
    wait set. The recorder takes the messages in batches (:meth:`RecorderNode._take`) and
    the events on its discovery timer (:func:`poll_events`). In the wait set, the two event
    handlers rclpy gives each subscription (incompatible QoS, incompatible type) were 40
    waitables the executor re-added and polled in Python on every wake, a few ms each."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def poll_events(sub) -> None:
    """Run the QoS event callbacks of ``sub`` whose status changed since the last poll (what
    the executor would have run; rcl_take_event reads and resets the change)."""
    for h in sub.event_handlers:
        h._ready_to_take_data = True  # rclpy 7.1's EventHandler: take_data takes only when set
        data = h.take_data()
        if data is not None and getattr(data, "total_count_change", 0) > 0:
            h.callback(data)


def message_class(msgtype: str):
    """The Python class of ``pkg/msg/Name`` (what rosidl_runtime_py.get_message does)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class RecorderNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("recorder", **node_kwargs)
        for name, (default, text) in PARAMETERS.items():
            self.declare_parameter(
                name, default, ParameterDescriptor(description=text, read_only=True, dynamic_typing=True)
            )
        self.segment_s = self._positive("segment_s")
        self.discovery_period = self._positive("discovery_period")
        diagnostics_rate = self._positive("diagnostics_rate", "Hz")
        depth = self.get_parameter("depth").value
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            raise StartupError(f"parameter 'depth' = {depth!r}: must be an integer >= 1")
        self.depth = depth
        self.wanted = self._resolve_topics()
        out = self.get_parameter("output").value
        if not isinstance(out, str):
            raise StartupError(f"parameter 'output' = {out!r}: must be a directory path (string)")
        path = Path(out or time.strftime("bag_%Y%m%d_%H%M%S")).expanduser().absolute()
        try:
            check_output(path)
        except RecordingError as e:
            raise StartupError(f"parameter 'output' = {str(path)!r}: {e}; refusing to overwrite") from None

        self.warn = WarnThrottle(self.get_logger(), WARN_PERIOD)
        self.catalog = TypeCatalog()
        self.problems: dict[str, str] = {}  # topic -> why it is not (fully) recorded
        self.subs: dict = {}  # topic -> Subscription
        self.bag = SegmentedBag(path, self.segment_s, on_error=self._on_bag_error)
        try:
            self.bag.open()
        except RecordingError as e:
            raise StartupError(f"parameter 'output' = {str(path)!r}: {e}") from None
        self._closed = False
        self._stop_signal: int | None = None
        self._stop_gc = self.create_guard_condition(self._on_stop)
        # the subscriptions are not in the executor's wait set: a timer takes what they hold
        self._polled = PolledGroup()
        self.create_timer(TAKE_PERIOD, self._take)
        self.create_timer(self.discovery_period, self._discover)
        # also bounds how long a signal waits for the executor to wake (see the module docstring)
        self.create_timer(max(0.01, min(0.1, self.segment_s / 4)), self.bag.rotate_if_due)
        self.pub_diag = quiet_publisher(self, DiagnosticArray, "/diagnostics", 10)
        self.hardware_id = socket.gethostname()  # the machine whose disk the bag is on
        self.statuses_published = 0
        # wall time: the recorder reports whether or not a /clock runs
        self.create_timer(
            1.0 / diagnostics_rate, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"recording {len(self.wanted)} topics into {path} (segments of {self.segment_s:g} s)"
        )
        self._discover()

    # -- parameters --------------------------------------------------------------
    def _positive(self, name: str, unit: str = "seconds") -> float:
        v = self.get_parameter(name).value
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise StartupError(f"parameter '{name}' = {v!r}: must be a number > 0 ({unit})")
        return float(v)

    def _resolve_topics(self) -> list[str]:
        given = self.get_parameter("topics").value
        if given is None:  # `topics:=[]` arrives untyped
            given = []
        if isinstance(given, str):
            given = [given]
        if not isinstance(given, (list, tuple)) or not given or not all(isinstance(t, str) for t in given):
            raise StartupError(f"parameter 'topics' = {given!r}: must be a non-empty list of topic names")
        out = []
        for t in given:
            try:
                name = self.resolve_topic_name(t)
            except Exception as e:
                raise StartupError(f"parameter 'topics': {t!r} is not a valid topic name ({e})") from None
            if name not in out:
                out.append(name)
        return out

    # -- discovery and subscriptions ----------------------------------------------
    def _problem(self, topic: str, text: str) -> None:
        self.problems[topic] = text
        self.warn.warn(topic, f"{topic}: {text}")

    def _discover(self) -> None:
        if self._closed:
            return
        for topic, sub in self.subs.items():
            try:
                poll_events(sub)
            except Exception as e:  # never let one topic stop the recording
                self._problem(topic, f"QoS events: {type(e).__name__}: {e}")
        present = dict(self.get_topic_names_and_types())
        for topic in self.wanted:
            if topic not in present:
                continue
            try:
                if topic in self.subs:
                    self._check_types(topic, present[topic])
                    if topic not in self.bag.unchecked and self.count_publishers(topic) > 1:
                        self.bag.uncheck(topic, "more than one publisher")
                    continue
                infos = self.get_publishers_info_by_topic(topic)
                if infos:  # only subscribers so far: no offer to match yet
                    self._subscribe(topic, infos)
            except Exception as e:  # never let one topic stop the recording
                self._problem(topic, f"not recorded: {type(e).__name__}: {e}")

    def _check_types(self, topic: str, types) -> None:
        mine = self.bag.topics[topic].msgtype
        if set(types) <= {mine}:
            return
        others = sorted({i.topic_type for i in self.get_publishers_info_by_topic(topic)} - {mine})
        if others:
            self._problem(topic, f"publishers disagree on the type: {[mine] + others}; recording {mine} only")

    def _subscribe(self, topic: str, infos) -> None:
        types = sorted({i.topic_type for i in infos})
        if len(types) > 1:
            return self._problem(
                topic, f"publishers disagree on the type: {types}; not recorded until they agree"
            )
        msgtype = types[0]
        hashes = sorted({str(i.topic_type_hash) for i in infos if i.topic_type_hash.version > 0})
        if len(hashes) > 1:
            return self._problem(
                topic, f"publishers of {msgtype} disagree on its definition (hashes {hashes}); not recorded"
            )
        try:
            msgdef, rihs01 = self.catalog.resolve(msgtype, hashes[0] if hashes else None)
            cls = message_class(msgtype)
        except UnknownType as e:
            return self._problem(topic, f"unknown type, not recorded: {e}")
        except (ImportError, AttributeError, ValueError) as e:
            return self._problem(
                topic, f"unknown type, not recorded: no Python type support for {msgtype} ({e})"
            )
        offered = tuple(qos_from_profile(i.qos_profile) for i in infos)
        req = requested_qos(offered)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=(
                ReliabilityPolicy.RELIABLE if req.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
            ),
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL
                if req.durability == "transient_local"
                else DurabilityPolicy.VOLATILE
            ),
        )
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda ev, t=topic: self._problem(
                t,
                f"a publisher's QoS is incompatible with the recording subscription "
                f"({req.reliability}, {req.durability}); its messages are not recorded "
                f"({ev.total_count} incompatible so far)",
            )
        )
        sub = self.create_subscription(
            cls,
            topic,
            lambda data, info, t=topic: self._write(t, data, info),
            qos,
            raw=True,
            event_callbacks=events,
            callback_group=self._polled,  # taken in batches by _take, events by _discover
        )
        self.bag.add_topic(TopicInfo(topic, msgtype, msgdef, rihs01, offered))
        if len(infos) > 1:  # sequence numbers are per writer: no count of what never arrived
            self.bag.uncheck(topic, "more than one publisher")
        self.subs[topic] = sub  # no callback runs before this method returns
        self.problems.pop(topic, None)
        if req.note:
            self.warn.warn(topic, f"{topic}: {req.note}")
        self.get_logger().info(
            f"recording {topic} [{msgtype}] {req.reliability}, {req.durability}, {len(infos)} publisher(s)"
        )

    # -- writing ---------------------------------------------------------------------
    def _take(self) -> int:
        """Write what the middleware holds for every subscription, in receive-time order
        across the topics: one executor wake per ``TAKE_PERIOD`` instead of one per message
        (an executor callback per message cost the recorder about 0.1 ms of CPU, and the
        recorder's CPU is taken from the loop it records on a 2-core machine)."""
        if self._closed:
            return 0
        batch = []
        see = self._see
        for topic, sub in self.subs.items():
            handle, msg_type = sub.handle, sub.msg_type
            for _ in range(self.depth):
                try:
                    with handle:
                        got = handle.take_message(msg_type, True)
                except Exception as e:  # one topic's failure loses that message, not the node
                    self.callback_errors = getattr(self, "callback_errors", 0) + 1
                    self.warn.warn(f"take {topic}", f"{topic}: take failed: {type(e).__name__}: {e}")
                    break
                if got is None:
                    break
                data, info = got
                ts = info.get("received_timestamp", 0) if info else 0
                if info:  # what the publisher sent that never came (a gap in its numbers)
                    see(topic, sub, info.get("publication_sequence_number"))
                batch.append((ts if ts > 0 else time.time_ns(), topic, data))
        batch.sort(key=_by_time)
        write = self.bag.write
        for ts, topic, data in batch:
            try:
                write(topic, ts, data)  # counts, and errors
            except RecordingError as e:
                self.warn.warn(f"write {topic}", f"write error, message dropped: {e}")
        return len(batch)

    def _write(self, topic: str, data: bytes, info=None) -> None:
        # the middleware's arrival time (system clock, ns), not the callback's: a callback
        # that runs late (a busy executor) must not reorder a command before its odometry
        ts = info.get("received_timestamp", 0) if info else 0
        if info:
            self._see(topic, self.subs.get(topic), info.get("publication_sequence_number"))
        try:
            self.bag.write(topic, ts if ts > 0 else time.time_ns(), data)  # counts, and errors
        except RecordingError as e:
            self.warn.warn(f"write {topic}", f"write error, message dropped: {e}")

    def _see(self, topic: str, sub, seq) -> None:
        """The publisher's sequence number ``seq`` to the bag (:meth:`SegmentedBag.see`). A
        number that skips is first checked against the subscription's matched publishers: a
        second writer (a node that joined since the last discovery) is no gap, and ends the
        count of the topic."""
        bag = self.bag
        if seq is None or topic in bag.unchecked:
            return
        last = bag.last_seq.get(topic)
        if last is not None and seq > last + 1 and sub is not None and sub.get_publisher_count() > 1:
            bag.uncheck(topic, "more than one publisher")
            return
        bag.see(topic, seq)

    @property
    def write_errors(self) -> dict[str, int]:
        """Messages per topic that could not be written (the bag counts them)."""
        return self.bag.write_errors

    def _on_bag_error(self, key: str, text: str) -> None:
        self.warn.warn(f"bag {key}", text)

    # -- status -------------------------------------------------------------------------
    def status(self) -> DiagnosticStatus:
        """The recorder's DiagnosticStatus (also published on /diagnostics): the bag's counts."""
        b = self.bag
        level, message = b.health()
        values = {
            "bag": str(b.path),
            **b.stats(),
            "topics_wanted": len(self.wanted),
            "topics_recorded": len(self.subs),
            "callback_errors": getattr(self, "callback_errors", 0),
        }
        for t, n in b.written.items():  # every topic of the bag (add_topic)
            values[f"written.{t}"] = n
        for what, counts in (("lost", b.lost), ("write_errors", b.write_errors), ("missed", b.missed)):
            for t, n in counts.items():
                values[f"{what}.{t}"] = n
        for t, text in self.problems.items():
            values[f"problem.{t}"] = text
        return convert.diagnostic_status(
            f"{self.get_fully_qualified_name()}: recorder", self.hardware_id, LEVELS[level], message, values
        )

    def _publish_diagnostics(self) -> None:
        if self._closed:
            return
        self._take()  # the counts as of now
        self.pub_diag.publish(convert.diagnostic_array(self.get_clock().now().to_msg(), self.status()))
        self.statuses_published += 1

    def _drain(self) -> int:
        """Take what the middleware already holds for us (works after a signal shut the context down)."""
        n = 0
        for topic, sub in self.subs.items():
            for _ in range(self.depth):
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:
                    break
                if got is None:
                    break
                self._write(topic, got[0], got[1] if len(got) > 1 else None)
                n += 1
        return n

    # -- shutdown --------------------------------------------------------------------
    def request_stop(self, signum=None, frame=None) -> None:
        """A signal handler: ask the executor to shut down (never raises, idempotent)."""
        try:
            if self._stop_signal is None:
                self._stop_signal = signum if signum is not None else 0
            self._stop_gc.trigger()
        except Exception:  # the node may be half destroyed already: nothing left to stop
            pass

    def _on_stop(self) -> None:
        try:
            name = signal.Signals(self._stop_signal).name
        except ValueError:
            name = "stop request"
        self.get_logger().info(f"{name}: closing the bag {self.bag.path}")
        self.context.try_shutdown()  # spin returns; run_node then destroys the node

    def close(self) -> None:
        """Write what is pending, close the bag, log what it holds; idempotent."""
        if self._closed:
            return
        self._closed = True
        drained = self._drain()
        self.bag.close()
        # after a signal the context is gone, and rcl would complain that the node's rosout publisher
        # is invalid: log under a name that has no rosout publisher then
        log = (
            self.get_logger()
            if self.context.ok()
            else rclpy.logging.get_logger(self.get_logger().name + ".summary")
        )
        b = self.bag
        lines = [
            f"bag {b.path}: {sum(s.message_count for s in b.segments)} messages in "
            f"{len(b.segments)} file(s)" + (f" ({drained} taken at shutdown)" if drained else "")
        ]
        for topic in self.wanted:
            if topic in b.topics:
                extra = "".join(
                    f", {n} {what}"
                    for what, n in (
                        ("missed (sent, never received)", b.missed.get(topic, 0)),
                        ("lost with a segment", b.lost.get(topic, 0)),
                        ("write errors", self.write_errors.get(topic, 0)),
                    )
                    if n
                )
                if topic in self.problems:
                    extra += f" ({self.problems[topic]})"
                lines.append(f"  {topic}: {b.written.get(topic, 0) - b.lost.get(topic, 0)}{extra}")
            elif topic in self.problems:
                lines.append(f"  {topic}: not recorded ({self.problems[topic]})")
            else:
                lines.append(f"  {topic}: not recorded (no publisher seen)")
        log.info("\n".join(lines))
        loss = b.report()
        if loss:
            log.error("\n".join(loss))

    @property
    def exit_code(self) -> int:
        """0, or :data:`EXIT_INCOMPLETE` when the bag lacks anything it was given."""
        return EXIT_INCOMPLETE if self.bag.incomplete else 0

    def destroy_node(self):
        try:
            self.close()
        finally:
            super().destroy_node()


def _make_node() -> RecorderNode:
    node = RecorderNode()
    uninstall_signal_handlers()  # stops rclpy's signal thread (module docstring)

    def on_signal(signum, frame):
        # the first signal closes the bag; the rest are ignored to the process's end: Python
        # restores the default handlers as it finalises, and a second Ctrl-C arriving then
        # killed a recorder whose bag was complete (exit -2, seen in a clean-clone CI run)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        node.request_stop(signum, frame)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    return node


def main(args=None) -> int:
    return run_node(_make_node, "recorder", args)


if __name__ == "__main__":
    sys.exit(main())
