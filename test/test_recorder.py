"""The bag recorder: what was published comes back from the bag unchanged; SIGINT/SIGTERM close
the bag completely, SIGKILL loses at most the open segment; bad parameters refuse to start; its
status on /diagnostics says what it wrote, and the bag holds that."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Goals, Odometry
from node_helpers import Harness
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int8, String

from quad_mrp_control import diagnostics
from quad_mrp_control.nodes import recorder_node
from quad_mrp_control.nodes.recorder_node import RecorderNode
from quad_mrp_control.ros.run import StartupError
from quad_mrp_control.tools.recording import (
    RecordingError,
    SegmentedBag,
    TopicInfo,
    TypeCatalog,
    ament_prefixes,
    qos_from_profile,
    read_missed,
    requested_qos,
    scan_partial_mcap,
)
from quad_mrp_control.topics import RECORDED_TOPICS

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
OWN_STATUS = "/recorder: recorder"  # the recorder's own status (it records /diagnostics too)


# -- messages with distinct contents --------------------------------------------------


def _odom(i: int) -> Odometry:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + i, 1000 * i + 7
    m.header.frame_id, m.child_frame_id = "world", "base_link"
    m.pose.pose.position.x, m.pose.pose.position.z = 0.25 * i, 5.0 - 0.01 * i
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.angular.y = -0.125 * i
    m.pose.covariance[7] = float(i)
    return m


def _wrench(i: int) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp.sec = i
    m.wrench.force.z, m.wrench.torque.x = 4.5 + i, 1e-3 * i
    return m


def _diag(i: int) -> DiagnosticArray:
    st = DiagnosticStatus(
        level=DiagnosticStatus.WARN,
        name=f"controller_node: {i}",
        message="ok",
        hardware_id="uav",
        values=[KeyValue(key="n", value=str(i))],
    )
    m = DiagnosticArray(status=[st])
    m.header.stamp.sec = i
    return m


def _clock(i: int) -> Clock:
    m = Clock()
    m.clock.sec, m.clock.nanosec = i // 100, (i % 100) * 10_000_000
    return m


# -- reading a bag back ---------------------------------------------------------------------


def _meta(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _read(bag: Path) -> dict[str, list[tuple[int, bytes, object]]]:
    """topic -> [(log time, raw CDR, rosbags-decoded message)], every message decoded."""
    out: dict[str, list] = {}
    with AnyReader([bag]) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, raw, r.deserialize(raw, conn.msgtype)))
    return out


def _topic_meta(meta: dict) -> dict[str, dict]:
    return {x["topic_metadata"]["name"]: x for x in meta["topics_with_message_count"]}


def _own(msg) -> bool:
    """A /diagnostics message of the recorder itself (rosbags- or rclpy-decoded)."""
    return [st.name for st in msg.status] == [OWN_STATUS]


def _values(st) -> dict:
    """A status's values as the launcher and the analysis read them."""
    return diagnostics.parse_values(st.values)


class _Statuses:
    """The recorder's statuses as a node of the test receives them: (level, message, values)."""

    def __init__(self, node):
        self.got: list[tuple[bytes, str, dict]] = []
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 50)

    def _on(self, msg):
        self.got.extend((st.level, st.message, _values(st)) for st in msg.status if st.name == OWN_STATUS)

    def where(self, h: Harness, cond, timeout: float = 20.0):
        """The first status received from now on whose values satisfy ``cond``."""
        start = len(self.got)
        assert h.spin_until(lambda: any(cond(v) for _, _, v in self.got[start:]), timeout=timeout), self.got[
            -2:
        ]
        return next(s for s in self.got[start:] if cond(s[2]))


def _wait_matched(h: Harness, pubs, timeout=30.0):
    assert h.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), timeout=timeout), [
        (p.topic_name, p.get_subscription_count()) for p in pubs
    ]


# -- in process ------------------------------------------------------------------------------


def test_recorded_messages_decode_equal_to_the_published_ones(ros_context, tmp_path):
    bag = tmp_path / "flight"
    src = rclpy.create_node("rec_test_source", context=ros_context)
    mode = src.create_publisher(String, "controller_node/mode", LATCHED)
    mode.publish(String(data="tracking"))  # latched, before the recorder exists
    pubs = {
        "/odom": (src.create_publisher(Odometry, "odom", BEST_EFFORT), _odom),
        "/cmd_wrench": (src.create_publisher(WrenchStamped, "cmd_wrench", RELIABLE), _wrench),
        "/diagnostics": (src.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE), _diag),
    }
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[Parameter("output", value=str(bag)), Parameter("discovery_period", value=0.2)],
    )
    wire = []  # the bytes as they arrive, for comparison
    src.create_subscription(WrenchStamped, "cmd_wrench", wire.append, RELIABLE, raw=True)
    h = Harness(ros_context, src, rec)
    n = 30
    try:
        assert h.spin_until(lambda: set(pubs) | {"/controller_node/mode"} <= set(rec.subs), timeout=30.0)
        # a topic that appears after the recorder started is found by the discovery timer
        pubs["/clock"] = (src.create_publisher(Clock, "/clock", RELIABLE), _clock)
        assert h.spin_until(lambda: "/clock" in rec.subs, timeout=30.0)
        _wait_matched(h, [p for p, _ in pubs.values()] + [mode])
        assert h.spin_until(lambda: pubs["/cmd_wrench"][0].get_subscription_count() == 2, timeout=30.0)
        t0 = time.time_ns()
        for i in range(n):
            for pub, make in pubs.values():
                pub.publish(make(i))
            h.spin_for(0.005)
        want = {t: n for t in pubs} | {"/controller_node/mode": 1}
        # /diagnostics also gets the recorder's own statuses: the test's n are all written once
        # the count reaches n plus every status published so far
        assert h.spin_until(
            lambda: (
                all(
                    rec.bag.written.get(t, 0) >= c + (rec.statuses_published if t == "/diagnostics" else 0)
                    for t, c in want.items()
                )
                and len(wire) == n
            ),
            timeout=20.0,
        ), rec.bag.written
        t1 = time.time_ns()
        hashes = {t: str(src.get_publishers_info_by_topic(t)[0].topic_type_hash) for t in want}
    finally:
        h.close()  # destroys the recorder: bag closed

    got = _read(bag)
    own = [x for x in got["/diagnostics"] if _own(x[2])]
    got["/diagnostics"] = [x for x in got["/diagnostics"] if not _own(x[2])]
    meta = _meta(bag)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["relative_file_paths"] == [f["path"] for f in meta["files"]]
    assert (
        meta["message_count"]
        == sum(want.values()) + len(own)
        == sum(f["message_count"] for f in meta["files"])
    )
    tmeta = _topic_meta(meta)
    for topic, count in want.items():
        assert tmeta[topic]["message_count"] == count + (len(own) if topic == "/diagnostics" else 0)
        offered = tmeta[topic]["topic_metadata"]["offered_qos_profiles"]
        # /diagnostics: the test's publisher and the recorder's own (one participant: both in the
        # graph when the recorder subscribes)
        assert len(offered) == (2 if topic == "/diagnostics" else 1), (topic, offered)
        assert all(q["history"] == "unknown" for q in offered)
        assert tmeta[topic]["topic_metadata"]["type_description_hash"] == hashes[topic]  # rclpy's
    assert tmeta["/odom"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert tmeta["/cmd_wrench"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    latched_qos = tmeta["/controller_node/mode"]["topic_metadata"]["offered_qos_profiles"][0]
    assert latched_qos["durability"] == "transient_local"
    assert latched_qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # infinite, as Jazzy writes it

    assert {t: len(v) for t, v in got.items()} == want
    for topic, (_, make) in pubs.items():
        cls = type(make(0))
        for i, (t, raw, _) in enumerate(got[topic]):
            assert deserialize_message(raw, cls) == make(i), (topic, i)
            assert t0 <= t <= t1  # wall-clock receive time
    assert [raw for _, raw, _ in got["/cmd_wrench"]] == wire  # the CDR bytes unchanged, padding included
    ((_, raw, msg),) = got["/controller_node/mode"]
    assert msg.data == "tracking" and deserialize_message(raw, String).data == "tracking"
    odom = [m for _, _, m in got["/odom"]]
    assert [(m.header.stamp.sec, m.pose.pose.position.x) for m in odom] == [
        (1000 + i, 0.25 * i) for i in range(n)
    ]
    assert got["/diagnostics"][3][2].status[0].values[0].value == "3"


def test_ament_prefixes_add_the_wheels_prefix_that_the_path_lacks(tmp_path):
    """The PyPI wheels' share/ is found without AMENT_PREFIX_PATH; a sourced install stays first."""
    wheels = tmp_path / "venv"
    (wheels / "share" / "ament_index").mkdir(parents=True)
    assert ament_prefixes({}, prefix=str(wheels)) == [str(wheels)]
    assert ament_prefixes({"AMENT_PREFIX_PATH": "/opt/ros/jazzy"}, prefix=str(wheels)) == [
        "/opt/ros/jazzy",
        str(wheels),
    ]
    assert ament_prefixes({"AMENT_PREFIX_PATH": f"{wheels}:/opt/ros/jazzy"}, prefix=str(wheels)) == [
        str(wheels),
        "/opt/ros/jazzy",
    ]
    assert ament_prefixes({}, prefix=str(tmp_path / "plain")) == []  # not an ament prefix


def test_type_missing_from_the_typestore_is_read_from_the_ament_index(ros_context, tmp_path):
    """nav_msgs/msg/Goals is installed but not in rosbags' Jazzy typestore."""
    bag = tmp_path / "goals"
    src = rclpy.create_node("rec_test_goals", context=ros_context)
    pub = src.create_publisher(Goals, "goals", RELIABLE)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(bag)),
            Parameter("topics", value=["goals"]),
            Parameter("discovery_period", value=0.2),
        ],
    )
    h = Harness(ros_context, src, rec)
    msgs = []
    for i in range(3):
        g = Goals(goals=[PoseStamped() for _ in range(i + 1)])
        g.header.frame_id = f"map{i}"
        g.goals[-1].pose.position.y = float(i)
        msgs.append(g)
    try:
        _wait_matched(h, [pub])
        for m in msgs:
            pub.publish(m)
        assert h.spin_until(lambda: rec.bag.written["/goals"] == 3, timeout=20.0)
    finally:
        h.close()
    got = _read(bag)["/goals"]
    assert [deserialize_message(raw, Goals) for _, raw, _ in got] == msgs
    assert [m.header.frame_id for _, _, m in got] == ["map0", "map1", "map2"]


