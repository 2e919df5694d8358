"""A launcher run records a bag that Jazzy's tools and both decoders read, with nothing lost.

One short lockstep hover run (module fixture) in subprocesses, as a user runs it; then the
bag is read back with rosbags (AnyReader) and every message also with rclpy's
deserialize_message, and checked against what the nodes say they sent.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
DURATION = 8.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("launch_recording")
    out = tmp / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "quad_mrp_control.tools.orchestrator",
            "--scenario",
            "hover",
            "--duration",
            str(DURATION),
            "--mode",
            "lockstep",
            "--segment-s",
            "1.0",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def _read(bag: Path):
    """{topic: [(log_time_ns, msgtype, raw bytes, rosbags message)]} of the whole bag."""
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([bag]) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (ts, conn.msgtype, raw, reader.deserialize(raw, conn.msgtype))
            )
    return out


def _rclpy_type(msgtype: str):
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_the_run_directory_holds_a_jazzy_mcap_bag_with_config_and_summary(run_dir):
    meta = yaml.safe_load((run_dir / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert len(meta["relative_file_paths"]) >= 2  # segments of 1 s
    assert all((run_dir / "bag" / f).is_file() for f in meta["relative_file_paths"])
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    for name in (
        "/odom",
        "/ground_truth/odom",
        "/reference",
        "/cmd_wrench",
        "/cmd_rotor_thrusts",
        "/controller_node/sigma_p",
        "/controller_node/desired_attitude",
        "/controller_node/mode",
        "/diagnostics",
        "/clock",
    ):
        assert name in topics and topics[name]["message_count"] > 0, name
        assert topics[name]["topic_metadata"]["offered_qos_profiles"], name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["bag"] == str(run_dir / "bag") and summary["failures"] == []
    assert summary["exit_codes"]["recorder"] == 0
    assert (run_dir / "config.yaml").is_file()


def test_every_message_decodes_alike_with_rclpy_and_rosbags(run_dir):
    from rclpy.serialization import deserialize_message

    msgs = _read(run_dir / "bag")
    meta = yaml.safe_load((run_dir / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert {k: len(v) for k, v in msgs.items()} == {k: v for k, v in counts.items() if v}
    for rows in msgs.values():
        cls = _rclpy_type(rows[0][1])
        for _, _, raw, m in rows:
            r = deserialize_message(bytes(raw), cls)
            if hasattr(r, "header"):
                assert _ns(r.header.stamp) == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    odom_r = deserialize_message(bytes(msgs["/odom"][-1][2]), _rclpy_type("nav_msgs/msg/Odometry"))
    odom_b = msgs["/odom"][-1][3]
    assert (odom_r.pose.pose.position.x, odom_r.pose.pose.orientation.w, odom_r.twist.twist.angular.z) == (
        odom_b.pose.pose.position.x,
        odom_b.pose.pose.orientation.w,
        odom_b.twist.twist.angular.z,
    )
    assert odom_r.child_frame_id == odom_b.child_frame_id == "base_link"


def test_nothing_the_loop_sent_is_missing_from_the_bag(run_dir):
    msgs = _read(run_dir / "bag")
    summary = json.loads((run_dir / "summary.json").read_text())
    dt_ns = 10_000_000  # 100 Hz
    odom = sorted({_ns(m.header.stamp) for *_, m in msgs["/odom"]})
    truth = sorted({_ns(m.header.stamp) for *_, m in msgs["/ground_truth/odom"]})
    # every step from 0 to the last one, no gap, in both the measured and the true odometry
    # (the sim may be stopped between the odometry and the ground truth of its last step)
    assert odom == list(range(0, odom[-1] + 1, dt_ns))
    assert truth == odom or truth == odom[:-1]
    assert odom[-1] >= DURATION * 1e9
    # one command per step, each stamped with the odometry it answers
    for topic in ("/cmd_wrench", "/cmd_rotor_thrusts"):
        stamps = [_ns(m.header.stamp) for *_, m in msgs[topic]]
        assert len(stamps) == len(set(stamps))
        assert set(stamps) <= set(odom)
        # none missing but at the very end: the last step may be unanswered, and SIGINT may
        # stop the controller between the rotor thrusts and the wrench of the step before it
        assert set(odom[:-2]) <= set(stamps)
        assert stamps[0] == 0  # the first command is there too
    # the launcher's monitor stops counting at the summary, the nodes run on until SIGINT
    assert len(msgs["/cmd_wrench"]) >= summary["loop"]["commands"] > 0
    # debug topics: one sample per command (hover: debug_decimation 1 at 100 Hz)
    # (the controller may be stopped between its last command and its debug topics)
    assert len(msgs["/cmd_wrench"]) - 1 <= len(msgs["/controller_node/sigma_p"]) <= len(msgs["/cmd_wrench"])
    assert [m.data for *_, m in msgs["/controller_node/mode"]][-1] == "tracking"


def test_analysis_of_the_recorded_run_matches_the_core_run_and_draws_the_figures(run_dir, tmp_path):
    import numpy as np

    from quad_mrp_control.analyze import main as analyze
    from quad_mrp_control.core import load_config
    from quad_mrp_control.core.sim.closed_loop import simulate
    from quad_mrp_control.tools.analysis import compute_metrics, series_from_bag, series_from_core_log

    out = tmp_path / "figures"
    assert analyze([str(run_dir), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["missing_topics"] == [] and m["position_error_source"] == "ground truth − reference"
    for png in (
        "fig5_position_attitude",
        "fig6_saturations",
        "fig7_thrust_torque",
        "fig8_path3d",
        "fig9_errors",
    ):
        head = (out / f"{png}.png").read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n"
        w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        assert w >= 800 and h >= 500, (png, w, h)
    assert (out / "metrics.md").read_text().strip()

    # the same scenario in the core alone (same seed, same steps) gives the same metrics
    cfg = load_config(run_dir / "config.yaml")
    bag = series_from_bag(run_dir / "bag", config=cfg)
    t_end = float(np.round(bag.channels["truth"].t[-1], 2))  # the nodes run on until SIGINT
    core_log = simulate(cfg, duration=t_end)
    mb = compute_metrics(bag, 0.1, after=1.0)
    mc = compute_metrics(series_from_core_log(core_log, cfg), 0.1, after=1.0)
    assert abs(mb["position_error_m"]["rms"] - mc["position_error_m"]["rms"]) < 1e-3
    assert abs(mb["position_error_m"]["max"] - mc["position_error_m"]["max"]) < 2e-3
    assert (
        abs(mb["margins"]["thrust_certified"]["margin"] - mc["margins"]["thrust_certified"]["margin"]) < 1e-3
    )
    assert mb["margins"]["within_certified_bounds"] is True


# -- a recorder that stalls --------------------------------------------------------------------

STALL_DURATION = 20.0  # sim s of the run (lockstep, about 20-30 wall s here)
PER_STEP = (
    "/odom",
    "/ground_truth/odom",
    "/clock",
    "/cmd_wrench",
    "/cmd_rotor_thrusts",
    "/controller_node/sigma_p",
    "/controller_node/desired_attitude",
)


def _stamps(bag: Path) -> dict[str, list[int]]:
    """The distinct stamps (ns) of each per-step topic in the bag (a Clock's is its clock)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, set] = {t: set() for t in PER_STEP}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic in PER_STEP]
        ):
            m = reader.deserialize(raw, conn.msgtype)
            st = m.clock if conn.topic == "/clock" else m.header.stamp
            out[conn.topic].add(_ns(st))
    return {t: sorted(v) for t, v in out.items()}


