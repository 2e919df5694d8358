"""quad_mrp_control.diagnostics: one typed schema of the /diagnostics values, written and read
by it alone; every key each node publishes is in it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from quad_mrp_control import diagnostics as D

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

SAMPLES = {
    D.FLOAT: [0.0, -1.0, 9.00905, 1.5e-7, 123456.0, math.inf],
    D.INT: [0, 3, -2, 1_765_000_000_000_000_000],
    D.BOOL: [True, False],
    D.STRING: ["tracking", "failsafe: odometry lost", ""],
    D.VECTOR: [[0.806, 0.972, 1.18], [], [1.0, 2.0]],
}


def test_every_key_and_family_round_trips_by_its_kind():
    keys = dict(D.KEYS, **{f"{p}x": k for p, k in D.PREFIXES.items()})
    for key, kind in keys.items():
        assert D.kind(key) == kind, key
        for v in SAMPLES[kind]:
            text = D.format(key, v)
            back = D.parse(key, text)
            assert (
                type(back) is {D.FLOAT: float, D.INT: int, D.BOOL: bool, D.STRING: str, D.VECTOR: list}[kind]
            )
            if kind == D.FLOAT:
                assert back == pytest.approx(v, rel=1e-5)
            elif kind == D.VECTOR:
                assert back == pytest.approx(v, rel=1e-5)
            else:
                assert back == v, (key, v, text, back)


def test_the_text_is_as_the_nodes_have_always_written_it():
    assert D.format("thrust_bound_N", 9.009051234) == "9.00905"
    assert D.format("torque_bound_Nm", np.array([0.8061, 0.9723, 1.1801])) == "[0.8061, 0.9723, 1.1801]"
    assert D.format("torque_bound_Nm", [np.float64(0.5), 1]) == "[0.5, 1]"
    assert D.format("hybrid_jumps", np.int64(3)) == "3" and D.format("certified", np.bool_(True)) == "True"
    assert D.format("compute_ms_p50", 0) == "0" and D.format("mode", "flip") == "flip"
    assert D.parse("odometry_age_s", "nan") != D.parse("odometry_age_s", "nan")  # NaN
    assert D.parse("rejected.odom.header.frame_id", "2") == 2
    assert D.parse("written./uav1/odom", "120") == 120 and D.parse("problem./x", "3") == "3"
    assert D.kind("write_errors") == D.INT and D.kind("write_errors./odom") == D.INT
    assert D.kind("rejected.") is None  # a family needs a member


def test_a_value_of_the_wrong_type_for_its_key_is_refused():
    for key, v in (
        ("hybrid_jumps", 2.5),
        ("hybrid_jumps", True),
        ("certified", 1),
        ("thrust_bound_N", "9"),
        ("thrust_bound_N", None),
        ("torque_bound_Nm", 1.0),
        ("torque_bound_Nm", "[1, 2]"),
    ):
        with pytest.raises(TypeError, match=key):
            D.format(key, v)


def test_a_key_outside_the_schema_is_written_by_its_value_and_read_as_text():
    assert D.kind("no_such_key") is None
    assert D.format("no_such_key", 0.1234567) == "0.123457" and D.format("no_such_key", [1, 2]) == "[1, 2]"
    assert D.format("no_such_key", True) == "True" and D.format("no_such_key", 7) == "7"
    assert D.parse("no_such_key", "7") == "7"
    # text of an older bag that is not of its key's type stays text
    assert D.parse("hybrid_jumps", "many") == "many" and D.parse("torque_bound_Nm", "1, 2") == "1, 2"
    assert D.parse("certified", "yes") == "yes"


def test_values_of_key_value_messages_and_pairs():
    kvs = [SimpleNamespace(key="mode", value="tracking"), SimpleNamespace(key="flips", value="2")]
    assert D.parse_values(kvs) == {"mode": "tracking", "flips": 2}
    assert D.parse_values([("certified", "False")]) == {"certified": False}
    assert D.format_values({"flips": 2, "mode": "tracking"}) == [("flips", "2"), ("mode", "tracking")]


def test_a_key_two_statuses_share_has_one_kind():
    for role, table in D.STATUS_KEYS.items():
        for k, kind in table.items():
            assert D.KEYS[k] == kind, (role, k)
    with pytest.raises(ValueError, match="two kinds"):
        D._merge({"a": {"x": D.INT}, "b": {"x": D.FLOAT}})


# -- every key each node publishes (the nodes in process; no spinning, no peers) ------------------
def _check_status(st, role):
    assert st.name.endswith(f": {role}")
    text = {kv.key: kv.value for kv in st.values}
    unknown = [k for k in text if D.kind(k) is None]
    assert not unknown, f"{role} publishes keys the schema lacks: {unknown} (add them to diagnostics.py)"
    typed = D.parse_values(st.values)
    for k, v in typed.items():
        assert not isinstance(v, str) or D.kind(k) == D.STRING, (role, k, text[k])
        assert D.format(k, v) == text[k], (role, k)  # text → value → the same text
    return typed


def test_every_key_each_node_publishes_is_in_the_schema(ros_context, tmp_path):
    from conftest import config_overrides
    from rclpy.parameter import Parameter

    from quad_mrp_control.nodes.controller_node import ControllerNode
    from quad_mrp_control.nodes.recorder_node import RecorderNode
    from quad_mrp_control.nodes.reference_node import ReferenceNode
    from sim_node.node import SimNode

    nodes = []
    try:
        ctl = ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover"))
        nodes.append(ctl)
        st = ctl.status()
        v = _check_status(st, "controller")
        assert v["certified"] is False and v["reading"] == "paper" and len(v["torque_bound_Nm"]) == 3
        assert st.message.endswith("(the paper's reading: not a proof; the sound reading refuses it)"), (
            st.message
        )
        assert "allocation_upper" in v["sound_refused_by"]  # hover.yaml: the paper's reading
        sim = SimNode(context=ros_context, parameter_overrides=config_overrides("hover"))
        nodes.append(sim)
        stats = sim.stats()
        assert set(stats) <= set(D.STATUS_KEYS["simulator"]), set(stats) - set(D.STATUS_KEYS["simulator"])
        for k, x in stats.items():
            back = D.parse(k, D.format(k, x))
            assert back == (pytest.approx(x, rel=1e-5) if D.kind(k) == D.FLOAT else x), k
        ref = ReferenceNode(
            context=ros_context,
            parameter_overrides=config_overrides("hover", start_time=0.0, horizon=4.0, window_rate=0.0),
        )
        nodes.append(ref)
        if ref.last is None:
            ref.publish_span(0.0, 1.0)
        _check_status(ref.status(), "reference")
        rec = RecorderNode(
            context=ros_context,
            parameter_overrides=[
                Parameter("output", value=str(tmp_path / "bag")),
                Parameter("discovery_period", value=0.2),
            ],
        )
        nodes.append(rec)
        _check_status(rec.status(), "recorder")
        from quad_mrp_control.nodes.reference_relay import ReferenceRelay

        relay = ReferenceRelay(context=ros_context)
        nodes.append(relay)
        relay.on_reference(b"\x00" * 10)
        _check_status(relay.status(), "relay")
    finally:
        for n in reversed(nodes):
            n.destroy_node()  # the recorder's closes its bag
