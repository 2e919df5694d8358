"""Parameter requests in flight: a realtime hover through the launcher keeps its loop while
the controller takes every key of its config in one request, and refuses one of 1000 entries.

The command gaps are read from the recorded commands' stamps (the odometry stamps they
answer), not from wall time: a loaded machine delays answers, a frozen control thread loses
them (its odometry reader keeps 5), so a stamp gap of more than two control periods is a
step the loop did not answer.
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
from quad_mrp_control.tools.analysis.metrics import derived
from quad_mrp_control.tools.analysis.series import series_from_bag

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
WAIT = 60.0  # s: wall deadline of each wait (a loaded 2-core machine starts four processes slowly)
DURATION = 12.0  # s of simulated (here: wall) time
PERIOD = 1.0 / load_config(CONFIG_DIR / "hover.yaml").simulation.control_rate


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


def test_a_whole_config_and_a_flood_of_entries_in_flight_change_no_command_gap(tmp_path):
    domain = int(os.environ["ROS_DOMAIN_ID"])
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(domain))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", "--scenario", "hover"]
    cmd += ["--mode", "realtime", "--duration", str(DURATION), "--out", str(out)]
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path
    )
    lines = LineReader(p.stdout)
    client = None
    try:
        client = Client(domain)
        client.wait_sim_time(3.0)
        every = _every_key_of("hover", tmp_path)
        assert len(every) > 60  # every key hover.yaml sets, with the defaults it does not
        t_all, results = client.set(every)
        assert len(results) == len(every)
        assert all(r.successful for r in results), [r.reason for r in results if not r.successful][:3]
        client.wait_sim_time(6.0)
        t_flood, results = client.set([Parameter("controller.k_p", value=0.5)] * 1000)
        assert results and not any(r.successful for r in results)
        assert "request of 1000 parameters refused" in results[0].reason
        p.wait(timeout=WAIT + 2 * DURATION)
        log = lines.rest()
        assert p.returncode == 0, log[-3000:]
    finally:
        if client is not None:
            client.close()
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()  # its nodes die with it (parent-death signal)
    series = series_from_bag(out / "bag")
    t = np.asarray(series.channels["wrench"].t)
    for t_req in (t_all, t_flood):
        t_rel = t_req - series.t0_ns * 1e-9  # the channel's times count from t0_ns
        near = t[(t > t_rel - 0.5) & (t < t_rel + 2.0)]
        assert near.size > 100, f"no commands around the request at {t_req:.2f} s"
        assert np.max(np.diff(near)) <= 2 * PERIOD + 1e-6, (
            f"a command gap of {np.max(np.diff(near)):.3f} s around the request at {t_req:.2f} s"
        )
    pe = derived(series)["position_error"]
    after = np.asarray(pe["t"]) > 1.0
    assert np.max(np.asarray(pe["norm"])[after]) < 0.05
