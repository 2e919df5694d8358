"""controller_node under reference load, over real DDS topics.

* A reference at the size cap (``max_reference_bytes``, default 20000 points) is taken in
  on the node's reference thread: the odometry keeps being answered within a bound while it
  is decoded, checked and merged (on the control thread that took ~0.12 s, and 1 s for
  100k points: longer than ``odom_timeout``).
* A reference over the cap is rejected (counted as ``reference.points``) before anything
  decodes it: checked with spies on the decoders, not by timing.
* Moving windows streamed for a minute leave the buffer at one window and the margin
  behind the current time (it used to keep every point it was ever sent).

The harness is test_controller_node's: the controller and a test node in one
SingleThreadedExecutor, the clock simulated, odometry stamps set explicitly.
"""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from conftest import CONFIG_DIR
from rclpy.serialization import serialize_message
from test_controller_node import (
    HOVER,
    P_HOVER,
    T0,
    Harness,
    harness,  # noqa: F401 (a fixture, used by name)
    hover_reference_msg,
    make_odom,
    overrides,
    stamp_key,
)

from quad_mrp_control.core import load_config, make_trajectory
from quad_mrp_control.nodes.controller_node import REFERENCE_KEEP_S
from quad_mrp_control.ros import convert
from quad_mrp_control.ros.cdr import Reader
from quad_mrp_control.ros.cdr_trajectory import POINT_BYTES, TrajectoryWindows, bytes_for_points

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

CAP_POINTS = 20000  # the default cap of max_reference_bytes
ANSWER_BOUND = 0.05  # s: a quarter of odom_timeout (0.2 s), ~40x the typical answer


