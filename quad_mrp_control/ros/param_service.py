"""A node's parameter services, served off its control thread, or out of its process.

rclpy's own parameter services run on the node's executor, so a ``SetParameters`` request
runs its callbacks between two odometry answers, once per entry. Here the six services
(``describe_parameters``, ``get_parameters``, ``get_parameter_types``, ``list_parameters``,
``set_parameters``, ``set_parameters_atomically``) are served under the node's name (what
``ros2 param`` calls) by a hidden node of their own (``_<name>_parameters``, no global
arguments so that no remapping renames it). A set request is taken as one change
(:func:`~quad_mrp_control.core.param_request.plan_request` decides what of it is set): the
node's on-set callback runs once for the batch, off the control thread, and the node swaps
the accepted change in between two control steps.

Two hosts (:class:`ParameterServices` is what they share):

* :class:`ParameterServiceThread`: the hidden node in the node's context, spun on a thread
  of the node's process. rclpy decodes a request in C holding the interpreter lock (about
  40 ms for 1000 entries), which delays the control thread that long.
* :class:`ParameterServiceProcess`: the hidden node in a child process
  (:mod:`quad_mrp_control.ros.param_process`) that answers get, list and describe from a
  mirror of the node's parameters and forwards only the planned batch (at most one entry
  per parameter) over a socket; the node sets it on a thread of its own and answers with the
  values it holds. A request of any size is decoded by the child. The child exits when the
  socket closes (its parent gone); the node restarts a child that died.

The answers of the get, list and describe services are those of rclpy's services.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path

from rcl_interfaces.msg import ListParametersResult, SetParametersResult
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    GetParameterTypes,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.exceptions import ParameterNotDeclaredException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameters

from ..core.param_request import RequestPlan, list_names, plan_request, too_large

_ARRAYS = {
    Parameter.Type.BOOL_ARRAY,
    Parameter.Type.INTEGER_ARRAY,
    Parameter.Type.DOUBLE_ARRAY,
    Parameter.Type.STRING_ARRAY,
    Parameter.Type.BYTE_ARRAY,
}


def _typed_like(param: Parameter, descriptor) -> Parameter:
    """An empty array has no element type (a parameter file's ``[]`` reads as a bool
    array): it takes the declared array type."""
    if descriptor is None or descriptor.dynamic_typing or param.type_ not in _ARRAYS or len(param.value):
        return param
    want = Parameter.Type(descriptor.type)
    return Parameter(param.name, want, []) if want in _ARRAYS else param


def hidden_host(node_name: str, namespace: str, context) -> Node:
    """The node that serves ``node_name``'s parameter services: hidden (``_`` first), no
    global arguments (no remapping renames it), no rosout."""
    return Node(
        f"_{node_name}_parameters",
        namespace=namespace,
        context=context,
        start_parameter_services=False,
        use_global_arguments=False,
        enable_rosout=False,
    )


class ParameterMirror:
    """The parameters of a node in another process, as its get, list and describe services
    answer them (the methods are rclpy ``Node``'s, for a node that refuses undeclared
    parameters). ``items``: (parameter, descriptor) messages in declaration order."""

    def __init__(self, items):
        self._params = {m.name: Parameter.from_parameter_msg(m) for m, _ in items}
        self._descriptors = {m.name: d for m, d in items}

    def update(self, msgs) -> None:
        for m in msgs:
            self._params[m.name] = Parameter.from_parameter_msg(m)

    def get_parameters_by_prefix(self, prefix: str) -> dict[str, Parameter]:
        return {n: p for n, p in self._params.items() if n.startswith(prefix)}

    def get_parameter(self, name: str) -> Parameter:
        if name not in self._params:
            raise ParameterNotDeclaredException(name)
        p = self._params[name]
        if p.type_ == Parameter.Type.NOT_SET and not self._descriptors[name].dynamic_typing:
            raise ParameterUninitializedException(name)
        return p

    def describe_parameters(self, names: list[str]):
        missing = [n for n in names if n not in self._descriptors]
        if missing:
            raise ParameterNotDeclaredException(missing)
        return [self._descriptors[n] for n in names]

    def get_parameter_types(self, names: list[str]) -> list[int]:
        missing = [n for n in names if n not in self._params]
        if missing:
            raise ParameterNotDeclaredException(missing)
        return [self._params[n].type_.value for n in names]

    def list_parameters(self, prefixes: list[str], depth: int) -> ListParametersResult:
        names, found = list_names(self._params, list(prefixes), depth)
        return ListParametersResult(names=names, prefixes=found)


class ParameterServices:
    """The six services on ``host``, named under ``fqn`` (the served node's fully qualified
    name), answering from ``store`` (the node, or a :class:`ParameterMirror`) and setting a
    planned batch through ``apply`` (parameters → ``SetParametersResult``); ``warn`` logs a
    refusal."""

    def __init__(self, host: Node, fqn: str, store, apply: Callable, warn: Callable[[str], None]):
        self._store, self._apply, self._warn = store, apply, warn
        for srv_type, name, cb in (
            (DescribeParameters, "describe_parameters", self._describe),
            (GetParameters, "get_parameters", self._get),
            (GetParameterTypes, "get_parameter_types", self._get_types),
            (ListParameters, "list_parameters", self._list),
            (SetParameters, "set_parameters", self._set),
            (SetParametersAtomically, "set_parameters_atomically", self._set_atomically),
        ):
            host.create_service(srv_type, f"{fqn}/{name}", cb, qos_profile=qos_profile_parameters)
        self.requests = 0  # set requests taken

    # -- set ---------------------------------------------------------------------------
    def _plan(self, msgs):
        current = self._store.get_parameters_by_prefix("")
        flood = too_large(len(msgs), len(current))  # before a single entry is converted
        if flood:
            return [], RequestPlan(refused=flood)
        descriptors = dict(zip(current, self._store.describe_parameters(list(current))))
        params = [_typed_like(Parameter.from_parameter_msg(m), descriptors.get(m.name)) for m in msgs]
        declared = {
            name: (p.value, d.read_only, None if d.dynamic_typing else Parameter.Type(d.type).name)
            for (name, p), d in zip(current.items(), descriptors.values())
        }
        entries = ((p.name, p.value, p.type_.name) for p in params)
        return params, plan_request(entries, declared)

    def _set_batch(self, params, plan) -> SetParametersResult:
        self.requests += 1
        batch = [params[i] for i in plan.batch]
        if not batch:
            return SetParametersResult(successful=True)
        try:
            return self._apply(batch)
        except ParameterNotDeclaredException as e:
            return SetParametersResult(successful=False, reason=str(e))

    def _refuse(self, reason: str) -> SetParametersResult:
        self._warn(f"parameter request refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _set(self, request, response):
        params, plan = self._plan(request.parameters)
        if plan.refused:
            r = self._refuse(plan.refused)
            response.results = [r] * len(request.parameters)
            return response
        batch = self._set_batch(params, plan) if "batch" in plan.outcomes else None
        ok = SetParametersResult(successful=True)
        for outcome in plan.outcomes:
            if outcome == "batch":
                response.results.append(batch)
            elif outcome == "noop":
                response.results.append(ok)
            else:
                response.results.append(self._refuse(outcome))
        return response

    def _set_atomically(self, request, response):
        params, plan = self._plan(request.parameters)
        refused = plan.refused or next((o for o in plan.outcomes if o not in ("batch", "noop")), None)
        response.result = self._refuse(refused) if refused else self._set_batch(params, plan)
        return response

    # -- get, list, describe (as rclpy's services answer) ---------------------------------
    def _describe(self, request, response):
        try:
            response.descriptors = self._store.describe_parameters(list(request.names))
        except ParameterNotDeclaredException:
            response.descriptors = []
        return response

    def _get(self, request, response):
        try:
            response.values = [self._store.get_parameter(n).get_parameter_value() for n in request.names]
        except (ParameterNotDeclaredException, ParameterUninitializedException):
            response.values = []
        return response

    def _get_types(self, request, response):
        try:
            response.types = self._store.get_parameter_types(list(request.names))
        except ParameterNotDeclaredException:
            response.types = []
        return response

    def _list(self, request, response):
        try:
            response.result = self._store.list_parameters(list(request.prefixes), request.depth)
        except (TypeError, ValueError):
            response.result = ListParametersResult()
        return response


def spin_until(executor, context, stop: threading.Event, log) -> None:
    """Spin ``executor`` until ``stop`` is set or ``context`` shuts down; a failing callback
    is logged (a bad request loses its answer, not the service)."""
    while not stop.is_set() and context.ok():
        try:
            executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            return
        except Exception as e:  # noqa: BLE001
            if not context.ok():
                return
            log(f"parameter service: {e!r}")


class ParameterServiceThread:
    """Serves ``node``'s parameter services from a thread of its process (see the module).
    Build ``node`` with ``start_parameter_services=False``; :meth:`close` before destroying it."""

    def __init__(self, node: Node):
        ctx = node.context
        self._node = node
        self.host = hidden_host(node.get_name(), node.get_namespace(), ctx)
        log = node.get_logger()
        self.services = ParameterServices(
            self.host, node.get_fully_qualified_name(), node, node.set_parameters_atomically, log.warning
        )
        self._stop = threading.Event()
        self._executor = SingleThreadedExecutor(context=ctx)
        self._executor.add_node(self.host)
        self._thread = threading.Thread(
            target=spin_until,
            args=(self._executor, ctx, self._stop, log.error),
            daemon=True,
            name=f"{node.get_name()} parameters",
        )
        self._thread.start()

    @property
    def requests(self) -> int:
        return self.services.requests

    def wait_ready(self, timeout: float) -> bool:
        return True

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=0.5)
        self.host.destroy_node()


def parameter_items(node: Node) -> list[tuple]:
    """(parameter, descriptor) messages of every parameter ``node`` declares, in order."""
    current = node.get_parameters_by_prefix("")
    return [
        (p.to_parameter_msg(), d) for p, d in zip(current.values(), node.describe_parameters(list(current)))
    ]


def apply_batch(node: Node, msgs) -> tuple[bool, str, list]:
    """Set the forwarded batch ``msgs`` on ``node`` atomically: (successful, reason, the
    messages of the values the node now holds for those names)."""
    params = [Parameter.from_parameter_msg(m) for m in msgs]
    try:
        r = node.set_parameters_atomically(params)
    except ParameterNotDeclaredException as e:
        return False, str(e), []
    except Exception as e:  # noqa: BLE001 - the request is refused, the node keeps running
        return False, f"{type(e).__name__}: {e}", []
    held = [node.get_parameter(p.name).to_parameter_msg() for p in params] if r.successful else []
    return r.successful, r.reason, held


class ParameterServiceProcess:
    """Serves ``node``'s parameter services from a child process (see the module). Build
    ``node`` with ``start_parameter_services=False``; :meth:`close` before destroying it.

    The services appear once the child is up (:meth:`wait_ready`); a child that exits is
    restarted (``restarts`` counts them) with the parameters the node then holds."""

    RESTART_DELAY = 1.0  # s between a child's death and its successor

    def __init__(self, node: Node):
        self._node = node
        self._log = node.get_logger()
        self._closing = threading.Event()
        self._ready = threading.Event()
        self.requests = 0  # batches set (requests that changed something)
        self.restarts = 0
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._send_lock = threading.Lock()
        self._start_child()
        self._thread = threading.Thread(target=self._serve, daemon=True, name=f"{node.get_name()} parameters")
        self._thread.start()

    def _start_child(self) -> None:
        node = self._node
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the directory holding the package
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "quad_mrp_control.ros.param_process", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            env=env,
            stdin=subprocess.DEVNULL,
        )
        theirs.close()
        self._conn = Connection(mine.detach())
        self._ready.clear()
        self._send(
            (
                "init",
                {
                    "name": node.get_name(),
                    "namespace": node.get_namespace(),
                    "fqn": node.get_fully_qualified_name(),
                    "domain_id": node.context.get_domain_id(),
                    "items": parameter_items(node),
                },
            )
        )

    def _send(self, msg) -> None:
        with self._send_lock:
            if self._conn is not None:
                self._conn.send(msg)

    def wait_ready(self, timeout: float) -> bool:
        """True once the child serves the services (within ``timeout`` s)."""
        return self._ready.wait(timeout)

    def _serve(self) -> None:
        while not self._closing.is_set():
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                if self._closing.is_set() or not self._node.context.ok():
                    return
                code = self._proc.wait() if self._proc is not None else None
                self._log.error(
                    f"parameter services: their process exited (code {code}); "
                    f"restarting it in {self.RESTART_DELAY:g} s"
                )
                if self._closing.wait(self.RESTART_DELAY):
                    return
                self.restarts += 1
                try:
                    self._start_child()
                except OSError as e:
                    self._log.error(f"parameter services: cannot restart their process: {e}")
                    return
                continue
            kind = msg[0]
            if kind == "set":
                _, rid, msgs = msg
                self.requests += 1
                ok, reason, held = apply_batch(self._node, msgs)
                try:
                    self._send(("result", rid, ok, reason, held))
                except OSError:
                    pass  # the child is gone: the next recv restarts it
            elif kind == "log":
                _, level, text = msg
                getattr(self._log, level, self._log.warning)(text)
            elif kind == "ready":
                self._ready.set()

    def close(self) -> None:
        self._closing.set()
        try:
            self._send(("stop",))
        except OSError:
            pass
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
        self._thread.join(timeout=2.0)  # the child's end closed: its recv ends
        with self._send_lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
