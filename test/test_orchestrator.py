"""The launcher end to end, in subprocesses: clean exit, every process gone, failures reported."""

from __future__ import annotations

import contextlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG_DIR
from proc_helpers import LineReader, children, clean_env, environ_of, gone, kill_all, wait_gone

from quad_mrp_control.tools.orchestrator import (
    DOMAIN_RANGE,
    UNKNOWN_NODE_NAME,
    UNNAMED,
    Monitor,
    discovery_range,
)

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent


def _launch(tmp_path, *args, timeout=240, env=None):
    env = dict(os.environ if env is None else env, PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)  # the launcher picks a domain of its own
    return subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=tmp_path,
    )


def _end(p: subprocess.Popen, nodes: list[int]) -> None:
    """A failed test leaves nothing running: the launcher gets SIGTERM (it stops its
    nodes), then SIGKILL; nodes that outlive it (they run in sessions of their own) too."""

    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=30)
    kill_all(nodes)


def test_short_scenario_exits_cleanly_and_leaves_no_process(tmp_path):
    out = tmp_path / "run"
    r = _launch(tmp_path, "--scenario", "hover", "--duration", "3", "--mode", "lockstep", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["failures"] == [] and set(s["exit_codes"].values()) == {0}
    assert all(gone(pid) for pid in s["pids"].values())
    assert s["sim_time_reached_s"] >= 3.0
    # the sim stops at the duration, not after the summary and the shutdown
    assert s["sim_stop"].startswith("ok: stopped at step"), s["sim_stop"]
    assert s["sim_time_reached_s"] < 3.5
    assert s["margins"]["within_certified_bounds"] and s["margins"]["all_finite"]
    assert s["simulator"]["lockstep_timeouts"] == 0 and s["simulator"]["missed_cycles"] == 0
    assert s["loop"]["commands"] >= 290
    assert (out / "config.yaml").is_file() and (out / "logs" / "controller_node.log").is_file()
    assert "tracking:" in r.stdout and "latency" in r.stdout


def _uncertified(tmp_path, **extra) -> Path:
    doc = yaml.safe_load((CONFIG_DIR / "hover.yaml").read_text())
    doc["/**"]["ros__parameters"]["vehicle"]["torque_max"] = [0.01, 0.01, 0.01]
    doc["/**"]["ros__parameters"].update(extra)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    return bad


def test_an_uncertified_config_is_refused_with_exit_2_before_anything_starts(tmp_path):
    """It had started every node and exited 1 after 10 s: one line, exit 2, nothing written."""
    bad = _uncertified(tmp_path)
    r = _launch(tmp_path, "--config", str(bad), "--duration", "2", "--out", str(tmp_path / "run"), timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "not certified" in lines[0] and "--allow-uncertified" in lines[0], r.stderr
    assert str(bad) in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists() and "all nodes up" not in r.stdout


def test_the_certification_refusal_honours_the_option_and_the_files_allow_uncertified(tmp_path):
    from quad_mrp_control.core.config import load_config
    from quad_mrp_control.tools.orchestrator import certification_refusal

    bad = _uncertified(tmp_path)
    cfg = load_config(bad)
    assert "not certified: (" in certification_refusal(cfg, bad, False)
    assert certification_refusal(cfg, bad, True) is None
    allowed = _uncertified(tmp_path, allow_uncertified=True)
    assert certification_refusal(load_config(allowed), allowed, False) is None
    good = CONFIG_DIR / "hover.yaml"
    assert certification_refusal(load_config(good), good, False) is None


def test_bad_arguments_exit_with_code_2(tmp_path):
    r = _launch(tmp_path, "--scenario", "no_such_scenario")
    assert r.returncode == 2 and "no_such_scenario" in r.stderr
    r = _launch(tmp_path, "--scenario", "hover", "--duration", "-1")
    assert r.returncode == 2 and "--duration" in r.stderr


def test_sigterm_stops_every_node_and_reports_the_interruption(tmp_path):
    """A `timeout` or a CI runner sends SIGTERM: the nodes go down with the launcher.

    The launcher runs as in a user's shell (no PYTHONUNBUFFERED): its progress lines
    reach a pipe as they are printed, and every wait here has a deadline.
    """
    import signal

    out = tmp_path / "run"
    with _hover_running(tmp_path, out) as (p, stdout, stderr_reader, kids):
        # what it said about discovery is what its nodes run with
        assert "discovery LOCALHOST (default for a simulation)" in stdout.text, stdout.text
        assert len(kids) == 5, kids  # four nodes and the reference relay
        for pid in kids:
            e = environ_of(pid)
            assert e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST", (pid, e)
            # the nodes start before the launcher has chosen its domain and get it with
            # their go line (os.environ, which /proc/PID/environ does not show); they run on
            # the printed one, where the launcher's monitor found them all up
            assert "ROS_DOMAIN_ID" not in e or f"ROS_DOMAIN_ID={e['ROS_DOMAIN_ID']}" in stdout.text
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=60)
        stdout_text, stderr = stdout.rest(), stderr_reader.rest()
    assert p.returncode == 1, stdout_text + stderr
    assert "interrupted" in stderr
    s = json.loads((out / "summary.json").read_text())
    assert all(gone(pid) for pid in s["pids"].values())
    assert set(s["exit_codes"]) == {
        "sim_node",
        "controller_node",
        "reference_node",
        "reference_relay",
        "recorder",
    }
    assert s["discovery_range"] == "LOCALHOST"


def test_discovery_range_is_the_option_else_the_environment_else_localhost():
    assert discovery_range("SUBNET", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}) == (
        "SUBNET",
        "--discovery-range",
    )
    assert discovery_range(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}) == (
        "SUBNET",
        "$ROS_AUTOMATIC_DISCOVERY_RANGE",
    )
    assert discovery_range(None, {}) == ("LOCALHOST", "default for a simulation")
    assert discovery_range(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": ""})[0] == "LOCALHOST"
    with pytest.raises(ValueError, match="'EVERYWHERE'"):
        discovery_range(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "everywhere"})