def test_unrecordable_topics_warn_and_the_others_are_recorded(ros_context, tmp_path, monkeypatch):
    """An unknown type and publishers that disagree on the type: named in a warning, no crash."""
    monkeypatch.setattr(recorder_node, "TypeCatalog", lambda: TypeCatalog(prefixes=[]))
    bag = tmp_path / "partial"
    src = rclpy.create_node("rec_test_bad", context=ros_context)
    goals = src.create_publisher(Goals, "goals", RELIABLE)  # unknown without the ament index
    other = Context()  # one participant cannot hold a topic under two types
    rclpy.init(context=other, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    src2 = rclpy.create_node("rec_test_bad2", context=other)
    clash = [src.create_publisher(String, "clash", RELIABLE), src2.create_publisher(Int8, "clash", RELIABLE)]
    odom = src.create_publisher(Odometry, "odom", RELIABLE)
    end = time.monotonic() + 30.0  # both clashing publishers known before the recorder looks
    while len(src.get_publishers_info_by_topic("/clash")) < 2 and time.monotonic() < end:
        time.sleep(0.05)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(bag)),
            Parameter("topics", value=["goals", "clash", "odom"]),
            Parameter("discovery_period", value=0.2),
        ],
    )
    h = Harness(ros_context, src, rec)
    try:
        _wait_matched(h, [odom])
        assert h.spin_until(lambda: {"/goals", "/clash"} <= set(rec.problems), timeout=20.0), rec.problems
        for i in range(5):
            odom.publish(_odom(i))
            goals.publish(Goals())
            clash[0].publish(String(data="x"))
        assert h.spin_until(lambda: rec.bag.written["/odom"] == 5, timeout=20.0)
        # a best-effort publisher joins the reliably recorded topic: it cannot be matched, and says so
        late = src.create_publisher(Odometry, "odom", BEST_EFFORT)
        assert h.spin_until(lambda: "/odom" in rec.problems, timeout=20.0)
        late.publish(_odom(99))
        h.spin_for(0.5)  # a few more discoveries: still no crash
    finally:
        h.close()
        src2.destroy_node()
        rclpy.try_shutdown(context=other)
    assert "unknown type" in rec.problems["/goals"] and "nav_msgs/msg/Goals" in rec.problems["/goals"]
    assert "disagree" in rec.problems["/clash"] and "std_msgs/msg/Int8" in rec.problems["/clash"]
    assert "not recorded until they agree" in rec.problems["/clash"]
    assert "incompatible" in rec.problems["/odom"] and set(rec.subs) == {"/odom"}
    got = _read(bag)
    assert set(got) == {"/odom"} and len(got["/odom"]) == 5


def test_messages_not_yet_taken_are_written_at_close(ros_context, tmp_path):
    """What the middleware already holds when the recorder stops (a signal) goes into the bag."""
    src = rclpy.create_node("rec_test_drain", context=ros_context)
    pub = src.create_publisher(WrenchStamped, "cmd_wrench", RELIABLE)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "drain")),
            Parameter("topics", value=["cmd_wrench"]),
            Parameter("discovery_period", value=0.2),
        ],
    )
    h = Harness(ros_context, src, rec)
    try:
        _wait_matched(h, [pub])
        h.ex.remove_node(rec)  # nobody takes the messages any more
        h.nodes.remove(rec)
        for i in range(25):
            pub.publish(_wrench(i))
        assert pub.wait_for_all_acked(Duration(seconds=20))
        assert rec.bag.written["/cmd_wrench"] == 0
        rec.destroy_node()
    finally:
        h.close()
    got = _read(tmp_path / "drain")["/cmd_wrench"]
    assert [m.wrench.force.z for _, _, m in got] == [4.5 + i for i in range(25)]


def _failing_writes(monkeypatch, n: int) -> list[int]:
    """The next ``n`` bag writes fail with ENOSPC; set ``[0]`` of the result for more."""
    failures = [n]
    real_write = Writer.write

    def disk_full(self, conn, timestamp, data):
        if failures[0] > 0:
            failures[0] -= 1
            raise OSError(28, "No space left on device")
        return real_write(self, conn, timestamp, data)

    monkeypatch.setattr(Writer, "write", disk_full)
    return failures


