"""The child process that serves a node's parameter services (started by
:class:`~quad_mrp_control.ros.param_service.ParameterServiceProcess`, not by a user).

``python -m quad_mrp_control.ros.param_process FD``: ``FD`` is its end of a socket to the
served node. The node sends ``("init", {...})`` (its name, namespace, domain and every
parameter with its descriptor); this process then serves the six services under the node's
name from a mirror of those parameters, decodes and plans each set request here, and
forwards only the planned batch as ``("set", id, messages)``. The node answers
``("result", id, successful, reason, held)``; ``held`` updates the mirror. A refusal is
logged by the node (``("log", level, text)``). The process ends on ``("stop",)`` or when the
socket closes; it ignores SIGINT (a terminal's Ctrl-C reaches the whole process group: the
node stops it as it shuts down).
"""

from __future__ import annotations

import itertools
import signal
import sys
import threading
from multiprocessing.connection import Connection

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .param_service import ParameterMirror, ParameterServices, hidden_host, spin_until

ANSWER_TIMEOUT = 10.0  # s the served node has to answer a forwarded batch


class Forwarder:
    """Forwards a planned batch to the served node and waits for its answer; reads the
    socket on a thread of its own."""

    def __init__(self, conn: Connection, mirror: ParameterMirror, node_name: str):
        self._conn, self._mirror, self._name = conn, mirror, node_name
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._waiting: dict[int, list] = {}  # id → [event, answer]
        self.stop = threading.Event()

    def _send(self, msg) -> None:
        with self._lock:
            self._conn.send(msg)

    def apply(self, batch) -> SetParametersResult:
        rid = next(self._ids)
        slot = [threading.Event(), None]
        self._waiting[rid] = slot
        try:
            self._send(("set", rid, [p.to_parameter_msg() for p in batch]))
        except OSError:
            self._waiting.pop(rid, None)
            return SetParametersResult(successful=False, reason=f"{self._name} is gone")
        if not slot[0].wait(ANSWER_TIMEOUT) or slot[1] is None:
            self._waiting.pop(rid, None)
            return SetParametersResult(
                successful=False,
                reason=f"{self._name} did not answer in {ANSWER_TIMEOUT:g} s (it may still take the change)",
            )
        ok, reason = slot[1]
        return SetParametersResult(successful=ok, reason=reason)

    def warn(self, text: str) -> None:
        self.log("warning", text)

    def error(self, text: str) -> None:
        self.log("error", text)

    def log(self, level: str, text: str) -> None:
        try:
            self._send(("log", level, text))
        except OSError:
            print(f"[{level.upper()}] [_{self._name}_parameters]: {text}", file=sys.stderr)

    def read(self) -> None:
        while True:
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "stop":
                break
            if msg[0] == "result":
                _, rid, ok, reason, held = msg
                self._mirror.update(held)  # even when the waiter gave up: the node took it
                slot = self._waiting.pop(rid, None)
                if slot is not None:
                    slot[1] = (ok, reason)
                    slot[0].set()
        self.stop.set()
        for slot in list(self._waiting.values()):
            slot[0].set()  # its answer stays None: refused as not answered


def main(argv=None) -> int:
    argv = sys.argv if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(int(argv[1]))
    try:
        kind, init = conn.recv()
    except (EOFError, OSError):
        return 0
    if kind != "init":
        return 2
    ctx = Context()
    rclpy.init(
        args=[], context=ctx, domain_id=init["domain_id"], signal_handler_options=SignalHandlerOptions.NO
    )
    host = hidden_host(init["name"], init["namespace"], ctx)
    mirror = ParameterMirror(init["items"])
    fwd = Forwarder(conn, mirror, init["name"])
    ParameterServices(host, init["fqn"], mirror, fwd.apply, fwd.warn)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(host)
    reader = threading.Thread(target=fwd.read, daemon=True, name="socket")
    reader.start()
    try:
        fwd._send(("ready",))
        spin_until(executor, ctx, fwd.stop, fwd.error)
    except OSError:
        pass
    finally:
        executor.shutdown(timeout_sec=0.5)
        host.destroy_node()
        rclpy.try_shutdown(context=ctx)
        conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