def test_a_recorder_stopped_for_5_s_loses_nothing_or_the_launcher_says_exactly_how_much(tmp_path):
    """SIGSTOP of the recorder for 5 s in a lockstep run: 169-172 of 2001 steps were missing
    from every per-step topic (the writers' history of 200 overran) while the recorder and
    the launcher exited 0 and the summary still said 2001 commands. Now the bag holds every
    step, or the launcher exits 3 with a FAULT line, and the summary and the bag's metadata
    carry the exact count of every topic's missing steps."""
    from proc_helpers import LineReader, children, clean_env, kill_all

    from quad_mrp_control.tools.recording import read_missed

    out = tmp_path / "run"
    env = clean_env(PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)
    p = subprocess.Popen(
        [sys.executable, "-m", "quad_mrp_control.tools.orchestrator", "--scenario", "hover"]
        + ["--duration", str(STALL_DURATION), "--mode", "lockstep", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    stdout, stderr = LineReader(p.stdout), LineReader(p.stderr)
    kids, recorder, stopped = [], None, False
    try:
        assert stdout.wait_for("all nodes up", timeout=120), stdout.text + stderr.rest(0.1)
        kids = children(p.pid)
        recorder = next(k for k in kids if b"recorder_node" in Path(f"/proc/{k}/cmdline").read_bytes())
        time.sleep(1.0)  # the run is under way
        os.kill(recorder, signal.SIGSTOP)
        stopped = True
        time.sleep(5.0)
        os.kill(recorder, signal.SIGCONT)
        stopped = False
        p.wait(timeout=300)
    finally:
        if stopped:
            os.kill(recorder, signal.SIGCONT)
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
        kill_all(kids)
    text = stdout.rest() + stderr.rest()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failures"] == [], text
    stamps = _stamps(out / "bag")
    dt = 10_000_000  # 100 Hz
    steps = stamps["/odom"][-1] // dt + 1
    # a step missing from a topic: a stamp between its first and last that is not there
    missing = {t: (v[-1] - v[0]) // dt + 1 - len(v) for t, v in stamps.items()}
    assert steps >= STALL_DURATION * 100
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())
    missed = read_missed(meta)
    for t, n in missing.items():  # exact, per topic, in the metadata and the summary (0 included)
        assert missed.get(t, 0) == n, (t, n, missed)
        assert summary["recording"]["missed"].get(t, 0) == n, (t, n, summary["recording"])
    total = summary["recording"]["messages_missing"]
    assert total >= sum(missing.values())
    if total == 0:  # the recorder kept up
        assert p.returncode == 0 and summary["faults"] == [], text
        return
    # (a latched topic of depth 1, the reference's windows, may miss some too: counted alike)
    assert p.returncode == 3, text
    assert any(f.startswith(f"recorder: {total} messages missing from the bag") for f in summary["faults"])
    assert f"FAULT: recorder: {total} messages missing" in text