def test_write_errors_are_named_throttled_and_recording_goes_on(ros_context, tmp_path, monkeypatch):
    _failing_writes(monkeypatch, 3)
    src = rclpy.create_node("rec_test_werr", context=ros_context)
    pub = src.create_publisher(Odometry, "odom", RELIABLE)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "werr")),
            Parameter("topics", value=["odom"]),
            Parameter("discovery_period", value=0.2),
        ],
    )
    warnings = []
    rec.warn.logger = type("L", (), {"warning": lambda self, text: warnings.append(text)})()
    h = Harness(ros_context, src, rec)
    try:
        _wait_matched(h, [pub])
        for i in range(10):
            pub.publish(_odom(i))
        assert h.spin_until(lambda: rec.bag.written["/odom"] == 7, timeout=20.0)
    finally:
        h.close()
    assert rec.write_errors == {"/odom": 3}
    assert len(warnings) == 1 and "/odom" in warnings[0] and "No space left" in warnings[0]
    got = _read(tmp_path / "werr")["/odom"]
    assert [m.header.stamp.sec - 1000 for _, _, m in got] == list(range(3, 10))


def test_status_reports_what_was_written_and_the_bag_holds_it(ros_context, tmp_path):
    bag = tmp_path / "status"
    src = rclpy.create_node("rec_test_status", context=ros_context)
    statuses = _Statuses(src)
    odom = src.create_publisher(Odometry, "odom", RELIABLE)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(bag)),
            Parameter("topics", value=["odom", "/diagnostics"]),
            Parameter("discovery_period", value=0.2),
            Parameter("diagnostics_rate", value=5.0),
            Parameter("segment_s", value=0.5),
        ],
    )
    h = Harness(ros_context, src, rec)
    n = 40
    try:
        _wait_matched(h, [odom])
        assert h.spin_until(lambda: "/diagnostics" in rec.subs, timeout=30.0)  # its own status
        for i in range(n):
            odom.publish(_odom(i))
        level, text, v = statuses.where(h, lambda v: v.get("written./odom") == n)
        # the 0.5 s segment holding them closes: the counts of the closed segments and their bytes
        _, _, v2 = statuses.where(h, lambda v: v["messages_closed"] > v.get("written./diagnostics", 0))
    finally:
        h.close()
    assert level == DiagnosticStatus.OK and text.endswith("segments closed"), text
    assert v["bag"] == str(bag) and v["open"] is True and v["writing"] is True
    assert v["messages_written"] == n + v["written./diagnostics"]
    for x in (v, v2):
        assert x["messages_written"] == x["messages_closed"] + x["messages_lost"] + x["open_segment_messages"]
        assert x["write_errors"] == x["messages_lost"] == x["segments_failed"] == x["metadata_errors"] == 0
        assert x["last_error"] == "" and x["topics_wanted"] == x["topics_recorded"] == 2
    meta, got = _meta(bag), _read(bag)
    assert [deserialize_message(raw, Odometry) for _, raw, _ in got["/odom"]] == [_odom(i) for i in range(n)]
    assert _topic_meta(meta)["/odom"]["message_count"] == n
    # what the status said of the closed segments is what they hold
    k = v2["segments_closed"]
    assert k >= 1 and v2["messages_closed"] == sum(f["message_count"] for f in meta["files"][:k])
    sizes = [(bag / f["path"]).stat().st_size for f in meta["files"]]
    assert sum(sizes[:k]) <= v2["bytes_on_disk"] <= sum(sizes[: k + 1])  # + the open one, as flushed
    # its own statuses are recorded, each counting only the /diagnostics written before it
    own = [_values(m.status[0]) for _, _, m in got["/diagnostics"]]
    assert len(own) == len(got["/diagnostics"]) >= 2 and all(_own(m) for _, _, m in got["/diagnostics"])
    counts = [x.get("written./diagnostics", 0) for x in own]
    assert counts == sorted(counts) and all(c <= i for i, c in enumerate(counts)), counts
    odom_counts = [x.get("written./odom", 0) for x in own]
    assert odom_counts == sorted(odom_counts) and odom_counts[-1] == n, odom_counts


def test_status_warns_after_write_errors_and_is_an_error_while_writes_fail(
    ros_context, tmp_path, monkeypatch
):
    failures = _failing_writes(monkeypatch, 3)
    src = rclpy.create_node("rec_test_status_err", context=ros_context)
    statuses = _Statuses(src)
    pub = src.create_publisher(Odometry, "odom", RELIABLE)
    rec = RecorderNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "err")),
            Parameter("topics", value=["odom"]),
            Parameter("discovery_period", value=0.2),
            Parameter("diagnostics_rate", value=5.0),
        ],
    )
    h = Harness(ros_context, src, rec)
    try:
        _wait_matched(h, [pub])
        for i in range(10):  # 3 fail, then the disk has room again
            pub.publish(_odom(i))
        level, text, warn = statuses.where(h, lambda v: v.get("written./odom") == 7)
        failures[0] = 10**9  # full for good
        for i in range(10, 15):
            pub.publish(_odom(i))
        level2, text2, err = statuses.where(h, lambda v: v["write_errors"] == 8)
        failures[0] = 0
    finally:
        h.close()
    assert level == DiagnosticStatus.WARN and "write errors: 3" in text and "No space left" in text, text
    assert warn["write_errors"] == warn["write_errors./odom"] == 3 and warn["writing"] is True
    assert warn["messages_written"] == 7
    assert "/odom" in warn["last_error"] and "No space left" in warn["last_error"]
    assert level2 == DiagnosticStatus.ERROR and text2.startswith("cannot write: /odom"), text2
    assert err["writing"] is False and err["write_errors./odom"] == 8 and err["messages_written"] == 7
    assert rec.write_errors == {"/odom": 8}
    # a write that fails in the file gives the open segment up: the 7 written into it are lost
    assert err["messages_lost"] == err["lost./odom"] == 7 and err["segments_failed"] == 1
    assert rec.exit_code == recorder_node.EXIT_INCOMPLETE
    meta = _meta(tmp_path / "err")
    assert meta["message_count"] == 0 and meta["files"] == []
    assert sorted(p.name for p in (tmp_path / "err").iterdir()) == ["metadata.yaml"]


def test_relative_topics_resolve_in_the_namespace(ros_context, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rec = RecorderNode(context=ros_context, namespace="/uav1")
    try:
        assert "/uav1/odom" in rec.wanted and "/uav1/controller_node/mode" in rec.wanted
        assert "/clock" in rec.wanted and "/diagnostics" in rec.wanted
        assert len(rec.wanted) == len(RECORDED_TOPICS)
    finally:
        rec.destroy_node()
    (bag,) = tmp_path.iterdir()  # the default output: bag_<date>_<time>
    assert re.fullmatch(r"bag_\d{8}_\d{6}", bag.name)
    assert _meta(bag)["message_count"] == 0  # an empty bag is still a valid bag
    empty = tmp_path / "empty"
    empty.mkdir()  # an existing empty directory is used
    RecorderNode(
        context=ros_context, parameter_overrides=[Parameter("output", value=str(empty))]
    ).destroy_node()
    assert (empty / "metadata.yaml").is_file()


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("segment_s", 0.0, "'segment_s' = 0.0"),
        ("segment_s", -2, "'segment_s' = -2"),
        ("discovery_period", float("inf"), "'discovery_period' = inf"),
        ("depth", 0, "'depth' = 0"),
        ("topics", ["odom", "bad topic!"], "'bad topic!'"),
    ],
)
def test_bad_parameters_refuse_to_start(ros_context, tmp_path, name, value, match):
    with pytest.raises(StartupError, match=match):
        RecorderNode(
            context=ros_context,
            parameter_overrides=[
                Parameter("output", value=str(tmp_path / "b")),
                Parameter(name, value=value),
            ],
        )
    assert not (tmp_path / "b").exists()


