"""The parameter services answer what ``ros2 param dump`` asks, for every shipped config.

``ros2 param dump`` lists a node's parameters, then gets all of them in one
request; rclpy answers that request with no values at all if one listed
parameter is declared but has no value. Each test does the same over DDS from
a separate client node (nodes in-process, ``ros_context`` of conftest.py).
"""

from __future__ import annotations

import dataclasses

import pytest
import rclpy
from conftest import CONFIG_DIR, config_overrides
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor

from quad_mrp_control.core import load_config
from quad_mrp_control.nodes.controller_node import ControllerNode
from quad_mrp_control.nodes.reference_node import ReferenceNode
from quad_mrp_control.ros.params import config_from_node
from sim_node.node import SimNode

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

WAIT = 10.0  # s: wall deadline of every service wait (loaded 2-core CI machines)
CONFIGS = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
NODES = {"controller_node": ControllerNode, "sim_node": SimNode, "reference_node": ReferenceNode}


def call(ex, client, request, what: str):
    """The answer of one service call, spinning ``ex`` for at most WAIT s."""
    assert client.wait_for_service(timeout_sec=WAIT), f"{what}: service not available in {WAIT} s"
    future = client.call_async(request)
    ex.spin_until_future_complete(future, timeout_sec=WAIT)
    assert future.done(), f"{what}: no answer in {WAIT} s"
    return future.result()


@pytest.mark.parametrize("node_name", NODES)
@pytest.mark.parametrize("config", CONFIGS)
def test_every_declared_parameter_answers_a_get_for_every_shipped_config(ros_context, config, node_name):
    node = NODES[node_name](context=ros_context, parameter_overrides=config_overrides(config))
    client = rclpy.create_node("param_dump_client", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (node, client):
        ex.add_node(n)
    where = f"{node_name} with config/{config}.yaml"
    try:
        listed = call(
            ex,
            client.create_client(ListParameters, f"/{node_name}/list_parameters"),
            ListParameters.Request(),
            f"{where}: list_parameters",
        ).result.names
        assert listed, f"{where}: list_parameters listed nothing"
        values = call(
            ex,
            client.create_client(GetParameters, f"/{node_name}/get_parameters"),
            GetParameters.Request(names=listed),
            f"{where}: get_parameters",
        ).values
        assert len(values) == len(listed), (
            f"{where}: get_parameters answered {len(values)} values for {len(listed)} names"
        )
        unset = [name for name, v in zip(listed, values) if v.type == ParameterType.PARAMETER_NOT_SET]
        assert not unset, f"{where}: parameters without a value: {unset}"
    finally:
        ex.shutdown()
        for n in (client, node):
            n.destroy_node()


@pytest.mark.parametrize("config", CONFIGS)
def test_declared_parameters_rebuild_the_config_file(ros_context, config):
    """An empty default (flip_times) and a file's override of it both reach the Config."""
    node = ReferenceNode(context=ros_context, parameter_overrides=config_overrides(config))
    try:
        expected = dataclasses.replace(load_config(CONFIG_DIR / f"{config}.yaml"), name="reference_node")
        assert config_from_node(node) == expected
    finally:
        node.destroy_node()