def test_bad_discovery_range_exits_with_code_2_naming_it(tmp_path):
    r = _launch(tmp_path, "--scenario", "hover", "--discovery-range", "planet", "--out", str(tmp_path / "a"))
    assert r.returncode == 2 and "--discovery-range" in r.stderr and "'PLANET'" in r.stderr, r.stderr
    env_bad = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="everywhere")
    r = _launch(tmp_path, "--scenario", "hover", "--out", str(tmp_path / "b"), env=env_bad)
    assert r.returncode == 2 and "ROS_AUTOMATIC_DISCOVERY_RANGE='EVERYWHERE'" in r.stderr, r.stderr
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


class _FakeMonitor:
    """The monitor's diagnostics as a script: each spin delivers the next recorder status."""

    ns = ""
    status_name = Monitor.status_name

    def __init__(self, statuses):
        self.diag, self._statuses, self._n = {}, list(statuses), 0

    def spin(self, seconds):
        import time

        if self._statuses:
            self._n += 1
            self.diag["/recorder: recorder"] = {
                "received": time.monotonic() + self._n,
                **self._statuses.pop(0),
            }


def test_drain_waits_until_the_recorder_counts_stand_still_but_for_diagnostics():
    from quad_mrp_control.tools.orchestrator import Monitor

    lagging = [
        {"written./odom": 100, "written./cmd_wrench": 90, "written./diagnostics": 5},
        {"written./odom": 120, "written./cmd_wrench": 115, "written./diagnostics": 6},
        {"written./odom": 120, "written./cmd_wrench": 120, "written./diagnostics": 7},
        {"written./odom": 120, "written./cmd_wrench": 120, "written./diagnostics": 8},
    ]
    fake = _FakeMonitor(lagging)
    assert Monitor.recorder_drained(fake, since=0.0, timeout=10.0)
    assert fake._statuses == []  # it waited for the fourth status
    behind = [{"written./odom": 100 + i} for i in range(1000)]
    assert not Monitor.recorder_drained(_FakeMonitor(behind), since=0.0, timeout=0.3)


# -- the launcher's processes, domains and namespaces --------------------------------


