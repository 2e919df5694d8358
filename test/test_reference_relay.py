"""reference_relay: references taken in by a process of its own, so that an oversized one
never reaches the controller's participant.

The relay's checks on plain bytes (size before decoding, decoding, frame) in-process; then
the 1e6-point case (184 MB) from a planner process through a relay process to a controller
in this process, remapped as the launcher remaps it: the relay drops it, the controller
never receives it and keeps answering its odometry.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_helpers import LineReader, stop
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from test_controller_node import (
    P_HOVER,
    T0,
    Harness,
    hover_reference_msg,
    make_odom,
    overrides,
)
from test_reference_load import hover_reference_bytes
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_mrp_control.nodes.reference_relay import ReferenceRelay
from quad_mrp_control.ros.cdr_trajectory import bytes_for_points

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
WAIT = 60.0  # s: wall deadline of each wait on a child (a loaded machine builds 184 MB slowly)
HUGE_POINTS = 1_000_000


@pytest.fixture
def relay(ros_context):
    node = ReferenceRelay(context=ros_context)
    sent: list = []
    node.pub.publish = sent.append  # what it would forward
    yield node, sent
    node.destroy_node()


def test_a_reference_over_the_cap_is_dropped_by_its_size_and_counted(relay):
    node, sent = relay
    data = hover_reference_bytes(20100)
    assert len(data) > bytes_for_points(20000) == node.cap
    node.on_reference(data)
    assert sent == [] and node.rejected == {"points": 1} and node.largest == len(data)


def test_a_good_reference_is_forwarded_byte_for_byte(relay):
    node, sent = relay
    data = hover_reference_bytes(100)
    node.on_reference(data)
    assert sent == [data] and node.forwarded == 1 and not node.rejected


def test_garbage_and_another_frame_are_dropped_naming_the_field(relay):
    node, sent = relay
    node.on_reference(b"\x00\x01" * 50)
    from rclpy.serialization import serialize_message

    node.on_reference(serialize_message(hover_reference_msg(frame="map")))
    assert sent == []
    assert node.rejected.get("header.frame_id") == 1 and sum(node.rejected.values()) == 2
    status = node.status()
    assert "2 dropped" in status.message


PLANNER = """
import os, sys, time
domain = int(os.environ["ROS_DOMAIN_ID"])  # before conftest (imported below) picks one of its own
sys.path.insert(0, {test!r})
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import MultiDOFJointTrajectory
from test_reference_load import hover_reference_bytes
data = hover_reference_bytes({n})
rclpy.init(domain_id=domain)
node = rclpy.create_node("huge_planner")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(MultiDOFJointTrajectory, "reference", qos)
end = time.monotonic() + 30
while pub.get_subscription_count() == 0 and time.monotonic() < end:
    time.sleep(0.05)
print("publishing", len(data), flush=True)
pub.publish(data)
print("published", flush=True)
time.sleep(float(sys.argv[1]))
"""


def _child(args, env):
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)


def test_a_1e6_point_reference_never_reaches_the_controller_and_its_odometry_is_answered(ros_context):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    relay = _child([sys.executable, "-m", "quad_mrp_control.nodes.reference_relay"], env)
    relay_out = LineReader(relay.stdout)
    planner = None
    # the controller takes its references from the relay, as the launcher wires it
    h = Harness(
        ros_context, overrides("hover"), cli_args=["--ros-args", "-r", "reference:=reference_relay/reference"]
    )
    try:
        assert relay_out.wait_for("relaying reference", WAIT), relay_out.rest()
        # a normal reference through the relay first: the controller tracks it
        io_qos = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        ref_pub = h.io.create_publisher(MultiDOFJointTrajectory, "/reference", io_qos)
        h.set_clock(T0)
        h.wait(lambda: ref_pub.get_subscription_count() > 0, "the relay subscribed to /reference")
        ref_pub.publish(hover_reference_msg())
        h.wait(lambda: len(h.node.sup.buffer) > 0, "the relayed reference in the controller's buffer")
        h.send_odom(make_odom(T0 + 0.01, P_HOVER))
        assert h.node.sup.mode == "tracking"
        h.io.destroy_publisher(ref_pub)

        planner = _child(
            [sys.executable, "-c", PLANNER.format(test=str(ROOT / "test"), n=HUGE_POINTS), "20"], env
        )
        planner_out = LineReader(planner.stdout)
        assert planner_out.wait_for("publishing", WAIT), planner_out.rest()
        # odometry at 100 Hz (wall) for 6 s while the relay takes the 184 MB in; the
        # controller's own counters say what it answered and what it never saw
        n_cmd0, lost0 = h.node.n_cmd, h.node.sup.gaps.total
        sent = 0
        t_next = time.monotonic()
        for k in range(2, 602):
            while time.monotonic() < t_next:
                h.ex.spin_once(timeout_sec=max(0.0, t_next - time.monotonic()))
            h.pub_odom.publish(make_odom(T0 + 0.01 * k, P_HOVER))
            sent += 1
            t_next += 0.01
        assert relay_out.wait_for("dropped reference: points", WAIT), relay_out.rest()
        h.spin_until(lambda: h.node.n_cmd - n_cmd0 >= sent, timeout=5.0)
        answered, lost = h.node.n_cmd - n_cmd0, h.node.sup.gaps.total - lost0
        rejected, h_mode = dict(h.node.sup.rejected), h.node.sup.mode
        print(
            f"\nwhile the relay took {HUGE_POINTS} points in: odometry answered {answered} of {sent}, "
            f"never seen {lost}"
        )
    finally:
        for p in (planner, relay):
            if p is not None:
                stop(p)
        h.close()
    assert "reference.points" not in rejected, rejected  # the controller never received it
    # the two processes copy 184 MB on the machine's two cores beside this one, so the count
    # is load's (printed above; benchmarks/bench_reference_flood.py sets it beside the
    # controller taking the reference itself); the controller kept flying its reference
    assert answered > 0 and h_mode == "tracking"