def hover_reference_bytes(n: int, rate: float = 50.0, sec: int = T0) -> bytes:
    """A serialized common-layout reference of ``n`` hover points at ``rate`` from ``sec``,
    built from the bytes of a two-point message (rclpy would take seconds for 20k points)."""
    ref = make_trajectory(HOVER).sample(0.0)
    two = serialize_message(
        convert.references_to_trajectory(
            Time(sec=sec), float(sec), [float(sec), sec + 1.0 / rate], [ref, ref], "world", "base_link"
        )
    )
    tail = np.frombuffer(two[-POINT_BYTES:], np.uint8)  # the second point: 8-aligned form
    r = Reader(two)
    r.header()
    for _ in range(r.u32()):
        r.string()
    assert r.u32() == 2
    start = r.pos  # the first point: 180 or 184 bytes
    first = len(two) - POINT_BYTES - start
    body = np.tile(tail, n - 1).reshape(n - 1, POINT_BYTES)
    ns = np.rint(np.arange(1, n) * (1e9 / rate)).astype(np.int64)
    body[:, 176:180] = (ns // 10**9).astype("<i4").view(np.uint8).reshape(-1, 4)
    body[:, 180:184] = (ns % 10**9).astype("<u4").view(np.uint8).reshape(-1, 4)
    return two[: start - 4] + struct.pack("<I", n) + two[start : start + first] + body.tobytes()


def test_the_hover_reference_bytes_are_what_rclpy_would_send():
    data = hover_reference_bytes(7)
    arr = convert.trajectory_arrays(data)
    assert arr.sec.size == 7 and np.allclose(arr.sec + 1e-9 * arr.nanosec, np.arange(7) / 50.0)
    assert np.allclose(arr.translation, P_HOVER) and np.allclose(arr.rotation_xyzw, [0, 0, 0, 1])
    assert len(hover_reference_bytes(CAP_POINTS)) <= bytes_for_points(CAP_POINTS)


def answer_latency(h: Harness, t: float, timeout: float = 5.0) -> float:
    """Publish odometry stamped ``t``; wall seconds until its command is back."""
    msg = make_odom(t, P_HOVER)
    t0 = time.monotonic()
    h.pub_odom.publish(msg)
    assert h.spin_until(lambda: h.command_for(msg.header.stamp) is not None, timeout), (
        f"no answer to odometry at {stamp_key(msg.header.stamp)} within {timeout} s"
    )
    return time.monotonic() - t0


def test_odometry_is_answered_within_a_bound_while_a_reference_at_the_cap_is_taken_in(harness):
    h = harness(overrides("hover", odom_reliability="reliable"))
    sup = h.node.sup
    assert h.node.get_parameter("max_reference_bytes").value == bytes_for_points(CAP_POINTS)
    h.set_clock(T0)
    h.send_reference(hover_reference_msg())
    base = [answer_latency(h, T0 + 0.01 * k) for k in range(1, 11)]
    assert sup.mode == "tracking"
    big = hover_reference_bytes(CAP_POINTS)
    k, lat = 10, []
    h.pub_ref.publish(big)
    t_sent = time.monotonic()
    while len(sup.buffer) != CAP_POINTS and time.monotonic() - t_sent < 30.0:
        k += 1
        lat.append(answer_latency(h, T0 + 0.01 * k))
        h.spin_until(lambda: False, 0.005)  # ~100 Hz odometry
    taken = time.monotonic() - t_sent
    for _ in range(5):  # and after it
        k += 1
        lat.append(answer_latency(h, T0 + 0.01 * k))
    print(
        f"{len(lat)} odometry answered, max {max(lat) * 1e3:.1f} ms, median "
        f"{np.median(lat) * 1e3:.2f} ms (before it: max {max(base) * 1e3:.1f} ms, median "
        f"{np.median(base) * 1e3:.2f} ms); the reference taken in after {taken:.3f} s"
    )
    assert len(sup.buffer) == CAP_POINTS, f"the {CAP_POINTS}-point reference was not taken in"
    assert sup.mode == "tracking" and sum(sup.rejected.values()) == 0
    assert max(lat) < ANSWER_BOUND, (
        f"an odometry waited {max(lat) * 1e3:.1f} ms for its answer "
        f"(bound {ANSWER_BOUND * 1e3:.0f} ms; {len(lat)} answered, "
        f"reference taken in after {taken:.3f} s)"
    )


def test_a_reference_over_the_cap_is_rejected_before_anything_decodes_it(harness, monkeypatch):
    cap = bytes_for_points(100)
    h = harness(overrides("hover", max_reference_bytes=cap))
    sup = h.node.sup
    calls = []

    def spy(name):
        real = getattr(convert, name)

        def wrapped(*a, **kw):
            calls.append(name)
            return real(*a, **kw)

        monkeypatch.setattr(convert, name, wrapped)

    for name in (
        "trajectory_arrays",
        "decode_trajectory",
        "deserialize_message",
        "trajectory_message_arrays",
    ):
        spy(name)
    warned = []
    real_warn = h.node.warn.warn
    monkeypatch.setattr(
        h.node.warn, "warn", lambda key, text: (warned.append((key, text)), real_warn(key, text))
    )
    over = hover_reference_bytes(100 + 23)
    assert len(over) > cap
    h.send_reference(over, rejected_key="reference.points")
    assert calls == [] and sup.buffer.empty()
    assert warned == [
        (
            "reference.points",
            f"reference: points message of {len(over)} bytes (~123 "
            f"points) exceeds max_reference_bytes = {cap} (~100 points): not decoded",
        )
    ]
    # rejected when taken: one count, nothing queued
    assert sup.rejected["reference.points"] == 1 and h.node._ref_pending == 0
    at_cap = hover_reference_bytes(100)
    assert len(at_cap) <= cap
    h.send_reference(at_cap)  # the spies do see a decode
    assert "decode_trajectory" in calls and len(sup.buffer) == 100
    assert sup.rejected["reference.points"] == 1


def test_streamed_windows_are_pruned_behind_the_current_time(harness):
    """As the reference node streams windows (3 s ahead at 50 Hz, cut from the whole
    trajectory's bytes) while the vehicle flies 60 s: without the whole trajectory, the
    buffer holds one window and REFERENCE_KEEP_S behind the last command."""
    cfg = load_config(CONFIG_DIR / "paper_sim.yaml")
    traj = make_trajectory(cfg)
    rate, window, steps = 50, 3.0, 60
    taus = np.arange(int((steps + window) * rate) + 1) / rate
    whole = serialize_message(
        convert.references_to_trajectory(
            Time(sec=T0), float(T0), T0 + taus, [traj.sample(float(s)) for s in taus], "world", "base_link"
        )
    )
    cut = TrajectoryWindows(whole)
    h = harness(overrides("paper_sim", odom_reliability="reliable"))
    sup = h.node.sup
    sizes, n_odom = [], 0
    for k in range(steps):
        h.set_clock(T0 + k)
        h.pub_ref.publish(cut.window(k * rate, int((k + window) * rate)))
        for j in range(10):  # fly on: odometry at 10 Hz, the clock with it
            t = T0 + k + 0.1 * j
            if j:
                h.set_clock(t)
            h.send_odom(make_odom(t + 0.001, traj.sample(t - T0).position))
            n_odom += 1
        end = T0 - h.node.epoch + k + window
        h.spin_until(lambda end=end: (sup.buffer.span() or (0, None))[1] == pytest.approx(end), 5.0)
        span = sup.buffer.span()
        assert span is not None, k
        span = (span[0] - (T0 - h.node.epoch), span[1] - (T0 - h.node.epoch))  # s since T0
        assert span[1] == pytest.approx(k + window), (k, span)
        sizes.append(len(sup.buffer))
        if k > 2:  # pruned at the last command before the merge: k - 0.099 s or later
            assert span[0] >= k - 0.1 - REFERENCE_KEEP_S - 1.0 / rate, (k, span)
    assert sup.mode == "tracking" and sum(sup.rejected.values()) == 0 and n_odom >= steps - 1
    assert max(sizes) <= (window + REFERENCE_KEEP_S) * rate + 2, sizes
