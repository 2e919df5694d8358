"""Publishers without QoS event handlers, for the topics people watch rather than act on.

rclpy gives every publisher and subscription two default QoS event handlers
(incompatible QoS, incompatible type) that log a warning on a mismatch. Each
handler is a waitable that the executor re-adds to a fresh wait set and polls
on every ``spin_once``, in Python: the controller's 17 publishers would add 34 of
them to every spin, paid on each odometry (figures: docs/performance.md).

So the loop's own edges keep them (the controller's ``odom`` and ``reference``
subscriptions and its command publishers; the simulator's ``odom`` publisher
and command subscription), where a QoS mismatch silently breaks the loop; the
debug, diagnostics and ground-truth publishers are created with
:func:`quiet_publisher`. A tool that subscribes to those with an incompatible
QoS still gets the warning: the subscribing side reports the mismatch too.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks


def quiet_publisher(node, msg_type, topic: str, qos):
    """``node.create_publisher`` without the default QoS event handlers."""
    return node.create_publisher(
        msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False)
    )