# -- the pure part -------------------------------------------------------------------------------


def test_segments_rotate_and_the_metadata_lists_only_closed_ones(tmp_path):
    cat = TypeCatalog()
    msgdef, rihs = cat.resolve("std_msgs/msg/String")
    qos = qos_from_profile(LATCHED)
    now = [0.0]
    bag = SegmentedBag(tmp_path / "seg", 1.0, clock=lambda: now[0])
    bag.open()
    bag.add_topic(TopicInfo("/s", "std_msgs/msg/String", msgdef, rihs, (qos,)))
    for i in range(7):  # 0.0 .. 1.8 s: segment 0 gets 4, segment 1 is open
        bag.write("/s", 10 + i, serialize_message(String(data=str(i))))
        now[0] += 0.3
    meta = _meta(tmp_path / "seg")  # what a hard kill now would leave
    assert meta["relative_file_paths"] == ["seg_0.mcap"] and meta["message_count"] == 4
    assert [m.data for _, _, m in _read(tmp_path / "seg")["/s"]] == ["0", "1", "2", "3"]
    now[0] += 1.0
    assert bag.rotate_if_due()  # a quiet second: the timer closes segment 1
    bag.write("/s", 20, serialize_message(String(data="7")))
    bag.close()
    meta = _meta(tmp_path / "seg")
    assert meta["relative_file_paths"] == ["seg_0.mcap", "seg_1.mcap", "seg_2.mcap"]
    assert [f["message_count"] for f in meta["files"]] == [4, 3, 1]
    assert meta["files"][1]["starting_time"]["nanoseconds_since_epoch"] == 14
    assert meta["files"][1]["duration"]["nanoseconds"] == 2
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 10 and meta["duration"]["nanoseconds"] == 10
    assert [m.data for _, _, m in _read(tmp_path / "seg")["/s"]] == [str(i) for i in range(8)]
    assert sorted(p.name for p in (tmp_path / "seg").iterdir()) == [
        "metadata.yaml",
        "seg_0.mcap",
        "seg_1.mcap",
        "seg_2.mcap",
    ]


def test_a_segment_that_fails_to_close_is_left_out_and_recording_goes_on(tmp_path, monkeypatch):
    real_close = Writer.close
    calls = [0]

    def close_once_failing(self):
        calls[0] += 1
        if calls[0] == 2:
            raise OSError(5, "Input/output error")
        return real_close(self)

    monkeypatch.setattr(Writer, "close", close_once_failing)
    msgdef, rihs = TypeCatalog().resolve("std_msgs/msg/String")
    now, errors = [0.0], []
    bag = SegmentedBag(tmp_path / "io", 1.0, clock=lambda: now[0], on_error=lambda k, t: errors.append(t))
    bag.open()
    bag.add_topic(TopicInfo("/s", "std_msgs/msg/String", msgdef, rihs, (qos_from_profile(RELIABLE),)))
    for i in range(6):  # segments of 2 messages; the second fails
        bag.write("/s", i, serialize_message(String(data=str(i))))
        now[0] += 0.5
    s = bag.stats()
    assert (s["segments_closed"], s["segments_failed"], s["messages_lost"], s["open_segment_messages"]) == (
        1,
        1,
        2,
        2,
    )
    level, text = bag.health()
    assert level == "warn" and "segments lost: 1" in text and "io_1.mcap" in s["last_error"], text
    bag.close()
    assert len(errors) == 1 and "io_1.mcap" in errors[0] and "2 messages lost" in errors[0]
    assert bag.lost == {"/s": 2}
    assert _meta(tmp_path / "io")["relative_file_paths"] == ["io_0.mcap", "io_2.mcap"]
    assert [m.data for _, _, m in _read(tmp_path / "io")["/s"]] == ["0", "1", "4", "5"]


def test_bag_counts_what_it_wrote_and_what_it_could_not(tmp_path, monkeypatch):
    msgdef, rihs = TypeCatalog().resolve("std_msgs/msg/String")
    now, errors = [0.0], []
    bag = SegmentedBag(tmp_path / "n", 1.0, clock=lambda: now[0], on_error=lambda k, t: errors.append(t))
    bag.open()
    for t in ("/a", "/b"):
        bag.add_topic(TopicInfo(t, "std_msgs/msg/String", msgdef, rihs, (qos_from_profile(RELIABLE),)))
    data = [serialize_message(String(data="x" * i)) for i in range(10)]
    for i in range(3):
        bag.write("/a", i, data[i])
    bag.write("/b", 3, data[3])
    assert bag.health() == ("ok", "4 messages, 0 segments closed")
    s = bag.stats()
    assert (s["messages_written"], s["messages_closed"], s["open_segment_messages"]) == (4, 0, 4)
    assert s["segments_closed"] == 0
    assert bag.written == {"/a": 3, "/b": 1} and s["write_errors"] == 0 and s["last_error"] == ""
    now[0] += 1.0
    assert bag.rotate_if_due()
    s = bag.stats()
    assert (s["messages_closed"], s["open_segment_messages"], s["segments_closed"]) == (4, 0, 1)
    assert s["bytes_on_disk"] == (tmp_path / "n" / "n_0.mcap").stat().st_size > 0

    real_write = Writer.write

    def full(self, conn, timestamp, payload):  # the target fails: no space left
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Writer, "write", full)
    for i in range(2):
        with pytest.raises(RecordingError, match="No space left"):
            bag.write("/b", 10 + i, data[4])
    assert bag.write_errors == {"/b": 2} and bag.written == {"/a": 3, "/b": 1}
    level, text = bag.health()
    assert level == "error" and text.startswith("cannot write: /b") and "No space left" in text
    assert bag.failing and bag.stats()["writing"] is False
    monkeypatch.setattr(Writer, "write", real_write)
    bag.write("/a", 12, data[5])  # room again: no longer failing, but it did
    level, text = bag.health()
    assert level == "warn" and "write errors: 2" in text and "No space left" in text and not bag.failing
    s = bag.stats()
    assert s["write_errors"] == 2 and s["writing"] is True and s["last_error"].startswith("/b: ")
    assert (
        s["messages_written"] == 5 == (s["messages_closed"] + s["messages_lost"] + s["open_segment_messages"])
    )
    bag.close()
    s = bag.stats()
    files = sorted((tmp_path / "n").glob("*.mcap"))
    assert [f.name for f in files] == ["n_0.mcap", "n_1.mcap"]
    assert s["bytes_on_disk"] == sum(f.stat().st_size for f in files)
    assert s["messages_closed"] == s["messages_written"] == _meta(tmp_path / "n")["message_count"] == 5
    assert bag.health()[0] == "error" and "closed" in bag.health()[1]  # it can no longer write
    with pytest.raises(RecordingError, match="closed"):
        bag.write("/a", 13, data[0])
    assert bag.stats()["write_errors"] == 3 and errors == []  # on_error: segments and metadata only


