"""The common ``main`` of the nodes: init, construct, spin, shut down cleanly."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException


class StartupError(RuntimeError):
    """A node cannot start: a bad parameter or an uncertified configuration."""


def run_node(factory, name: str, args=None) -> int:
    """Spin ``factory()`` until SIGINT/SIGTERM; 1 if it cannot start (logged), else 0."""
    rclpy.init(args=args)
    try:
        node = factory()
    except StartupError as e:
        rclpy.logging.get_logger(name).fatal(str(e))
        rclpy.try_shutdown()
        return 1
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
