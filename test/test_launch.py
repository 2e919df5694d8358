"""The launcher end to end, in subprocesses: clean exit, every process gone, failures reported."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import yaml

from conftest import CONFIG_DIR

ROOT = Path(__file__).resolve().parent.parent


def _launch(tmp_path, *args, timeout=240):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)           # the launcher picks a domain of its own
    return subprocess.run([sys.executable, "-m", "quad_mrp_control.launch", *args],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=tmp_path)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_short_scenario_exits_cleanly_and_leaves_no_process(tmp_path):
    out = tmp_path / "run"
    r = _launch(tmp_path, "--scenario", "hover", "--duration", "3", "--mode", "lockstep", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["failures"] == [] and set(s["exit_codes"].values()) == {0}
    assert all(_gone(pid) for pid in s["pids"].values())
    assert s["sim_time_reached_s"] >= 3.0
    assert s["bounds"]["within_certified_bounds"] and s["bounds"]["all_finite"]
    assert s["simulator"]["lockstep_timeouts"] == 0 and s["simulator"]["missed_cycles"] == 0
    assert s["loop"]["commands"] >= 290
    assert (out / "config.yaml").is_file() and (out / "logs" / "controller_node.log").is_file()
    assert "tracking:" in r.stdout and "latency" in r.stdout


def test_uncertified_config_fails_with_exit_code_1_and_the_reason(tmp_path):
    doc = yaml.safe_load((CONFIG_DIR / "hover.yaml").read_text())
    doc["/**"]["ros__parameters"]["vehicle"]["torque_max"] = [0.01, 0.01, 0.01]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    r = _launch(tmp_path, "--config", str(bad), "--duration", "2", "--out", str(tmp_path / "run"))
    assert r.returncode == 1
    assert "controller_node exited with code 1" in r.stderr
    assert "not certified" in r.stderr               # the node's log tail names the reason
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert all(_gone(pid) for pid in s["pids"].values())


def test_bad_arguments_exit_with_code_2(tmp_path):
    r = _launch(tmp_path, "--scenario", "no_such_scenario")
    assert r.returncode == 2 and "no_such_scenario" in r.stderr
    r = _launch(tmp_path, "--scenario", "hover", "--duration", "-1")
    assert r.returncode == 2 and "--duration" in r.stderr


def test_sigterm_stops_every_node_and_reports_the_interruption(tmp_path):
    """A `timeout` or a CI runner sends SIGTERM: the nodes go down with the launcher."""
    import signal
    import time

    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)
    p = subprocess.Popen([sys.executable, "-m", "quad_mrp_control.launch", "--scenario", "hover",
                          "--duration", "600", "--mode", "realtime", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        seen = ""
        while "all nodes up" not in seen and time.monotonic() < deadline and p.poll() is None:
            seen += p.stdout.readline()
        assert "all nodes up" in seen, seen
        p.send_signal(signal.SIGTERM)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, stdout + stderr
    assert "interrupted" in stderr
    s = json.loads((out / "summary.json").read_text())
    assert all(_gone(pid) for pid in s["pids"].values())
    assert set(s["exit_codes"]) == {"sim_node", "controller_node", "reference_node", "recorder"}