def _start(tmp_path, *args, env_extra=None, **popen):
    """A launcher as a user's shell starts it; its stdout and stderr read on threads."""
    env = clean_env(PYTHONPATH=str(ROOT), **(env_extra or {}))
    env.pop("ROS_DOMAIN_ID", None)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    p = subprocess.Popen(
        [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        **popen,
    )
    return p, LineReader(p.stdout), LineReader(p.stderr)


def _domain_of(stdout_text: str) -> int:
    import re

    return int(re.search(r"ROS_DOMAIN_ID=(\d+)", stdout_text).group(1))


@contextlib.contextmanager
def _hover_running(tmp_path, out, **popen):
    """A 600 s real-time hover started as a user's shell starts it (:func:`_start`), once
    all its nodes are up: (process, stdout, stderr, node pids); nothing is left running."""
    p, stdout, stderr = _start(
        tmp_path, "--scenario", "hover", "--duration", "600", "--mode", "realtime", "--out", str(out), **popen
    )
    kids: list[int] = []
    try:
        assert stdout.wait_for("all nodes up", timeout=120), stdout.text + stderr.rest(0.1)
        kids += children(p.pid)
        yield p, stdout, stderr, kids
    finally:
        _end(p, kids)


def test_a_sigkilled_launcher_takes_its_nodes_with_it(tmp_path):
    """SIGKILL leaves the launcher no chance to stop anything: the nodes get the parent-death
    signal (they had run on forever, and a later launcher took their services for its own)."""
    import signal

    with _hover_running(tmp_path, tmp_path / "run") as (p, _, _, kids):
        assert len(kids) == 5, kids  # four nodes and the reference relay
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
        left = wait_gone(kids, timeout=30)
    assert left == [], f"nodes outlived the SIGKILLed launcher: {left}"


def test_a_second_launcher_of_the_same_vehicle_and_domain_refuses_naming_the_nodes(tmp_path):
    with _hover_running(tmp_path, tmp_path / "first") as (p, stdout, _, _):
        domain = _domain_of(stdout.text)
        r = _launch(
            tmp_path,
            "--scenario",
            "hover",
            "--duration",
            "2",
            "--domain-id",
            str(domain),
            "--out",
            str(tmp_path / "second"),
            timeout=60,
        )
        assert p.poll() is None  # the first run goes on
    assert r.returncode == 2, r.stdout + r.stderr
    # it names what it found in its 1.5 s of discovery: on a loaded machine not always all
    # of the first run's seven nodes (CI once saw only /sim_node and the first launcher's two),
    # but at least one, and only the first run's
    first_run = {
        "/sim_node",
        "/controller_node",
        "/reference_node",
        "/reference_relay",
        "/recorder",
        "/quad_mrp_launch",
        "/quad_mrp_launch_streams",
    }
    named = set(re.findall(r"node (/[A-Za-z0-9_/]+)", r.stderr))
    assert named and named <= first_run, r.stderr
    assert "not starting" in r.stderr and f"ROS_DOMAIN_ID={domain}" in r.stderr
    assert not (tmp_path / "second").exists()  # nothing started, nothing written


class _Graph:
    """A discovery that names the clock publisher's node only after ``named_after`` spins."""

    def __init__(self, named_after: int):
        self.spins, self.named_after = 0, named_after

    def get_node_names_and_namespaces(self):
        return [("sim_node", "/")] if self.spins >= self.named_after else []

    def get_publishers_info_by_topic(self, topic):
        from types import SimpleNamespace

        named = self.spins >= self.named_after
        return [SimpleNamespace(node_name="sim_node" if named else UNKNOWN_NODE_NAME,
                                node_namespace="/" if named else "_NODE_NAMESPACE_UNKNOWN_")]  # fmt: skip


def _preflight_on(graph, seconds):
    from types import SimpleNamespace

    fake = SimpleNamespace(node=graph, ns="", clock_topic="/clock")

    def spin(dt):
        time.sleep(dt)
        graph.spins += 1

    fake.spin = spin
    fake._conflicts = lambda any_node: Monitor._conflicts(fake, any_node)
    return Monitor.preflight(fake, seconds, False)


def test_a_clock_publisher_discovery_has_not_named_keeps_the_preflight_listening_for_its_name():
    """On a loaded machine the first run's clock publisher was found before its node's name:
    the refusal named nobody. The preflight now listens on (up to NAMING_WAIT × its time) until
    the name arrives, and says so when it never does."""
    found = _preflight_on(_Graph(named_after=4), seconds=0.2)  # named after 0.4 s: past 0.2 s
    assert "node /sim_node" in found and "a publisher of /clock: node /sim_node" in found, found
    never = _preflight_on(_Graph(named_after=10**9), seconds=0.2)
    assert never == [f"a publisher of /clock: {UNNAMED}"]


def test_a_clock_publisher_the_launcher_did_not_start_is_refused(ros_context, tmp_path):
    """A second simulator (or a bag playing back) on the vehicle's clock topic: refused, named."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    node = rclpy.create_node("other_sim", context=ros_context)
    try:
        node.create_publisher(Clock, "/uav3/clock", 10)
        r = _launch(
            tmp_path,
            "--scenario",
            "hover",
            "--duration",
            "2",
            "--namespace",
            "/uav3",
            "--domain-id",
            os.environ["ROS_DOMAIN_ID"],
            # both participants are fresh: under load discovery took over the default 1.5 s
            "--preflight-s",
            "6",
            "--out",
            str(tmp_path / "run"),
            timeout=60,
        )
    finally:
        node.destroy_node()
    assert r.returncode == 2, r.stdout + r.stderr
    assert "a publisher of /uav3/clock: node /other_sim" in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


def test_a_launcher_started_with_sigint_ignored_still_stops_on_sigint(tmp_path):
    """A script's `launcher &` inherits SIGINT ignored: the launcher handles it all the same,
    and its nodes (which would inherit it too) stop on the SIGINT it sends them."""
    import signal

    out = tmp_path / "run"
    with _hover_running(tmp_path, out, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) as (
        p,
        _,
        stderr,
        kids,
    ):
        p.send_signal(signal.SIGINT)
        p.wait(timeout=45)
        err = stderr.rest()
    assert p.returncode == 1, err
    s = json.loads((out / "summary.json").read_text())
    assert s["failures"] == ["interrupted"], s["failures"]  # every node stopped on SIGINT
    assert set(s["exit_codes"]) == {
        "sim_node",
        "controller_node",
        "reference_node",
        "reference_relay",
        "recorder",
    }
    assert wait_gone(kids, timeout=5) == []


def test_two_launchers_without_a_domain_get_different_free_domains(tmp_path):
    """Each takes the lock file of the domain it chooses for the run: two that start together
    never share one (a random pick had collided). Here every lock but four is held already:
    they must take two of those four, not the same."""
    import fcntl

    locks = tmp_path / "locks"
    locks.mkdir()
    free = set(DOMAIN_RANGE[:4])
    held = []
    for d in DOMAIN_RANGE:
        if d not in free:
            f = open(locks / f"domain-{d}.lock", "w")
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            held.append(f)
    env = {"QUAD_MRP_LAUNCH_LOCK_DIR": str(locks)}
    runs = [
        _start(
            tmp_path,
            "--scenario",
            "hover",
            "--duration",
            "1",
            "--no-record",
            "--out",
            str(tmp_path / f"run{i}"),
            env_extra=env,
        )
        for i in range(2)
    ]
    try:
        for p, _, _ in runs:
            p.wait(timeout=120)
        texts = [(o.rest(), e.rest()) for _, o, e in runs]
    finally:
        for p, _, _ in runs:
            _end(p, [])
        for f in held:
            f.close()
    for (p, _, _), (o, e) in zip(runs, texts):
        assert p.returncode == 0, o + e
    domains = [json.loads((tmp_path / f"run{i}" / "summary.json").read_text())["domain_id"] for i in range(2)]
    assert domains[0] != domains[1] and set(domains) <= free, (domains, texts)
    assert "free: its lock file held for the run" in texts[0][0]


def test_the_summary_is_printed_when_it_cannot_be_written(tmp_path):
    """A full disk had left a traceback and a 0-byte summary.json: the terminal has it all
    the same, and the launcher says what it could not write (exit 1)."""
    out = tmp_path / "run"
    (out / "summary.json").mkdir(parents=True)  # as unwritable as a full disk, even for root
    r = _launch(
        tmp_path,
        "--scenario",
        "hover",
        "--duration",
        "1",
        "--no-record",
        "--overwrite",  # a directory summary.json is not the launcher's: it stays
        "--out",
        str(out),
        timeout=120,
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert "tracking:" in r.stdout and "loop:" in r.stdout, r.stdout
    assert f"FAILED: could not write {out / 'summary.json'}" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert [x.name for x in out.iterdir() if x.name.startswith(".")] == []  # no temporary left


def test_the_monitor_takes_the_statuses_of_its_own_namespace_only():
    """/diagnostics is global: /uav2's simulator is not /uav1's (it had been taken by suffix)."""
    from types import SimpleNamespace

    def status(name):
        return SimpleNamespace(name=name, level=0, message="ok", values=[])

    fake = SimpleNamespace(ns="/uav1", diag={})
    msg = SimpleNamespace(
        status=[
            status("/uav2/sim_node: simulator"),
            status("/uav1/sim_node: simulator"),
            status("/sim_node: simulator"),
            status("/uav1/x/sim_node: simulator"),
        ]
    )
    Monitor._on_diag(fake, msg)
    assert set(fake.diag) == {"/uav1/sim_node: simulator"}
    root = SimpleNamespace(ns="", diag={})
    Monitor._on_diag(root, msg)
    assert set(root.diag) == {"/sim_node: simulator"}


def test_the_debug_topics_keep_about_100_hz_at_the_configs_rig_rate():
    """Without --odom-rate sim_node steps at simulation.odom_rate (360 Hz: a mocap rig); the
    controller's ~/ topics are decimated to about 100 Hz from that rate, as from --odom-rate."""
    from argparse import Namespace

    from quad_mrp_control.tools.orchestrator import debug_decimation

    assert debug_decimation(Namespace(debug_decimation=None, odom_rate=None, config_odom_rate=360.0)) == 4
    assert debug_decimation(Namespace(debug_decimation=None, odom_rate=200.0, config_odom_rate=360.0)) == 2
    assert debug_decimation(Namespace(debug_decimation=None, odom_rate=None, config_odom_rate=0.0)) == 1
    assert debug_decimation(Namespace(debug_decimation=3, odom_rate=None, config_odom_rate=360.0)) == 3


@pytest.mark.parametrize("value", ["0", "-1", "nan", "61"])
def test_a_bad_preflight_time_exits_2_naming_it_before_anything_starts(tmp_path, value):
    r = _launch(
        tmp_path, "--scenario", "hover", "--preflight-s", value, "--out", str(tmp_path / "run"), timeout=60
    )
    assert r.returncode == 2 and "--preflight-s" in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


# -- the run's directory, its domain, a clock that stands still, the faults ----------------------


def test_a_non_empty_out_is_refused_with_exit_2_unless_overwrite(tmp_path):
    """--out had overwritten a user's summary.json and logs without a word."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"mine": 1}')
    r = _launch(tmp_path, "--scenario", "hover", "--duration", "1", "--out", str(out), timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "not empty (summary.json)" in lines[0] and "--overwrite" in lines[0], r.stderr
    assert (out / "summary.json").read_text() == '{"mine": 1}' and sorted(os.listdir(out)) == ["summary.json"]
    (tmp_path / "file").write_text("x")
    r = _launch(tmp_path, "--scenario", "hover", "--out", str(tmp_path / "file"), timeout=60)
    assert r.returncode == 2 and "not a directory" in r.stderr, r.stderr


def test_overwrite_replaces_the_launchers_own_outputs_and_nothing_else(tmp_path):
    from quad_mrp_control.tools.orchestrator import _clear_outputs, out_refusal

    out = tmp_path / "run"
    (out / "bag").mkdir(parents=True)
    (out / "bag" / "bag_0.mcap").write_text("old")
    (out / "logs").mkdir()
    (out / "logs" / "sim_node.log").write_text("old")
    for name in ("summary.json", "config.yaml", "notes.txt"):
        (out / name).write_text("old")
    assert out_refusal(out, overwrite=False) and out_refusal(out, overwrite=True) is None
    assert out_refusal(tmp_path / "new", overwrite=False) is None
    _clear_outputs(out)
    assert sorted(os.listdir(out)) == ["notes.txt"]


def test_two_launchers_of_one_vehicle_started_together_on_one_domain_exactly_one_runs(tmp_path):
    """Both had refused (3 of 8 tries: each saw the other's monitor in its discovery). The
    vehicle's lock is taken before discovery: one runs, the other refuses naming the holder."""
    locks = tmp_path / "locks"
    domain = os.environ["ROS_DOMAIN_ID"]
    for attempt in range(3):
        runs = [
            _start(
                tmp_path,
                "--scenario",
                "hover",
                "--duration",
                "1",
                "--no-record",
                "--namespace",
                "/race",
                "--domain-id",
                domain,
                "--out",
                str(tmp_path / f"run{attempt}-{i}"),
                env_extra={"QUAD_MRP_LAUNCH_LOCK_DIR": str(locks)},
            )
            for i in range(2)
        ]
        try:
            for p, _, _ in runs:
                p.wait(timeout=120)
            texts = [o.rest() + e.rest() for _, o, e in runs]
        finally:
            for p, _, _ in runs:
                _end(p, [])
        codes = [p.returncode for p, _, _ in runs]
        assert sorted(codes) == [0, 2], (attempt, codes, texts)
        winner, loser = (0, 1) if codes[0] == 0 else (1, 0)
        assert "another launcher of this vehicle holds it" in texts[loser], texts[loser]
        assert f"quad_mrp_launch pid {runs[winner][0].pid}" in texts[loser], texts[loser]
        assert not (tmp_path / f"run{attempt}-{loser}").exists()


def test_a_simulation_stopped_from_outside_ends_the_run_with_a_line_saying_so(tmp_path):
    """`ros2 service call /sim_node/stop` in a real-time run: the launcher had waited in
    silence up to its wall limit (80 min for a 240 s run). Now it says it waits, then ends
    the run (exit 1) once /clock has stood still for --clock-timeout."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    p, stdout, stderr = _start(
        tmp_path,
        "--scenario",
        "hover",
        "--duration",
        "240",
        "--mode",
        "realtime",
        "--no-record",
        "--clock-timeout",
        "4",
        "--out",
        str(tmp_path / "run"),
    )
    kids: list[int] = []
    ctx = Context()
    try:
        assert stdout.wait_for("all nodes up", timeout=120), stdout.text + stderr.rest(0.1)
        kids = children(p.pid)
        rclpy.init(context=ctx, domain_id=_domain_of(stdout.text))
        node = rclpy.create_node("stop_caller", context=ctx)
        client = node.create_client(Trigger, "/sim_node/stop")
        assert client.wait_for_service(timeout_sec=30)
        time.sleep(1.0)  # it runs
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        fut = client.call_async(Trigger.Request())
        end = time.monotonic() + 30
        while not fut.done() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        assert fut.done() and fut.result().success, fut.result()
        node.destroy_node()
        p.wait(timeout=90)
        out_text, err_text = stdout.rest(), stderr.rest()
    finally:
        rclpy.try_shutdown(context=ctx)
        _end(p, kids)
    assert p.returncode == 1, out_text + err_text
    assert "waiting for sim time to reach 240 s" in out_text, out_text
    assert "the simulation stopped advancing: /clock stood at t = " in err_text, err_text
    assert "sim_node says: stopped at t =" in err_text, err_text
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert any(f.startswith("the simulation stopped advancing") for f in s["failures"]), s["failures"]
    assert s["sim_time_reached_s"] < 60.0


def test_the_clock_watch_notices_a_still_clock_then_calls_it_stalled():
    from quad_mrp_control.tools.orchestrator import ClockWatch

    w = ClockWatch(timeout=10.0, now=0.0, notice=3.0, progress=60.0)
    assert w.update(0.0, 1.0)[0] == "ok"
    assert w.update(0.5, 2.5)[0] == "ok"  # it moved at 2.5 s
    assert w.update(0.5, 5.4)[0] == "ok"
    assert w.update(0.5, 5.6) == ("notice", 5.6 - 2.5)  # once per standstill
    assert w.update(0.5, 9.0)[0] == "ok"
    assert w.update(0.5, 12.6)[0] == "stalled"
    w = ClockWatch(timeout=10.0, now=0.0, notice=3.0, progress=60.0)
    states = [w.update(0.01 * k, 0.5 * k)[0] for k in range(1, 250)]  # 124.5 s of a moving clock
    assert states.count("progress") == 2 and "stalled" not in states and "notice" not in states


def test_the_faults_name_the_node_and_an_older_nodes_missing_keys_are_none():
    from quad_mrp_control.tools.orchestrator import run_faults

    sim = {"name": "/uav1/sim_node: simulator", "steps": 1000, "missed_cycles": 50}
    ctrl = {"name": "/uav1/controller_node: controller"}
    assert run_faults({"simulator": sim, "controller": ctrl}) == []  # no stall keys: no fault
    assert run_faults({}) == []
    sim.update(
        command_stalls=1,
        command_stall_max_s=2.04,
        command_stall_total_s=2.04,
        command_stall_log="t=12.30 s: 2.04 s, hover",
        loss_action="hover",
        missed_cycles=51,
    )
    ctrl.update(late_odometry=3, late_odometry_max_s=0.4)
    rec = {"messages_missing": 5, "missed": {"/uav1/odom": 4}, "tail_missing": {"/uav1/cmd_wrench": 1}}
    faults = run_faults({"simulator": sim, "controller": ctrl, "recording": rec})
    assert faults == [
        "/uav1/sim_node: 1 command stall past its timeout (longest 2.04 s, 2.04 s in all; loss action "
        "hover): t=12.30 s: 2.04 s, hover",
        "/uav1/sim_node: 51 missed cycles of 1000 steps (5.10 % > 5 %, --max-missed-fraction)",
        "/uav1/controller_node: 3 odometry messages older than odom_timeout when processed (oldest 0.40 s)",
        "recorder: 5 messages missing from the bag; sent but never received: /uav1/odom 4; published by "
        "the controller beyond the bag's end: /uav1/cmd_wrench 1",
    ]
    assert len(run_faults({"simulator": sim}, max_missed_fraction=0.06)) == 1  # 5.1 % is within 6 %


def test_the_recording_summary_counts_a_tail_the_controller_published_beyond_the_bag(tmp_path):
    from quad_mrp_control.tools.orchestrator import recording_summary
    from quad_mrp_control.tools.recording import missed_custom_data

    bag = tmp_path / "bag"
    bag.mkdir()
    topics = [
        {"topic_metadata": {"name": n}, "message_count": c} for n, c in (("/cmd_wrench", 95), ("/odom", 99))
    ]
    doc = {
        "rosbag2_bagfile_information": {
            "topics_with_message_count": topics,
            "custom_data": missed_custom_data({"/cmd_wrench": 3}),
        }
    }
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    r = recording_summary(bag, {"lost./odom": 2}, {"commands_published": 100}, "")
    assert r["missed"] == {"/cmd_wrench": 3} and r["source"].startswith("bag metadata.yaml")
    assert r["tail_missing"] == {"/cmd_wrench": 2, "/cmd_rotor_thrusts": 100}
    assert r["lost"] == {"/odom": 2} and r["messages_missing"] == 3 + 102 + 2
    # no metadata (a killed recorder): its last status
    r = recording_summary(tmp_path / "none", {"missed./odom": 7}, None, "")
    assert r["missed"] == {"/odom": 7} and r["source"] == "the recorder's last status"


def test_a_controller_stopped_for_2_s_in_real_time_is_a_stall_named_in_the_summary_and_exit_3(tmp_path):
    """SIGSTOP of the controller child for 2 s in a real-time hover: the simulator flies its
    loss action and says ERROR on /diagnostics while the stall lasts; the launcher's monitor
    sees the ERROR, its summary names the stall and the node, and it exits 3 (it had exited 0)."""
    import signal

    out = tmp_path / "run"
    p, stdout, stderr = _start(
        tmp_path, "--scenario", "hover", "--duration", "12", "--mode", "realtime", "--out", str(out)
    )
    kids: list[int] = []
    ctrl, stopped = None, False
    try:
        assert stdout.wait_for("all nodes up", timeout=120), stdout.text + stderr.rest(0.1)
        kids = children(p.pid)
        ctrl = next(k for k in kids if b"controller_node" in Path(f"/proc/{k}/cmdline").read_bytes())
        time.sleep(3.0)  # hovering
        os.kill(ctrl, signal.SIGSTOP)
        stopped = True
        time.sleep(2.0)
        os.kill(ctrl, signal.SIGCONT)
        stopped = False
        p.wait(timeout=120)
        text = stdout.rest() + stderr.rest()
    finally:
        if stopped:
            os.kill(ctrl, signal.SIGCONT)
        _end(p, kids)
    assert p.returncode == 3, text
    s = json.loads((out / "summary.json").read_text())
    sim = s["simulator"]
    assert sim["command_stalls"] >= 1 and sim["command_stall_max_s"] >= 1.0, sim
    assert "hover" in sim["command_stall_log"], sim  # the loss action it flew
    assert s["diagnostics_errors"]["/sim_node: simulator"]["count"] >= 1, s.get("diagnostics_errors")
    assert "FAULT: /sim_node: " in text and "command stall" in text and "past its timeout" in text, text
    assert "ERROR on /diagnostics from /sim_node: simulator" in text, text
    assert s["failures"] == [] and any(f.startswith("/sim_node: ") for f in s["faults"]), s["faults"]
