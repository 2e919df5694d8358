"""A node's parameter services, served off its control thread.

rclpy's own parameter services run on the node's executor, so a ``SetParameters`` request
runs its callbacks between two odometry answers, once per entry. Here the six services
(``describe_parameters``, ``get_parameters``, ``get_parameter_types``, ``list_parameters``,
``set_parameters``, ``set_parameters_atomically``) are served under the node's name (what
``ros2 param`` calls) by a hidden node of their own (``_<name>_parameters``, same context and
namespace, no global arguments so that no remapping renames it), spun by an executor on a
thread of its own. A set request is taken as one change (:func:`~quad_mrp_control.core.param_request.plan_request`
decides what of it is set): the node's on-set callback runs once for the batch on this
thread, and the node swaps the accepted change in between two control steps.

The answers of the get, list and describe services are those of rclpy's services.
"""

from __future__ import annotations

import threading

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

from ..core.param_request import RequestPlan, plan_request, too_large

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


class ParameterServiceThread:
    """Serves ``node``'s parameter services from a thread of their own (see the module).
    Build ``node`` with ``start_parameter_services=False``; :meth:`close` before destroying it."""

    def __init__(self, node: Node):
        self._node = node
        ctx = node.context
        self.host = Node(
            f"_{node.get_name()}_parameters",
            namespace=node.get_namespace(),
            context=ctx,
            start_parameter_services=False,
            use_global_arguments=False,
            enable_rosout=False,
        )
        base = node.get_fully_qualified_name()
        for srv_type, name, cb in (
            (DescribeParameters, "describe_parameters", self._describe),
            (GetParameters, "get_parameters", self._get),
            (GetParameterTypes, "get_parameter_types", self._get_types),
            (ListParameters, "list_parameters", self._list),
            (SetParameters, "set_parameters", self._set),
            (SetParametersAtomically, "set_parameters_atomically", self._set_atomically),
        ):
            self.host.create_service(srv_type, f"{base}/{name}", cb, qos_profile=qos_profile_parameters)
        self.requests = 0  # set requests taken
        self._stop = threading.Event()
        self._executor = SingleThreadedExecutor(context=ctx)
        self._executor.add_node(self.host)
        self._thread = threading.Thread(target=self._spin, daemon=True, name=f"{node.get_name()} parameters")
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=0.5)
        self.host.destroy_node()

    def _spin(self) -> None:
        log = self._node.get_logger()
        while not self._stop.is_set() and self._node.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                return
            except Exception as e:  # noqa: BLE001 - a bad request loses its answer, not the service
                if not self._node.context.ok():
                    return
                log.error(f"parameter service: {e!r}")

    # -- set ---------------------------------------------------------------------------
    def _plan(self, msgs):
        node = self._node
        current = node.get_parameters_by_prefix("")
        flood = too_large(len(msgs), len(current))  # before a single entry is converted
        if flood:
            return [], RequestPlan(refused=flood)
        descriptors = dict(zip(current, node.describe_parameters(list(current))))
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
            return self._node.set_parameters_atomically(batch)
        except ParameterNotDeclaredException as e:
            return SetParametersResult(successful=False, reason=str(e))

    def _refuse(self, reason: str) -> SetParametersResult:
        self._node.get_logger().warning(f"parameter request refused: {reason}")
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
            response.descriptors = self._node.describe_parameters(list(request.names))
        except ParameterNotDeclaredException:
            response.descriptors = []
        return response

    def _get(self, request, response):
        try:
            response.values = [self._node.get_parameter(n).get_parameter_value() for n in request.names]
        except (ParameterNotDeclaredException, ParameterUninitializedException):
            response.values = []
        return response

    def _get_types(self, request, response):
        try:
            response.types = self._node.get_parameter_types(list(request.names))
        except ParameterNotDeclaredException:
            response.types = []
        return response

    def _list(self, request, response):
        try:
            response.result = self._node.list_parameters(list(request.prefixes), request.depth)
        except (TypeError, ValueError):
            response.result = ListParametersResult()
        return response
