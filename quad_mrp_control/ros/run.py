"""The common ``main`` of the nodes: init, construct, spin, shut down cleanly."""

from __future__ import annotations

import gc
import os
import sys
import threading
import time
import traceback

import rclpy
import rclpy.logging
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..core.config import ConfigError, read_params_file

# The exit status of a node that refuses to start (a bad parameter or file, an
# uncertified configuration): the launcher and the tests read 1 as "cannot start".
STARTUP_FAILED = 1
# s a node's teardown (executor, node, rclpy) may take after its own finishing (``close``)
# before the process exits anyway: the middleware has been seen to hang there (a
# reference_node under load neither ended on SIGINT nor on SIGTERM 3 s later, and the
# launcher had to SIGKILL it); shorter than the launcher's 10 s SIGINT budget
TEARDOWN_DEADLINE = 5.0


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


def run_node(factory, name: str, args=None, teardown_deadline: float = TEARDOWN_DEADLINE) -> int:
    """Spin ``factory()`` until SIGINT/SIGTERM; 1 if it cannot start (logged), else the
    node's ``exit_code`` after it is destroyed (0 when it has none).

    When the spin ends the node's own finishing runs first (its ``close()``, if it has one:
    the recorder's bag), then the teardown (executor, node, rclpy) under a deadline of
    ``teardown_deadline`` s: past it the process exits with the node's ``exit_code``,
    saying so in one line (:func:`exit_after`), since its work is done and a hang there is
    the middleware's.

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
        close = getattr(node, "close", None)
        if callable(close):
            close()  # the node's own finishing, before the deadline
        watchdog = exit_after(teardown_deadline, name, lambda: getattr(node, "exit_code", 0))
        try:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown()
        finally:
            watchdog.cancel()
    # a node that ran but ends short of its job says so after its destroy_node (the
    # recorder: a bag that lacks messages, 3)
    return getattr(node, "exit_code", 0)


def exit_after(seconds: float, name: str, code) -> threading.Timer:
    """A started daemon timer that, unless cancelled within ``seconds``, writes one line
    to stderr and ends the process with ``code()`` (``os._exit``: no more Python, no
    middleware teardown)."""

    def fire() -> None:
        status = int(code())
        sys.stderr.write(
            f"[WARN] [{name}]: teardown did not end within {seconds:g} s (the middleware's); "
            f"exiting with {status}\n"
        )
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(status)

    t = threading.Timer(seconds, fire)
    t.daemon = True
    t.start()
    return t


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