def test_gaps_in_a_publishers_sequence_numbers_are_counted_missed_into_the_metadata(tmp_path):
    """A writer's history overwrote what a stalled recorder had not taken: the gap in the
    writer's sequence numbers is what never arrived, counted per topic, on the status, in
    metadata.yaml's custom_data and in the report; the bag is incomplete (exit 3)."""
    msgdef, rihs = TypeCatalog().resolve("std_msgs/msg/String")
    bag = SegmentedBag(tmp_path / "gap", 10.0, clock=lambda: 0.0)
    bag.open()
    for t in ("/odom", "/diagnostics"):
        bag.add_topic(TopicInfo(t, "std_msgs/msg/String", msgdef, rihs, (qos_from_profile(RELIABLE),)))
    data = serialize_message(String(data="x"))
    # /odom: 1..10 seen, 11..252 overwritten in the writer's history, then 253..260
    for seq in [*range(5, 11), *range(253, 261)]:  # what went before 5 is not counted (a late start)
        bag.see("/odom", seq)
        bag.write("/odom", seq, data)
    # /diagnostics: many writers, numbers that do not grow: not a gap, no count after it
    for seq in (1, 2, 1, 7):
        bag.see("/diagnostics", seq)
    assert bag.missed == {"/odom": 242} and "/diagnostics" in bag.unchecked
    assert bag.stats()["messages_missed"] == 242 and bag.incomplete
    level, text = bag.health()
    assert level == "warn" and "missed: 242" in text
    bag.close()
    meta = yaml.safe_load((tmp_path / "gap" / "metadata.yaml").read_text())
    assert read_missed(meta) == {"/odom": 242}
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert custom == {"quad_mrp_control.messages_missed": "242", "quad_mrp_control.missed./odom": "242"}
    assert any(line.startswith("MISSED 242 messages") and "/odom 242" in line for line in bag.report())
    assert len(_read(tmp_path / "gap")["/odom"]) == 14  # the bag reads as before


def test_a_complete_recording_says_it_missed_nothing(tmp_path):
    msgdef, rihs = TypeCatalog().resolve("std_msgs/msg/String")
    bag = SegmentedBag(tmp_path / "full", 10.0, clock=lambda: 0.0)
    bag.open()
    bag.add_topic(TopicInfo("/odom", "std_msgs/msg/String", msgdef, rihs, (qos_from_profile(RELIABLE),)))
    for seq in range(1, 50):
        bag.see("/odom", seq)
        bag.write("/odom", seq, serialize_message(String(data="x")))
    bag.close()
    assert not bag.incomplete and bag.report() == []
    assert read_missed(yaml.safe_load((tmp_path / "full" / "metadata.yaml").read_text())) == {}


def test_requested_qos_follows_the_weakest_publisher():
    rel, be = qos_from_profile(LATCHED), qos_from_profile(BEST_EFFORT)
    assert (requested_qos([rel]).reliability, requested_qos([rel]).durability) == (
        "reliable",
        "transient_local",
    )
    mixed = requested_qos([rel, be])
    assert (mixed.reliability, mixed.durability) == (
        "best_effort",
        "volatile",
    ) and "best effort" in mixed.note


# -- subprocesses ---------------------------------------------------------------------------------


def _env():
    return dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        ),
    )


def _start_recorder(tmp_path, bag: Path, *params: str, fsize: int | None = None) -> subprocess.Popen:
    """The recorder as a program; ``fsize``: its RLIMIT_FSIZE (bytes), SIGXFSZ ignored."""
    args = [
        sys.executable,
        "-m",
        "quad_mrp_control.nodes.recorder_node",
        "--ros-args",
        "-p",
        f"output:={bag}",
        "-p",
        "discovery_period:=0.2",
    ]
    for p in params:
        args += ["-p", p]
    if fsize:  # set in the child, then exec (no preexec_fn: this process has threads)
        args = [
            sys.executable,
            "-c",
            "import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            "n = int(sys.argv[1]); resource.setrlimit(resource.RLIMIT_FSIZE, (n, n)); "
            "os.execv(sys.executable, [sys.executable] + sys.argv[2:])",
            str(fsize),
        ] + args[1:]
    with open(tmp_path / "recorder.log", "w") as log:
        return subprocess.Popen(args, env=_env(), cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)


def _log(tmp_path) -> str:
    return (tmp_path / "recorder.log").read_text()


def _stop(proc: subprocess.Popen, sig) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


