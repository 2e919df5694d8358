"""A fault campaign at rate: 20,000 odometry messages and 300 references, every field bad
in every way, through DDS into a controller_node.

Every message is accounted for: each good odometry is answered exactly once with a
finite command within the certified bounds, each bad one is rejected and counted under
the field it is bad in, and the counts on /diagnostics equal what was sent. The
messages go out as serialized bytes (the controller decodes them itself), in bursts
smaller than its reader's history, so that nothing is lost in transit and the counts
are exact.
"""

from __future__ import annotations

import math
import random
import time
from collections import Counter

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from test_controller_node import (
    HOVER,
    P_HOVER,
    T0,
    Harness,
    hover_reference_msg,
    make_odom,
    overrides,
    stamp_key,
)

from quad_mrp_control import diagnostics
from quad_mrp_control.core.config import parameter_items
from quad_mrp_control.core.law.certifier import certify

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

N_ODOM = 20_000
N_REFERENCES = 300
BURST = 4  # < the controller's odometry reader depth (5): nothing dropped
NAN, INF = float("nan"), float("inf")


def _odometry_cases(rng: random.Random):
    """(expected rejection key or None for good, message or bytes), N_ODOM of them.

    Good stamps climb by 0.1 ms from T0 (the node clock stands at T0, well inside
    max_stamp_lead); a bad message carries a stamp of its own that is never reused."""
    t_good = float(T0)
    bad_t = float(T0) + 0.00005  # between good stamps, never equal to one
    e = np.eye(3)
    kinds = [
        ("pose.pose.position", lambda t: make_odom(t, [NAN, 0.0, 1.5])),
        ("pose.pose.position", lambda t: make_odom(t, [0.0, INF, 1.5])),
        ("pose.pose.position", lambda t: make_odom(t, [0.0, 0.0, -INF])),
        ("pose.pose.position", lambda t: make_odom(t, [1e300, 0.0, 1.5])),  # finite spike
        ("pose.pose.position", lambda t: make_odom(t, P_HOVER + [5.0, 0.0, 0.0])),  # a jump
        ("pose.pose.orientation", lambda t: make_odom(t, P_HOVER, quat_wxyz=[0.0, 0.0, 0.0, 0.0])),
        ("pose.pose.orientation", lambda t: make_odom(t, P_HOVER, quat_wxyz=[1.1, 0.0, 0.0, 0.0])),
        ("pose.pose.orientation", lambda t: make_odom(t, P_HOVER, quat_wxyz=[NAN, 0.0, 0.0, 1.0])),
        ("twist.twist.linear", lambda t: make_odom(t, P_HOVER, v_body=[NAN, 0.0, 0.0])),
        ("twist.twist.linear", lambda t: make_odom(t, P_HOVER, v_body=[0.0, -INF, 0.0])),
        ("twist.twist.linear", lambda t: make_odom(t, P_HOVER, v_body=[0.0, 0.0, 1e300])),
        ("twist.twist.angular", lambda t: make_odom(t, P_HOVER, w_body=[INF, 0.0, 0.0])),
        ("twist.twist.angular", lambda t: make_odom(t, P_HOVER, w_body=[0.0, 1e3, 0.0])),
        ("twist.twist.angular", lambda t: make_odom(t, P_HOVER, w_body=[0.0, 0.0, 1e300])),
        ("header.frame_id", lambda t: make_odom(t, P_HOVER, frame="map")),
        ("header.frame_id", lambda t: make_odom(t, P_HOVER, frame="")),
        ("child_frame_id", lambda t: make_odom(t, P_HOVER, child="base_footprint")),
        ("header.stamp", lambda t: make_odom(t + 100.0, P_HOVER)),  # far ahead
        ("message", lambda t: serialize_message(make_odom(t, P_HOVER))[:37]),  # truncated
        ("message", lambda t: b"\x00\x01\x00\x00" + b"\xff" * 7),  # garbage
    ]
    out = []
    while len(out) < N_ODOM:
        if out and out[-1][0] is None and rng.random() < 0.01:
            # 1-3 samples of the stream never sent (lost on the way): counted from the gap
            k = rng.randint(1, 3)
            out.append(("never_sent", k))
            t_good += (k + 1) * 1e-4
            out.append((None, make_odom(t_good, P_HOVER, e)))
        elif rng.random() < 0.45:
            t_good += 1e-4
            out.append((None, make_odom(t_good, P_HOVER, e)))
        elif rng.random() < 0.05 and t_good > T0 + 0.01:
            # a stamp behind the last one, never two in a row (five would be a restarted source)
            out.append(("header.stamp", make_odom(t_good - 0.005, P_HOVER)))
            out.append((None, make_odom(t_good + 1e-4, P_HOVER)))
            t_good += 1e-4
        else:
            bad_t = t_good + 0.00005
            key, build = rng.choice(kinds)
            out.append((key, build(bad_t)))
    return out[:N_ODOM]


def _odometry_wire(cases):
    """The cases' serialized messages, the samples never sent aside: (wire, never sent)."""
    never = sum(m for k, m in cases if k == "never_sent")
    msgs = [m for k, m in cases if k != "never_sent"]
    return [m if isinstance(m, bytes) else serialize_message(m) for m in msgs], never


