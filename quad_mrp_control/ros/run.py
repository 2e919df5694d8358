"""The common ``main`` of the nodes: init, construct, spin, shut down cleanly."""

from __future__ import annotations

import gc
import sys
import time
import traceback

import rclpy
import rclpy.logging
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..core.config import ConfigError, read_params_file

# The exit status of a node that refuses to start (a bad parameter or file, an
# uncertified configuration): the launcher and the tests read 1 as "cannot start".
STARTUP_FAILED = 1


class StartupError(RuntimeError):
    """A node cannot start: a bad parameter or an uncertified configuration."""


def params_files(args) -> list[str]:
    """The ``--params-file`` paths of a command line (inside ``--ros-args`` ... ``--``)."""
    out, ros, it = [], False, iter(args or ())
    for a in it:
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a == "--params-file":
            path = next(it, None)
            if path is not None:
                out.append(path)
    return out


def _cannot_start(name: str, message: str) -> int:
    rclpy.logging.get_logger(name).fatal(message)
    return STARTUP_FAILED


def run_node(factory, name: str, args=None) -> int:
    """Spin ``factory()`` until SIGINT/SIGTERM; 1 if it cannot start (logged), else the
    node's ``exit_code`` after it is destroyed (0 when it has none).

    Every ``--params-file`` is read with the core's reader first (``read_params_file``:
    YAML syntax, empty file, a key given twice), before rcl parses it: rcl's error is a
    traceback, and rcl takes the last of two equal keys silently. A refusal is one
    FATAL line that names the key, the value and the file(s).
    """
    argv = sys.argv if args is None else args
    files = params_files(argv)
    where = f" [--params-file {', '.join(files)}]" if files else ""
    try:
        for f in files:
            read_params_file(f)
    except ConfigError as e:
        return _cannot_start(name, f"cannot start: {e}")
    try:
        rclpy.init(args=args)
    except Exception as e:  # noqa: BLE001 - rclpy's RCLError (arguments rcl refuses)
        first = str(e).splitlines()[0] if str(e) else repr(e)
        return _cannot_start(name, f"cannot start: rcl refused the arguments: {first}")
    try:
        node = factory()
    except StartupError as e:
        code = _cannot_start(name, f"{e}{where}")
        rclpy.try_shutdown()
        return code
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if hasattr(node, "warm_up"):
        node.warm_up()
    # Everything allocated so far (modules, config, the node) lives as long as the
    # process: out of the collector's way, the first full collection during the run
    # does not walk it (it would cost missed cycles early in a run).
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
    # a node that ran but ends short of its job says so after its destroy_node (the
    # recorder: a bag that lacks messages, 3)
    return getattr(node, "exit_code", 0)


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
