"""The controller's parameter services, served off its control thread (ros/param_service.py):
what a SetParameters request from another node does, over DDS (nodes in-process, the
``ros_context`` of conftest.py). The decisions on a request are tested on plain values in
test_param_request.py, the staging of the change in test_supervisor.py."""

from __future__ import annotations

import threading
import time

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


@pytest.fixture(params=["thread", "process"])
def rig(request, ros_context):
    """The controller serving its parameters from a thread, or from a child process (what
    ``ros2 run`` starts): every test here holds for both."""
    node = ControllerNode(
        context=ros_context, parameter_overrides=config_overrides("hover"), parameter_services=request.param
    )
    assert node._param_service.wait_ready(WAIT), f"parameter services not up in {WAIT} s"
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


def call_retrying(ex, client, srv_type, name, request):
    """``call``, sent again each second until answered: a killed server's services stay in
    the graph until its DDS lease ends, and a request sent before the new server's service
    is matched is lost (a user's ``ros2 param`` is tried again the same way)."""
    cli = client.create_client(srv_type, name)
    end = time.monotonic() + 3 * WAIT
    while time.monotonic() < end:
        cli.wait_for_service(timeout_sec=WAIT)
        future = cli.call_async(request)
        ex.spin_until_future_complete(future, timeout_sec=1.0)
        if future.done():
            return future.result()
    raise AssertionError(f"{name}: no answer in {3 * WAIT} s")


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


# -- the child process (what ``ros2 run`` starts) ----------------------------------------


def test_the_mirror_answers_get_list_and_describe_as_the_node_does(ros_context):
    """The child answers from a mirror of the node's parameters: for every prefix of every
    name (and two that match nothing) at depths 0-4 it lists what rclpy's Node lists, and it
    gets, types and describes every parameter, or refuses an undeclared one, the same way."""
    from rclpy.exceptions import ParameterNotDeclaredException

    from quad_mrp_control.ros.param_service import ParameterMirror, parameter_items

    node = ControllerNode(context=ros_context, parameter_overrides=config_overrides("hover"))
    try:
        mirror = ParameterMirror(parameter_items(node))
        names = list(node.get_parameters_by_prefix(""))
        prefixes = sorted({n[:i] for n in names for i in range(len(n) + 1) if i == len(n) or n[i] == "."})
        prefixes += ["no_such", "controller.k"]
        for depth in range(5):
            for chosen in ([], *([p] for p in prefixes), prefixes[:3]):
                want, got = node.list_parameters(chosen, depth), mirror.list_parameters(chosen, depth)
                assert (got.names, got.prefixes) == (want.names, want.prefixes), (chosen, depth)
        for n in names:
            assert (
                mirror.get_parameter(n).get_parameter_value() == node.get_parameter(n).get_parameter_value()
            )
            assert mirror.get_parameter_types([n]) == node.get_parameter_types([n])
            assert mirror.describe_parameters([n]) == node.describe_parameters([n])
        for call_ in (mirror.get_parameter, lambda n: mirror.describe_parameters([n])):
            with pytest.raises(ParameterNotDeclaredException):
                call_("no_such.parameter")
        with pytest.raises(ValueError):
            mirror.list_parameters([], -1)
    finally:
        node.destroy_node()