def test_twenty_thousand_bad_and_good_odometry_each_answered_or_counted_by_field(ros_context):
    rng = random.Random(20261214)
    h = Harness(ros_context, overrides("hover", odom_reliability="reliable"))
    try:
        node, sup = h.node, h.node.sup
        pub = h.io.create_publisher(
            type(make_odom(0, P_HOVER)),
            "odom",
            QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE),
        )
        h.wait(lambda: pub.get_subscription_count() > 0, "discovery")
        h.set_clock(T0)
        cases = _odometry_cases(rng)
        sent_bad = Counter(f"odom.{k}" for k, _ in cases if k not in (None, "never_sent"))
        good_stamps = [stamp_key(m.header.stamp) for k, m in cases if k is None]
        wire, never_sent = _odometry_wire(cases)
        # halfway, every key of the config in one parameter request, not waited for: the
        # loop goes on answering while the parameter thread certifies it
        params = [
            Parameter(name, value=list(v) if isinstance(v, tuple) else v)
            for name, v, _ in parameter_items(HOVER)
            if v is not None
        ]
        set_client = h.io.create_client(SetParameters, "/controller_node/set_parameters")
        assert set_client.wait_for_service(timeout_sec=10.0)
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        answer = None
        n0, t0 = node.n_odom, time.perf_counter()
        for i in range(0, len(wire), BURST):
            if answer is None and i >= len(wire) // 2:
                answer = set_client.call_async(request)
            burst = wire[i : i + BURST]
            for raw in burst:
                pub.publish(raw)
            target = n0 + i + len(burst)
            h.wait(
                lambda target=target: node.n_odom >= target, f"odometry {target - n0} of {len(wire)} taken"
            )
        elapsed = time.perf_counter() - t0
        h.wait(
            lambda: len(h.wrenches) >= len(good_stamps) and len(h.rotors) >= len(good_stamps),
            "every good odometry answered",
        )
        got = {k: v for k, v in sup.rejected.items() if k.startswith("odom.")}
        assert got == dict(sent_bad), (got, dict(sent_bad))
        assert sup.duplicates == 0 and node.n_odom - n0 == len(wire)
        # the samples never sent are counted from the gaps in the stamps, exactly
        assert never_sent > 10 and sup.gaps.total == never_sent
        h.wait(lambda: answer.done(), "the answer to the parameter request")
        assert all(r.successful for r in answer.result().results) and node.parameter_changes == 1
        # each good odometry answered once, in order; nothing else answered
        assert [stamp_key(w.header.stamp) for w in h.wrenches] == good_stamps
        cert = certify(HOVER)
        for w in h.wrenches:
            f, tq = w.wrench.force, w.wrench.torque
            assert all(math.isfinite(x) for x in (f.z, tq.x, tq.y, tq.z))
            assert 0.0 <= f.z < cert.thrust_max
            assert all(abs(a) <= b for a, b in zip((tq.x, tq.y, tq.z), cert.torque_max))
        for r in h.rotors:
            assert all(0.0 <= x <= m for x, m in zip(r.effort, HOVER.vehicle.rotor_thrust_max))
        # the spikes wound nothing up: the integral state is what steady hover gives
        assert np.all(np.abs(sup.ctrl.eps) < 1e-3)

        # /diagnostics says what was sent, field by field
        def reported():
            for s in reversed(h.diags):
                if s.name.endswith("controller"):
                    v = diagnostics.parse_values(s.values)
                    return {k: x for k, x in v.items() if k.startswith("rejected.odom.")}
            return None

        expected = {f"rejected.{k}": v for k, v in sent_bad.items()}
        h.wait(lambda: reported() == expected, f"/diagnostics to report {expected}", timeout=15.0)
        assert diagnostics.parse_values(node.status().values)["odometry_lost"] == never_sent
        print(
            f"\nfault campaign: {len(wire)} odometry ({sum(sent_bad.values())} bad in "
            f"{len(sent_bad)} fields, {len(good_stamps)} good, {never_sent} never sent and "
            f"counted, one request of {len(params)} parameters) in {elapsed:.1f} s "
            f"({len(wire) / elapsed:.0f} msg/s)"
        )
    finally:
        h.close()


def test_three_hundred_bad_and_good_references_each_merged_or_counted_by_field(ros_context):
    rng = random.Random(7)
    h = Harness(ros_context, overrides("hover"))
    try:
        sup = h.node.sup
        pub = h.pub_ref
        good = hover_reference_msg()
        good_raw = serialize_message(good)

        def framed(frame):
            m = hover_reference_msg(frame=frame)
            return serialize_message(m)

        def nan_position():
            m = hover_reference_msg()
            m.points[0].transforms[0].translation.x = NAN
            return serialize_message(m)

        def flipped():
            m = hover_reference_msg()
            q = m.points[0].transforms[0].rotation
            q.w, q.x, q.y, q.z = 0.0, 1.0, 0.0, 0.0  # upside down: e3ᵀRr e3 < 0
            return serialize_message(m)

        def accelerating():
            m = hover_reference_msg()
            m.points[0].accelerations[0].linear.x = 50.0  # outside the hover envelope
            return serialize_message(m)

        kinds = [
            ("reference.header.frame_id", lambda: framed("map")),
            ("reference.position", nan_position),
            ("reference.rotation", flipped),
            ("reference.acceleration", accelerating),
            (None, lambda: good_raw),
        ]
        sent = Counter()
        for i in range(N_REFERENCES):
            key, build = rng.choice(kinds)
            raw = build()
            if key is None:
                sent["good"] += 1
                pub.publish(raw)
                continue
            sent[key] += 1
            before = sup.rejected[key]
            pub.publish(raw)
            h.wait(
                lambda key=key, before=before: sup.rejected[key] > before, f"reference {i} rejected as {key}"
            )
        got = {k: v for k, v in sup.rejected.items() if k.startswith("reference.")}
        assert got == {k: v for k, v in sent.items() if k != "good"}, (got, sent)
        # (a good one may be replaced in the latched writer by the bad one after it before
        # it is delivered: the last word is a good one) it is taken: the hover point is held
        pub.publish(good_raw)
        h.wait(lambda: not sup.buffer.empty(), "the good reference buffered")
        assert sum(got.values()) == N_REFERENCES - sent["good"]
    finally:
        h.close()
