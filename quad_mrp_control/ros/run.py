"""The common ``main`` of the nodes: init, construct, spin, shut down cleanly."""

from __future__ import annotations

import gc
import time
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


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
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if hasattr(node, "warm_up"):
        node.warm_up()
    # Everything allocated so far (modules, config, the node) lives as long as the
    # process: out of the collector's way, the first full collection during the run
    # does not walk it (it cost a burst of missed cycles ~1 s into a 500 Hz run).
    gc.collect()
    gc.freeze()
    try:
        spin_resilient(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def spin_resilient(executor, node, log_period: float = 1.0) -> None:
    """``executor.spin()``, except that an exception out of one callback loses that
    callback, not the node.

    rclpy 7.1 sometimes fails inside ``take_message`` ("Unable to convert call
    argument '0' to Python object", seen here once in a 20 s lockstep run under
    load; also reported upstream, ros/joint_state_publisher#117): ``rclpy.spin``
    re-raises it and the process would exit. A controller must not drop out of
    the air for one lost message, so the error is logged (throttled, with the
    traceback the first time) and counted in ``node.callback_errors``; the
    node's own callbacks handle bad input themselves, so anything that arrives
    here is either rclpy's or a bug, and the log says which.
    """
    node.callback_errors = 0
    logger = node.get_logger()
    last_log = -float("inf")
    context = executor.context
    while context.ok():
        try:
            executor.spin_once()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as e:  # noqa: BLE001 - see the docstring
            if not context.ok():
                break
            node.callback_errors += 1
            now = time.monotonic()
            if now - last_log >= log_period:
                last_log = now
                detail = traceback.format_exc() if node.callback_errors == 1 else repr(e)
                logger.error(f"callback failed ({node.callback_errors} so far), continuing: {detail}")
