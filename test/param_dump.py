"""``ros2 param dump NODE`` without ros2cli (not installable here), done the way it does it.

ros2param's dump verb asks the node's ``~/list_parameters`` service for every name, its
``~/get_parameters`` service for their values (``parameter_value_to_python``), nests the
names by their dots and writes ``{node_fully_qualified_name: {'ros__parameters': ...}}``
with ``yaml.dump(..., default_flow_style=False)``. :func:`dump_node` does the same over
DDS from a client node of the test, so that the file holds what a user's dump holds:
every declared parameter, the node's own and rclpy's (``use_sim_time``,
``start_type_description_service``) and every config key, "unset" sentinels included.
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

WAIT = 20.0  # s: each service answer; loaded 2-core CI machines


def _nest(out: dict, name: str, value) -> None:
    head, dot, rest = name.partition(".")
    if dot:
        _nest(out.setdefault(head, {}), rest, value)
    else:
        out[name] = value


def _result(executor, future, what: str):
    end = time.monotonic() + WAIT
    while not future.done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    if not future.done():
        raise AssertionError(f"{what}: no answer in {WAIT} s")
    return future.result()


def dump_node(executor, client_node, fqn: str) -> dict:
    """The content ``ros2 param dump fqn`` prints, as a dict. ``client_node`` and the node
    dumped must both be spun by ``executor``."""
    client = AsyncParameterClient(client_node, fqn)
    end = time.monotonic() + WAIT
    while not client.services_are_ready():
        if time.monotonic() > end:
            raise AssertionError(f"{fqn}: parameter services not up in {WAIT} s")
        executor.spin_once(timeout_sec=0.05)
    names = sorted(_result(executor, client.list_parameters(), "list_parameters").result.names)
    values = _result(executor, client.get_parameters(names), "get_parameters").values
    assert len(values) == len(names), f"{fqn}: get_parameters answered {len(values)} of {len(names)}"
    params: dict = {}
    for name, value in zip(names, values):
        _nest(params, name, parameter_value_to_python(value))
    return {fqn: {"ros__parameters": params}}


def write_dump(path: Path, doc: dict) -> Path:
    """``doc`` as ros2param writes it (``ros2 param dump NODE > path``)."""
    path.write_text(yaml.dump(doc, default_flow_style=False) + "\n")
    return path