@pytest.mark.parametrize(
    "sig, times",
    [(signal.SIGINT, 1), (signal.SIGTERM, 1), (signal.SIGINT, 2)],
    ids=["SIGINT", "SIGTERM", "SIGINT-twice"],
)
def test_signal_closes_a_complete_bag_with_every_message(ros_context, tmp_path, sig, times):
    bag = tmp_path / "sig"
    src = rclpy.create_node("rec_test_sig", context=ros_context)
    mode = src.create_publisher(String, "controller_node/mode", LATCHED)
    mode.publish(String(data="hover"))
    odom = src.create_publisher(Odometry, "odom", RELIABLE)
    wrench = src.create_publisher(WrenchStamped, "cmd_wrench", RELIABLE)
    proc = _start_recorder(tmp_path, bag)
    h = Harness(ros_context, src)
    n = 60
    try:
        _wait_matched(h, [odom, wrench, mode], timeout=60.0)
        for i in range(n):
            odom.publish(_odom(i))
            wrench.publish(_wrench(i))
            time.sleep(0.002)
        # every message is in the recorder's reader queue (reliable, acknowledged) before the signal
        for p in (odom, wrench, mode):
            assert p.wait_for_all_acked(Duration(seconds=20))
        for _ in range(times - 1):  # an impatient user: the close is not cut short
            proc.send_signal(sig)
            time.sleep(0.05)
        rc = _stop(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        h.close()
    assert rc == 0, _log(tmp_path)
    got = _read(bag)
    assert all(_own(m) for _, _, m in got.pop("/diagnostics", []))  # its own statuses, nothing else
    assert {t: len(v) for t, v in got.items()} == {"/odom": n, "/cmd_wrench": n, "/controller_node/mode": 1}
    assert [deserialize_message(raw, Odometry) for _, raw, _ in got["/odom"]] == [_odom(i) for i in range(n)]
    assert [m.wrench.force.z for _, _, m in got["/cmd_wrench"]] == [4.5 + i for i in range(n)]
    assert _topic_meta(_meta(bag))["/odom"]["message_count"] == n
    assert not (bag / ".open_segment").exists()
    assert "/odom: 60" in _log(tmp_path)  # the shutdown summary


def test_sigkill_loses_at_most_the_open_segment(ros_context, tmp_path):
    bag = tmp_path / "kill"
    src = rclpy.create_node("rec_test_kill", context=ros_context)
    odom = src.create_publisher(Odometry, "odom", RELIABLE)
    proc = _start_recorder(tmp_path, bag, "segment_s:=0.5")
    h = Harness(ros_context, src)
    sent = 0
    try:
        _wait_matched(h, [odom], timeout=60.0)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            odom.publish(_odom(sent))
            sent += 1
            time.sleep(0.005)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        h.close()
    meta = _meta(bag)
    assert len(meta["files"]) >= 2, (meta["files"], _log(tmp_path))
    assert all((bag / f).is_file() for f in meta["relative_file_paths"])
    got = _read(bag)["/odom"]
    assert meta["message_count"] == sum(f["message_count"] for f in meta["files"])
    assert len(got) == _topic_meta(meta)["/odom"]["message_count"]
    stamps = [m.header.stamp.sec - 1000 for _, _, m in got]
    assert stamps == list(range(len(got))) and len(got) <= sent  # a prefix: no gaps
    assert [deserialize_message(raw, Odometry) for _, raw, _ in got[:5]] == [_odom(i) for i in range(5)]


def test_a_stopped_recorder_counts_what_the_writers_history_overwrote_and_exits_3(ros_context, tmp_path):
    """SIGSTOP the recorder while a reliable KEEP_LAST(5) writer publishes 3000 messages: the
    writer overwrites what the recorder never acknowledged (it had kept quiet and exited 0).
    The bag's metadata, the recorder's log and its exit code now say how many, exactly.
    (3000: more than the shared-memory transport queues for a stopped reader; 100 all came.)"""
    bag, N = tmp_path / "stall", 3000
    src = rclpy.create_node("rec_test_stall", context=ros_context)
    odom = src.create_publisher(Odometry, "odom", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    proc = _start_recorder(tmp_path, bag)
    h = Harness(ros_context, src)
    stopped = False
    try:
        _wait_matched(h, [odom], timeout=60.0)
        odom.publish(_odom(0))
        assert odom.wait_for_all_acked(Duration(seconds=20))  # the recorder has seen number 1
        proc.send_signal(signal.SIGSTOP)
        stopped = True
        for i in range(1, N):
            odom.publish(_odom(i))
        proc.send_signal(signal.SIGCONT)
        stopped = False
        assert odom.wait_for_all_acked(Duration(seconds=20))
        h.spin_for(0.5)  # the recorder takes them (20 ms batches)
        rc = _stop(proc, signal.SIGINT)
    finally:
        if stopped:
            proc.send_signal(signal.SIGCONT)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        h.close()
    got = _read(bag)["/odom"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    assert 1 + 5 <= len(got) < N  # the first, the writer's last 5 at least; not all
    assert read_missed(meta) == {"/odom": N - len(got)}, (len(got), _log(tmp_path))
    assert rc == recorder_node.EXIT_INCOMPLETE, _log(tmp_path)
    assert f"MISSED {N - len(got)} messages" in _log(tmp_path)


@pytest.mark.parametrize("case", ["segment_s", "output"])
def test_bad_parameter_exits_non_zero_naming_it(tmp_path, case):
    bag = tmp_path / "full"
    bag.mkdir()
    (bag / "precious.mcap").write_text("x")
    if case == "segment_s":
        args = ["-p", f"output:={tmp_path / 'new'}", "-p", "segment_s:=0.0"]
        expect = ["'segment_s' = 0.0"]
    else:
        args = ["-p", f"output:={bag}"]
        expect = ["'output'", str(bag), "not empty"]
    r = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.nodes.recorder_node", "--ros-args", *args],
        env=_env(),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    for e in expect:
        assert e in r.stderr, r.stderr
    assert (bag / "precious.mcap").read_text() == "x" and not (tmp_path / "new").exists()


# -- a full disk ----------------------------------------------------------------------------------
# A real file system that fills up: a tmpfs of a few hundred KiB mounted for the test (root, and a
# sandbox that permits mount). Where mount is refused, the tests that need it are skipped and
# test_a_full_disk_injected_in_the_mcap_file_loses_only_the_open_segment gives the same ENOSPC
# from the MCAP writer's own file object.


@pytest.fixture
def small_fs(tmp_path):
    """``mount(size)`` -> a fresh tmpfs of ``size`` bytes; unmounted at the end, whatever happened."""
    mounted: list[Path] = []

    def mount(size: int) -> Path:
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
            capture_output=True,
            text=True,
            timeout=30,
        )
        if r.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or r.returncode})")
        mounted.append(d)
        return d

    try:
        yield mount
    finally:
        for d in reversed(mounted):
            r = subprocess.run(["umount", str(d)], capture_output=True, text=True, timeout=30)
            if r.returncode != 0:  # a file still open: detach it anyway
                subprocess.run(["umount", "-l", str(d)], capture_output=True, timeout=30)


def _fill(path: Path, leave: int = 0) -> int:
    """Write a ballast file until only ``leave`` bytes are free on ``path``'s file system."""
    st = os.statvfs(path.parent)
    free = st.f_bavail * st.f_frsize
    n = 0
    with open(path, "wb") as f:
        chunk = b"\0" * 4096
        while n < free - leave:
            try:
                n += f.write(chunk[: min(4096, free - leave - n)])
                f.flush()
            except OSError:
                break
    return n


def _string_topic(name: str) -> TopicInfo:
    msgdef, rihs = TypeCatalog().resolve("std_msgs/msg/String")
    return TopicInfo(name, "std_msgs/msg/String", msgdef, rihs, (qos_from_profile(RELIABLE),))