@pytest.fixture
def process_rig(ros_context):
    node = ControllerNode(
        context=ros_context, parameter_overrides=config_overrides("hover"), parameter_services="process"
    )
    assert node._param_service.wait_ready(WAIT), f"parameter services not up in {WAIT} s"
    client = rclpy.create_node("param_service_test_client", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(client)
    yield node, client, ex
    client.destroy_node()
    node.destroy_node()


def _set(ex, client, params):
    req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
    return call(ex, client, SetParameters, "/controller_node/set_parameters", req).results


def test_a_flood_is_decoded_and_refused_in_the_child_and_never_reaches_the_node(process_rig):
    node, client, ex = process_rig
    res = _set(ex, client, [Parameter("controller.k_p", value=0.9)] * 1000)
    assert not any(r.successful for r in res) and "1000 parameters refused" in res[0].reason
    assert node._param_service.requests == 0  # nothing was forwarded
    res = _set(ex, client, [Parameter("controller.k_p", value=0.45)] * 50)  # a name 50 times: one entry
    assert all(r.successful for r in res) and node._param_service.requests == 1
    assert node.get_parameter("controller.k_p").value == 0.45


def test_a_killed_parameter_process_is_restarted_with_the_values_the_node_holds(process_rig):
    """Fault injected: SIGKILL of the child. The node logs it, starts another with the
    parameters it holds then (a change made before the kill is what get answers), counts the
    restart on /diagnostics, and the services answer again."""
    from rcl_interfaces.srv import GetParameters

    node, client, ex = process_rig
    assert all(r.successful for r in _set(ex, client, [Parameter("controller.k_p", value=0.45)]))
    svc = node._param_service
    old = svc._proc
    old.kill()
    old.wait(timeout=WAIT)
    end = time.monotonic() + WAIT
    while (svc.restarts < 1 or svc._proc is old) and time.monotonic() < end:
        time.sleep(0.05)
    assert svc.restarts == 1 and svc.wait_ready(WAIT), "no restarted parameter process"
    got = call_retrying(
        ex,
        client,
        GetParameters,
        "/controller_node/get_parameters",
        GetParameters.Request(names=["controller.k_p"]),
    )
    assert [v.double_value for v in got.values] == [0.45]
    req = SetParameters.Request(parameters=[Parameter("controller.k_p", value=0.5).to_parameter_msg()])
    res = call_retrying(ex, client, SetParameters, "/controller_node/set_parameters", req)
    assert all(r.successful for r in res.results) and node.get_parameter("controller.k_p").value == 0.5
    values = {kv.key: kv.value for kv in node.status().values}
    assert values["parameter_service_restarts"] == "1"


def test_the_child_exits_when_its_node_s_process_is_killed():
    """Fault injected: SIGKILL of a controller_node started as ``ros2 run`` starts it. Its
    parameter process sees the socket close and exits; nothing is left behind."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    args = [sys.executable, "-m", "quad_mrp_control.nodes.controller_node", "--ros-args"]
    args += ["--params-file", str(root / "config" / "hover.yaml")]
    p = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        child = None
        end = time.monotonic() + 3 * WAIT
        while child is None and time.monotonic() < end and p.poll() is None:
            child = next(iter(_children(p.pid)), None)
            time.sleep(0.1)
        assert child is not None, f"no parameter process under controller_node (exit {p.poll()})"
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=WAIT)
        end = time.monotonic() + WAIT
        while _alive(child) and time.monotonic() < end:
            time.sleep(0.05)
        assert not _alive(child), f"parameter process {child} outlived its node"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=WAIT)


def _children(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_batch_the_node_does_not_answer_is_refused_in_time_and_taken_when_it_answers(monkeypatch):
    """The child waits ``ANSWER_TIMEOUT`` for a stopped node, then refuses the request by
    the node's name; a late answer still updates what the child serves (the node took it)."""
    import socket
    from multiprocessing.connection import Connection

    from quad_mrp_control.ros import param_process
    from quad_mrp_control.ros.param_service import ParameterMirror

    monkeypatch.setattr(param_process, "ANSWER_TIMEOUT", 0.2)
    a, b = socket.socketpair()
    node_end, child_end = Connection(a.detach()), Connection(b.detach())
    mirror = ParameterMirror([(Parameter("controller.k_p", value=0.4).to_parameter_msg(), None)])
    fwd = param_process.Forwarder(child_end, mirror, "controller_node")
    reader = threading.Thread(target=fwd.read, daemon=True)
    reader.start()
    r = fwd.apply([Parameter("controller.k_p", value=0.45)])
    assert not r.successful and "controller_node did not answer in 0.2 s" in r.reason
    kind, rid, msgs = node_end.recv()
    assert kind == "set" and [m.name for m in msgs] == ["controller.k_p"]
    node_end.send(("result", rid, True, "", msgs))  # late
    node_end.send(("stop",))
    reader.join(timeout=WAIT)
    assert not reader.is_alive() and fwd.stop.is_set()
    assert mirror.get_parameter("controller.k_p").value == 0.45
    node_end.close()
    child_end.close()
