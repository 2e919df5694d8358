"""Parameter requests in flight: a hover through the launcher keeps its loop while the
controller takes every key of its config in one request, and refuses one of 1000 entries.

In lockstep the simulator waits for every answer, so a frozen control thread shows as a
stall (a wall-clock wait past ``command_timeout``), lockstep timeouts, and commands that
differ from the same hover flown without the requests; all three are checked, exactly.
The same flight in real time (command-stamp gaps around the requests, against a flight
without them in the same run) is a measurement on a shared machine, not a pass/fail:
``python benchmarks/bench_reconfigure.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from conftest import CONFIG_DIR
from proc_helpers import LineReader
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
from rosgraph_msgs.msg import Clock

from quad_mrp_control.core import load_config
from quad_mrp_control.core.config import params_file_text
from quad_mrp_control.tools.analysis.series import series_from_bag

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
WAIT = 60.0  # s: wall deadline of each wait (a loaded 2-core machine starts four processes slowly)
DURATION_LOCKSTEP = 8.0  # s of simulated time of each run
T_ALL, T_FLOOD = 5.0, 7.0  # s of simulated time of the two requests


def _every_key_of(config: str, tmp_path: Path) -> list[Parameter]:
    """Every key the running config sets (what ``ros2 param load`` of a whole tuned file
    sends), through a parameter file as the ``ros2`` tool reads one."""
    f = tmp_path / "every_key.yaml"
    f.write_text(params_file_text(load_config(CONFIG_DIR / f"{config}.yaml")))
    params = parameter_dict_from_yaml_file(str(f), use_wildcard=True)
    return [Parameter.from_parameter_msg(v) for v in params.values()]


class Client:
    """A node on the launcher's domain: the simulated clock and the controller's set_parameters."""

    def __init__(self, domain: int):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("reconfigure_test_client", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.t_sim = -1.0
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.set_client = self.node.create_client(SetParameters, "/controller_node/set_parameters")

    def _on_clock(self, msg):
        self.t_sim = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def wait_sim_time(self, t: float) -> None:
        end = time.monotonic() + WAIT
        while self.t_sim < t:
            assert time.monotonic() < end, (
                f"simulated time {self.t_sim:.2f} s did not reach {t} s in {WAIT} s"
            )
            self.ex.spin_once(timeout_sec=0.05)

    def set(self, params: list[Parameter]):
        assert self.set_client.wait_for_service(timeout_sec=WAIT), "no /controller_node/set_parameters"
        req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        t_sim = self.t_sim
        future = self.set_client.call_async(req)
        self.ex.spin_until_future_complete(future, timeout_sec=WAIT)
        assert future.done(), f"no answer to a request of {len(params)} entries in {WAIT} s"
        return t_sim, future.result().results

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _fly(tmp_path: Path, mode: str, requests: bool, duration: float):
    """One hover through the launcher on this session's domain; with ``requests``, every
    key of the config in one request at T_ALL and 1000 entries at T_FLOOD (simulated s).
    Returns (summary, the recorded series, the answers to the two requests)."""
    import json

    domain = int(os.environ["ROS_DOMAIN_ID"])
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(domain))
    out = tmp_path / f"run-{mode}-{'requests' if requests else 'quiet'}"
    cmd = [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", "--scenario", "hover"]
    cmd += ["--mode", mode, "--duration", str(duration), "--out", str(out)]
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path
    )
    lines = LineReader(p.stdout)
    client, answers = None, {}
    try:
        if requests:
            client = Client(domain)
            client.wait_sim_time(T_ALL)
            every = _every_key_of("hover", tmp_path)
            assert len(every) > 60  # every key hover.yaml sets, with the defaults it does not
            answers["all"] = client.set(every)
            client.wait_sim_time(T_FLOOD)
            answers["flood"] = client.set([Parameter("controller.k_p", value=0.5)] * 1000)
        p.wait(timeout=WAIT + 4 * duration)
        log = lines.rest()
    finally:
        if client is not None:
            client.close()
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()  # its nodes die with it (parent-death signal)
    assert p.returncode == 0, log[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    return summary, series_from_bag(out / "bag"), answers


def _check_answers(answers, n_all: int) -> None:
    t_all, results = answers["all"]
    assert len(results) == n_all and all(r.successful for r in results), [
        r.reason for r in results if not r.successful
    ][:3]
    _, results = answers["flood"]
    assert len(results) == 1000 and not any(r.successful for r in results)
    assert "request of 1000 parameters refused" in results[0].reason


def _commands(series) -> np.ndarray:
    w = series.channels["wrench"]
    return np.column_stack([w.t, w["thrust"], w["torque"]])


def test_in_lockstep_a_whole_config_and_a_flood_of_entries_change_no_command(tmp_path):
    """Deterministic: a lockstep hover that takes every key of its config in one request and
    refuses one of 1000 entries commands exactly what the same hover without them does, with
    no stall and no lockstep timeout (each entry certified on the control thread, ~11 ms,
    the whole config froze the loop for about a second: a stall past command_timeout, 0.2 s
    of wall time in lockstep, and lockstep timeouts, 0.5 s)."""
    quiet, q_series, _ = _fly(tmp_path, "lockstep", False, DURATION_LOCKSTEP)
    loud, l_series, answers = _fly(tmp_path, "lockstep", True, DURATION_LOCKSTEP)
    _check_answers(answers, len(_every_key_of("hover", tmp_path)))
    for s in (quiet, loud):
        sim = s["simulator"]
        assert sim["lockstep_timeouts"] == 0 and sim["command_stalls"] == 0, sim
        assert s["failures"] == [] and not s.get("faults"), s.get("faults")
    assert loud["controller"].get("rejected_total") == 0
    a, b = _commands(q_series), _commands(l_series)
    assert a.shape == b.shape and a.shape[0] >= 100 * DURATION_LOCKSTEP
    np.testing.assert_array_equal(a, b)