def _files_under(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _check_consistent(bag: Path) -> dict[str, dict[str, int]]:
    """metadata.yaml lists exactly the .mcap files in the bag, each readable with the counts it
    gives; nothing temporary is left. Returns file -> topic -> messages read back."""
    meta = _meta(bag)
    assert sorted(meta["relative_file_paths"]) == sorted(p.name for p in bag.glob("*.mcap"))
    assert not list(bag.rglob("*.tmp")) and not (bag / ".open_segment" / "metadata.reserve").exists()
    per_file = {}
    for f in meta["files"]:
        counts: dict[str, int] = {}
        with AnyReader([bag / f["path"]]) as r:
            for conn, _, _ in r.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
        assert sum(counts.values()) == f["message_count"], f
        per_file[f["path"]] = counts
    totals: dict[str, int] = {}
    for counts in per_file.values():
        for t, n in counts.items():
            totals[t] = totals.get(t, 0) + n
    assert {t: x["message_count"] for t, x in _topic_meta(meta).items() if x["message_count"]} == totals
    assert meta["message_count"] == sum(totals.values())
    return per_file


def _two_topic_bag(path):
    """An open SegmentedBag of 1 s segments on a fake clock (``now[0]``) with the topics /big
    and /small, its error texts, and a 40 kB message: (bag, now, errors, big)."""
    now, errors = [0.0], []
    bag = SegmentedBag(path, 1.0, clock=lambda: now[0], on_error=lambda k, t: errors.append(t))
    bag.open()
    for t in ("/big", "/small"):
        bag.add_topic(_string_topic(t))
    return bag, now, errors, serialize_message(String(data="x" * 40_000))


def _write_step(bag, now, given, big, step: int) -> None:
    """One step of the full-disk tests: a /big and a /small message (a write may fail: the
    bag counts it), counted in ``given``; the fake clock moves a quarter segment on."""
    for t, data in (("/big", big), ("/small", serialize_message(String(data=str(step))))):
        given[t] += 1
        try:
            bag.write(t, step, data)
        except RecordingError:
            pass
    now[0] += 0.25


def test_a_full_disk_loses_what_did_not_fit_and_the_bag_stays_consistent(small_fs):
    """A real file system fills up while segments close: the segments that could not be written
    are counted lost per topic with the reason and deleted (they held only a cut record), every
    closed one stays listed and readable, recording resumes once there is room, and close leaves
    no temporary file."""
    fs = small_fs(1024 * 1024)
    ballast = fs / "ballast"
    bag, now, errors, big = _two_topic_bag(fs / "full")
    given = {"/big": 0, "/small": 0}
    for step in range(80):  # 4 steps a segment: 160 kB; 20 segments in all
        if step == 9:  # 2 segments closed, then the disk is full
            _fill(ballast, leave=20_000)
        if step == 56:  # someone deletes the ballast: room again
            ballast.unlink()
        _write_step(bag, now, given, big, step)
    s = bag.stats()
    bag.close()
    lost = bag.missing()
    assert s["segments_failed"] >= 5 and lost["/big"] >= 20 and lost["/small"] >= 20, (s, lost)
    assert all("No space left on device" in e for e in errors) and errors
    assert bag.incomplete and bag.kept_partial == {}
    assert not (fs / "full" / ".open_segment").exists()  # nothing staged is left
    per_file = _check_consistent(fs / "full")
    assert "full_0.mcap" in per_file and "full_1.mcap" in per_file  # closed before the disk filled
    after = [f for f in per_file if int(f[5:-5]) >= 5]  # closed after the room came back
    assert after, per_file
    held = {t: sum(c.get(t, 0) for c in per_file.values()) for t in given}
    for t in given:  # every message is either in the bag or counted lost
        assert held[t] + lost[t] == given[t], (t, held, lost, given)
    last = bag.report()[-1]
    assert last.startswith(f"LOST {sum(lost.values())} of {sum(given.values())} messages: ")
    assert f"/big {lost['/big']}" in last and f"/small {lost['/small']}" in last
    assert "why: No space left on device" in last


def test_the_metadata_rewrite_gets_the_reserve_on_a_full_disk(small_fs):
    fs = small_fs(512 * 1024)
    now = [0.0]
    bag = SegmentedBag(fs / "r", 1.0, clock=lambda: now[0])
    bag.open()
    bag.add_topic(_string_topic("/s"))
    assert (fs / "r" / ".open_segment" / "metadata.reserve").stat().st_size >= 64 * 1024
    bag.write("/s", 1, serialize_message(String(data="a")))
    now[0] += 1.0
    bag.rotate_if_due()
    _fill(fs / "ballast")  # not a byte left
    bag.add_topic(_string_topic("/t"))  # a new topic: the metadata must be rewritten
    bag.close()
    assert bag.metadata_errors == 0 and not bag.incomplete and bag.report() == []
    assert "/t" in _topic_meta(_meta(fs / "r"))
    _check_consistent(fs / "r")
    assert _files_under(fs / "r") == ["metadata.yaml", "r_0.mcap"]


def test_a_metadata_that_cannot_be_written_keeps_the_last_good_one_and_says_so(tmp_path, monkeypatch):
    from quad_mrp_control.tools import recording

    real_open = open
    full = [False]

    def open_on_a_full_disk(file, mode="r", *args, **kwargs):
        f = real_open(file, mode, *args, **kwargs)
        if full[0] and str(file).endswith("metadata.yaml.tmp"):
            real_write = f.write

            def write(text):  # half of it fits
                real_write(text[: len(text) // 2])
                f.flush()
                raise OSError(28, "No space left on device")

            f.write = write
        return f

    monkeypatch.setattr(recording, "open", open_on_a_full_disk, raising=False)
    now, errors = [0.0], []
    bag = SegmentedBag(tmp_path / "m", 1.0, clock=lambda: now[0], on_error=lambda k, t: errors.append(t))
    bag.open()
    bag.add_topic(_string_topic("/s"))
    (tmp_path / "m" / ".open_segment" / "metadata.reserve").unlink()  # no reserve to give up
    for i in range(6):  # 3 segments of 2; the metadata fails from the 2nd
        if i == 3:
            full[0] = True
        bag.write("/s", i, serialize_message(String(data=str(i))))
        now[0] += 0.5
    assert bag.stats()["segments_unlisted"] == 1 and bag.stats()["metadata_errors"] == 1
    assert not (tmp_path / "m" / "metadata.yaml.tmp").exists()  # removed at once
    bag.close()
    assert bag.stats()["segments_unlisted"] == 2 and bag.metadata_errors == 2
    assert _meta(tmp_path / "m")["relative_file_paths"] == ["m_0.mcap"]  # the last good one
    assert sorted(p.name for p in (tmp_path / "m").glob("*.mcap")) == ["m_0.mcap", "m_1.mcap", "m_2.mcap"]
    assert bag.incomplete and bag.missing() == {}  # nothing lost, but not listed
    (line,) = bag.report()
    assert "metadata.yaml could not be rewritten (No space left on device" in line
    assert "lists 1 of 3 segments: m_1.mcap, m_2.mcap (4 messages)" in line and "reindex" in line
    assert errors and all("metadata.yaml" in e for e in errors)
    assert _files_under(tmp_path / "m") == ["m_0.mcap", "m_1.mcap", "m_2.mcap", "metadata.yaml"]
    full[0] = False  # a later rewrite (here: by hand) lists them all again
    bag._update_metadata()
    assert bag.stats()["segments_unlisted"] == 0 and not bag.incomplete
    _check_consistent(tmp_path / "m")


def test_only_rosbags_own_segment_metadata_failing_still_closes_the_segment(tmp_path, monkeypatch):
    """rosbags writes the MCAP summary, then a metadata.yaml of its own into the staging directory:
    when only that fails (a full disk), the .mcap is complete and is closed as usual."""
    real = Path.write_text

    def fail_metadata(self, *args, **kwargs):
        if self.name == "metadata.yaml.tmp" and ".open_segment" in self.parts:
            raise OSError(28, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", fail_metadata)
    bag = SegmentedBag(tmp_path / "o", 10.0)
    bag.open()
    bag.add_topic(_string_topic("/s"))
    bag.write("/s", 1, serialize_message(String(data="a")))
    bag.close()
    assert not bag.incomplete and bag.segments_failed == 0
    assert _check_consistent(tmp_path / "o") == {"o_0.mcap": {"/s": 1}}
    assert _files_under(tmp_path / "o") == ["metadata.yaml", "o_0.mcap"]


def _closed_segment(tmp_path, n: int, size: int) -> tuple[Path, list[int]]:
    """A closed MCAP of ``n`` String messages of ``size`` bytes on /s, and the offsets at which its
    complete chunk records end."""
    bag = SegmentedBag(tmp_path / "c", 100.0)
    bag.open()
    bag.add_topic(_string_topic("/s"))
    for i in range(n):
        bag.write("/s", i, serialize_message(String(data=str(i % 10) * size)))
    bag.close()
    f = tmp_path / "c" / "c_0.mcap"
    data, pos, ends = f.read_bytes(), 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        pos += 9 + length
        if op == 0x06:
            ends.append(pos)
    return f, ends


def test_scan_partial_mcap_counts_the_messages_of_complete_chunks(tmp_path):
    f, ends = _closed_segment(tmp_path, 30, 100_000)  # chunks of 1 MiB: 11 + 11 + 8 messages
    assert len(ends) == 3
    data = f.read_bytes()
    cut = tmp_path / "cut.mcap"
    for at, want in [
        (ends[0] - 1, {}),
        (ends[0], {"/s": 11}),
        (ends[1] + 50, {"/s": 22}),
        (ends[2], {"/s": 30}),
        (len(data), {"/s": 30}),
        (20, {}),
        (0, {}),
    ]:
        cut.write_bytes(data[:at])
        end, counts = scan_partial_mcap(cut)
        assert counts == want, at
        assert end <= at and (not want or end >= {11: ends[0], 22: ends[1], 30: ends[2]}[want["/s"]])
    cut.write_bytes(b"not an mcap file at all")
    assert scan_partial_mcap(cut) == (0, {})


def test_a_segment_cut_after_complete_chunks_is_kept_for_mcap_recover(small_fs):
    """The disk fills while a segment holds more than one chunk: the complete chunks on disk are
    kept (cut after the last complete record), named, and everything else is cleaned."""
    fs = small_fs(1536 * 1024)
    bag = SegmentedBag(fs / "k", 100.0)
    bag.open()
    bag.add_topic(_string_topic("/s"))
    bag.add_topic(_string_topic("/t"))
    written = 0
    for i in range(40):  # 4 MB: the first 1 MiB chunk fits, the second not
        try:
            bag.write("/s", i, serialize_message(String(data="y" * 100_000)))
            written += 1
        except RecordingError as e:
            assert "No space left on device" in str(e)
    bag.close()
    (rel,) = bag.kept_partial
    kept = fs / "k" / rel
    assert rel == ".open_segment/k_0/k_0.mcap" and bag.kept_partial[rel] == {"/s": 11}
    assert _files_under(fs / "k") == [".open_segment", ".open_segment/k_0", rel, "metadata.yaml"]
    assert scan_partial_mcap(kept) == (kept.stat().st_size, {"/s": 11})  # cut after a whole record
    assert bag.missing()["/s"] == 40 and bag.lost["/s"] == written
    assert any(line.startswith(f"kept {rel}") and "11 of the lost" in line for line in bag.report())
    assert _meta(fs / "k")["files"] == []


def _lost_line(log: str) -> tuple[int, int, dict[str, int], str]:
    """The recorder's last loss line: (lost, given, per topic, why)."""
    m = re.search(r"LOST (\d+) of (\d+) messages: (.*?); why: (.*)", log)
    assert m, log[-3000:]
    per_topic = {t: int(n) for t, n in (x.rsplit(" ", 1) for x in m.group(3).split(", "))}
    return int(m.group(1)), int(m.group(2)), per_topic, m.group(4)


@pytest.mark.parametrize("disk", ["tmpfs", "rlimit"])
def test_recorder_on_a_full_disk_exits_non_zero_naming_the_loss_and_leaves_a_consistent_bag(
    ros_context, tmp_path, small_fs, disk
):
    """The real recorder process given about 4 MB with room for far less: it exits with
    EXIT_INCOMPLETE, its last log line counts the loss per topic with the reason, no temporary
    or staging file is left, and metadata.yaml lists exactly the segments on disk with the counts
    rosbags reads back; what the bag holds plus what it says it lost is what was sent.

    ``tmpfs``: a 1.5 MiB file system that fills up (ENOSPC). ``rlimit``: where no file system can
    be mounted, the recorder's RLIMIT_FSIZE of 400 kB (SIGXFSZ ignored, so a write that would
    pass it fails with EFBIG), which a segment of the fast phase passes (Fast DDS then logs that
    its shared-memory transport, whose segments are files too, cannot start, and uses UDP)."""
    if disk == "tmpfs":
        bag, limit, why_want = small_fs(1536 * 1024) / "bag", None, "No space left on device"
    else:
        bag, limit, why_want = tmp_path / "bag", 400_000, "File too large"
    src = rclpy.create_node("rec_test_full", context=ros_context)
    big = src.create_publisher(String, "big", RELIABLE)
    odom = src.create_publisher(Odometry, "odom", RELIABLE)
    proc = _start_recorder(tmp_path, bag, "segment_s:=0.5", "topics:=[big, odom]", fsize=limit)
    h = Harness(ros_context, src)
    sent = 0
    try:
        _wait_matched(h, [big, odom], timeout=60.0)
        for duration, period in ((1.5, 0.05), (2.5, 0.005)):  # 100 kB/s, then about 2 MB/s
            end = time.monotonic() + duration
            while time.monotonic() < end:
                big.publish(String(data=f"{sent:06d}" + "z" * 10_000))
                odom.publish(_odom(sent))
                sent += 1
                time.sleep(period)
        for p in (big, odom):  # the recorder has every message
            assert p.wait_for_all_acked(Duration(seconds=30))
        rc = _stop(proc, signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        h.close()
    log = _log(tmp_path)
    assert rc == recorder_node.EXIT_INCOMPLETE, log[-3000:]
    lost, given, per_topic, why = _lost_line(log)
    assert log.rstrip().splitlines()[-1].endswith(f"why: {why}")  # the last line
    assert given == 2 * sent and lost == sum(per_topic.values()) and why_want in why, why
    assert per_topic.get("/big", 0) > sent // 3  # much of it did not fit
    # a segment whose complete chunks reached the disk (only its summary did not fit) is kept for
    # `mcap recover`, named in the log; nothing else is left beside the listed segments
    kept = {f: int(n) for f, n in re.findall(r"kept (\S+) \(unclosed, not listed\): (\d+) of the lost", log)}
    staged = [str(Path(f).parent) for f in kept]
    assert _files_under(bag) == sorted(
        ["metadata.yaml", *(p.name for p in bag.glob("*.mcap")), *kept, *staged]
        + ([".open_segment"] if kept else [])
    )
    for f, n in kept.items():
        end, counts = scan_partial_mcap(bag / f)
        assert end == (bag / f).stat().st_size and sum(counts.values()) == n
    per_file = _check_consistent(bag)
    assert len(per_file) >= 2, log[-3000:]  # the slow phase fitted
    for t in ("/big", "/odom"):
        held = sum(c.get(t, 0) for c in per_file.values())
        assert held + per_topic.get(t, 0) == sent, (t, held, per_topic, sent)
    got = _read(bag)
    stamps = [m.header.stamp.sec - 1000 for _, _, m in got["/odom"]]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # no message twice


class _Disk:
    """A file system of ``free`` bytes under the MCAP writer's own file object: a write that does
    not fit writes what fits and fails with ENOSPC, as a full disk does."""

    def __init__(self, monkeypatch, free: int):
        from rosbags.rosbag2 import storage_mcap

        self.free = free
        disk, real_init = self, storage_mcap.McapWriter.__init__

        class File:
            def __init__(self, f):
                self.f = f

            def write(self, b):
                n = min(len(b), disk.free)
                self.f.write(bytes(b[:n]))
                disk.free -= n
                if n < len(b):
                    self.f.flush()
                    raise OSError(28, "No space left on device")
                return n

            def __getattr__(self, name):
                return getattr(self.f, name)

        def init(writer, *args, **kwargs):
            disk.free = max(0, disk.free - 8)  # the header (written before the wrapper)
            real_init(writer, *args, **kwargs)
            writer.bio = File(writer.bio)

        monkeypatch.setattr(storage_mcap.McapWriter, "__init__", init)


def test_a_full_disk_injected_in_the_mcap_file_loses_only_the_open_segment(tmp_path, monkeypatch):
    """The same as on a real small file system, with ENOSPC from the MCAP writer's file object (where
    no tmpfs can be mounted): segments that do not fit are lost and cleaned, the others listed."""
    disk = _Disk(monkeypatch, 400_000)
    bag, now, errors, big = _two_topic_bag(tmp_path / "inj")
    given = {"/big": 0, "/small": 0}
    for step in range(40):  # 4 steps a segment: 160 kB; 2 fit, then 2 more
        # (the file of a failed segment is deleted, which gives nothing back to this disk)
        if step == 24:
            disk.free += 330_000
        _write_step(bag, now, given, big, step)
    bag.close()
    per_file = _check_consistent(tmp_path / "inj")
    assert sorted(per_file) == ["inj_0.mcap", "inj_1.mcap", "inj_5.mcap", "inj_6.mcap"], per_file
    lost = bag.missing()
    assert lost == {"/big": 24, "/small": 24} and bag.segments_failed == 6 and bag.kept_partial == {}
    assert errors and all("No space left on device" in e for e in errors)
    assert _files_under(tmp_path / "inj") == sorted(["metadata.yaml", *per_file])
    assert bag.report()[-1] == "LOST 48 of 80 messages: /big 24, /small 24; why: No space left on device (48)"
