"""The controller's parameter services, served off its control thread (ros/param_service.py):
what a SetParameters request from another node does, over DDS (nodes in-process, the
``ros_context`` of conftest.py). The decisions on a request are tested on plain values in
test_param_request.py, the staging of the change in test_supervisor.py."""

from __future__ import annotations

import threading

import pytest
import rclpy
from conftest import config_overrides
from rcl_interfaces.srv import ListParameters, SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from quad_mrp_control.core import load_config
from quad_mrp_control.core.config import parameter_items
from quad_mrp_control.nodes.controller_node import ControllerNode

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

WAIT = 10.0  # s: wall deadline of every service call (loaded 2-core CI machines)


@pytest.fixture
def rig(ros_context):
    node = ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover"))
    client = rclpy.create_node("param_service_test_client", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(client)  # the controller is NOT spun here: its services answer from their thread
    yield node, client, ex
    client.destroy_node()
    node.destroy_node()


def call(ex, client, srv_type, name, request):
    cli = client.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=WAIT), f"{name}: not available in {WAIT} s"
    future = cli.call_async(request)
    ex.spin_until_future_complete(future, timeout_sec=WAIT)
    assert future.done(), f"{name}: no answer in {WAIT} s"
    return future.result()


def every_config_key(cfg) -> list[Parameter]:
    out = []
    for name, value, _ in parameter_items(cfg):
        if value is None:
            continue
        out.append(Parameter(name, value=list(value) if isinstance(value, tuple) else value))
    return out


def test_a_whole_config_in_one_request_is_certified_once_off_the_control_thread(rig, monkeypatch):
    """The executor that runs the node's odometry callbacks never spins here: the request is
    answered anyway, so it ran elsewhere; the on-set callback ran once, on the parameter
    thread; the change waits, staged, for the control thread's next step."""
    node, client, ex = rig
    calls: list[tuple[int, str]] = []
    on_set = node._on_set_parameters

    def spy(params):
        calls.append((len(params), threading.current_thread().name))
        return on_set(params)

    monkeypatch.setattr(node, "_on_set_parameters", spy)
    node._on_set_parameters_callbacks = [spy]  # rclpy keeps the bound method it was given
    cfg = load_config("config/hover.yaml").with_(controller={"k_p": 0.55})
    params = every_config_key(cfg)
    req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
    res = call(ex, client, SetParameters, "/controller_node/set_parameters", req)
    assert len(res.results) == len(params) and all(r.successful for r in res.results)
    assert len(calls) == 1 and calls[0][0] == len(params)
    assert calls[0][1] != threading.main_thread().name and "parameters" in calls[0][1]
    assert node.sup.staged and node.sup.cfg.controller.k_p != 0.55
    node._on_tick()  # the control thread's next step
    assert not node.sup.staged and node.sup.cfg.controller.k_p == 0.55
    assert node.parameter_changes == 1


def test_a_request_of_1000_entries_is_refused_by_its_size_and_changes_nothing(rig):
    node, client, ex = rig
    req = SetParameters.Request(parameters=[Parameter("controller.k_p", value=0.9).to_parameter_msg()] * 1000)
    res = call(ex, client, SetParameters, "/controller_node/set_parameters", req)
    assert len(res.results) == 1000 and not any(r.successful for r in res.results)
    assert "request of 1000 parameters refused" in res.results[0].reason
    assert node.get_parameter("controller.k_p").value != 0.9 and not node.sup.staged


def test_an_uncertified_request_is_refused_whole_and_an_atomic_one_too(rig):
    node, client, ex = rig
    bad = [Parameter("controller.k_p", value=0.55), Parameter("vehicle.torque_max", value=[0.01, 0.01, 0.01])]
    res = call(
        ex,
        client,
        SetParameters,
        "/controller_node/set_parameters",
        SetParameters.Request(parameters=[p.to_parameter_msg() for p in bad]),
    )
    assert not any(r.successful for r in res.results) and "not certified" in res.results[0].reason
    assert node.get_parameter("controller.k_p").value != 0.55
    res = call(
        ex,
        client,
        SetParametersAtomically,
        "/controller_node/set_parameters_atomically",
        SetParametersAtomically.Request(parameters=[bad[0].to_parameter_msg()]),
    )
    assert res.result.successful and node.get_parameter("controller.k_p").value == 0.55


def test_read_only_entries_at_their_value_and_an_empty_list_load_like_a_dump(rig):
    """What ``ros2 param load`` of a dump of the running node sends: its read-only
    parameters at the values they hold (no-ops) beside the rest; a typo'd read-only value
    is refused by name."""
    node, client, ex = rig
    params = [
        Parameter("world_frame", value=node.get_parameter("world_frame").value),
        Parameter("control_rate", value=node.get_parameter("control_rate").value),
        Parameter("controller.k_p", value=0.45),
        Parameter("body_frame", value="typo_link"),
    ]
    res = call(
        ex,
        client,
        SetParameters,
        "/controller_node/set_parameters",
        SetParameters.Request(parameters=[p.to_parameter_msg() for p in params]),
    )
    ok = [r.successful for r in res.results]
    assert ok == [True, True, True, False], [r.reason for r in res.results]
    assert "body_frame" in res.results[3].reason and "read-only" in res.results[3].reason
    assert node.get_parameter("controller.k_p").value == 0.45


def test_the_parameters_are_listed_under_the_node_s_name(rig):
    node, client, ex = rig
    res = call(ex, client, ListParameters, "/controller_node/list_parameters", ListParameters.Request())
    assert "controller.k_p" in res.result.names and "odom_timeout" in res.result.names
