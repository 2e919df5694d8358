"""run.spin_resilient: one failing callback loses that callback, not the node."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from quad_mrp_control.ros.run import spin_resilient

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain


def test_a_failing_callback_is_counted_and_the_node_keeps_spinning(ros_context):
    node = rclpy.create_node("spin_resilient_test", context=ros_context)
    calls = []

    def tick():
        calls.append(len(calls))
        if len(calls) in (2, 3):
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        if len(calls) >= 6:
            ros_context.try_shutdown()

    node.create_timer(0.001, tick)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        spin_resilient(ex, node)
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
    assert len(calls) == 6  # it went on after the two failures
    assert node.callback_errors == 2
