"""Two vehicles side by side on one domain, by namespace: each flies as it flies alone.

Both sims had published the global /clock, and each controller heard both: its time
jumped back and forth (175 spurious failsafes, vehicles 744 m and 2.3 km off), both
launchers exited 0 and reported the same simulator. Now every node of a namespaced
vehicle runs on ``<ns>/clock`` and each launcher reads the statuses of its own namespace.

Lockstep is deterministic, so a vehicle flown beside another must match its solo run:
the same true position at every step both bags hold (to 1e-3 m, so the same tracking
error), the same command count (the simulator stops at the duration's step), no failsafe, and its summary names its own simulator. The two vehicles fly different hovers, so that one
that followed the other's clock, odometry or reference would not match.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG_DIR
from proc_helpers import clean_env, kill_all, wait_gone

from quad_mrp_control.tools.analysis.series import series_from_bag

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parent.parent
DURATION = "5"
VEHICLES = ("/uav1", "/uav2")


def _configs(tmp_path) -> dict[str, Path]:
    """/uav1 the hover scenario; /uav2 another hover point from another start."""
    doc = yaml.safe_load((CONFIG_DIR / "hover.yaml").read_text())
    p = doc["/**"]["ros__parameters"]
    p["trajectory"]["position"] = [1.0, -1.0, 2.0]
    p["simulation"]["initial_position"] = [1.6, -0.2, 1.4]
    p["simulation"]["initial_rpy_deg"] = [-20.0, 10.0, -30.0]
    other = tmp_path / "hover_uav2.yaml"
    other.write_text(yaml.safe_dump(doc))
    return {"/uav1": CONFIG_DIR / "hover.yaml", "/uav2": other}


def _start(tmp_path, ns: str, config: Path, out: Path, domain: str | None) -> subprocess.Popen:
    env = clean_env(PYTHONPATH=str(ROOT))
    env.pop("ROS_DOMAIN_ID", None)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    cmd = [
        sys.executable,
        "-m",
        "quad_mrp_control.tools.orchestrator",
        "--config",
        str(config),
        "--namespace",
        ns,
        "--duration",
        DURATION,
        "--mode",
        "lockstep",
        "--out",
        str(out),
    ]
    if domain is not None:
        cmd += ["--domain-id", domain]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path
    )


def _run_together(tmp_path, runs: dict[str, tuple[Path, Path]], domain: str | None) -> dict[str, dict]:
    """Start one launcher per vehicle at once, wait for all (with a deadline); the summaries."""
    procs = {ns: _start(tmp_path, ns, cfg, out, domain) for ns, (cfg, out) in runs.items()}
    texts: dict[str, str] = {}
    try:
        for ns, p in procs.items():
            o, e = p.communicate(timeout=150)
            texts[ns] = o + e
    finally:
        pids = []
        for ns, p in procs.items():
            if p.poll() is None:
                p.kill()  # its nodes get the parent-death signal
                p.wait(timeout=30)
            out = runs[ns][1]
            if (out / "summary.json").is_file():
                pids += json.loads((out / "summary.json").read_text()).get("pids", {}).values()
        kill_all(wait_gone(pids, timeout=20))
    for ns, p in procs.items():
        assert p.returncode == 0, f"{ns}: exit {p.returncode}\n{texts[ns]}"
    return {
        ns: {"summary": json.loads((out / "summary.json").read_text()), "stdout": texts[ns], "out": out}
        for ns, (_, out) in runs.items()
    }


def _truth_and_modes(out: Path, ns: str):
    """{stamp ns: true position} and the controller's mode changes, from the run's bag."""
    s = series_from_bag(out / "bag", namespace=ns)
    ch = s.channels["truth"]
    return dict(zip(ch["stamp_ns"].tolist(), np.asarray(ch["p"]))), [m for _, m in s.modes]


def test_two_namespaced_vehicles_on_one_domain_fly_as_they_fly_alone(tmp_path):
    cfgs = _configs(tmp_path)
    # alone: each on a domain of its own (the launcher chooses two free ones), at the same time
    solo = _run_together(
        tmp_path, {ns: (cfgs[ns], tmp_path / f"solo{ns.replace('/', '_')}") for ns in VEHICLES}, domain=None
    )
    assert solo["/uav1"]["summary"]["domain_id"] != solo["/uav2"]["summary"]["domain_id"]
    # together: one domain, two namespaces
    domain = os.environ["ROS_DOMAIN_ID"]  # this test session's own (conftest)
    pair = _run_together(
        tmp_path, {ns: (cfgs[ns], tmp_path / f"pair{ns.replace('/', '_')}") for ns in VEHICLES}, domain=domain
    )

    alone = {ns: solo[ns]["summary"] for ns in VEHICLES}
    # the two vehicles fly differently: a cross-wired pair could not match both solo runs
    assert (
        abs(
            alone["/uav1"]["tracking"]["position_error_m"]["rms_whole_flight"]
            - alone["/uav2"]["tracking"]["position_error_m"]["rms_whole_flight"]
        )
        > 0.05
    ), alone
    for ns in VEHICLES:
        s, a = pair[ns]["summary"], alone[ns]
        where = f"{ns}: {json.dumps(s.get('tracking'))} vs alone {json.dumps(a.get('tracking'))}"
        assert s["domain_id"] == int(domain) and s["failures"] == [], (ns, s["failures"])
        assert s["clock_topic"] == f"{ns}/clock"
        # its own simulator and controller, not the other vehicle's
        assert s["simulator"]["name"] == f"{ns}/sim_node: simulator", s["simulator"]
        assert s["controller"]["name"] == f"{ns}/controller_node: controller", s["controller"]
        assert f"simulator {ns}/sim_node:" in pair[ns]["stdout"]
        # step by step where it was alone, so the same tracking error (to 1e-3 m)
        truth, modes = _truth_and_modes(pair[ns]["out"], ns)
        truth_alone, _ = _truth_and_modes(solo[ns]["out"], ns)
        common = sorted(set(truth) & set(truth_alone))
        assert len(common) >= 490, (len(truth), len(truth_alone))
        dev = max(float(np.linalg.norm(truth[k] - truth_alone[k])) for k in common)
        assert dev < 1e-3, f"{ns}: {dev:.3g} m from its solo run; {where}"
        # (the summary's error is over the run as far as each one went, a step or two apart,
        # around a start error of a metre: the per-stamp comparison above is the one that counts)
        assert (
            abs(
                s["tracking"]["position_error_m"]["rms_whole_flight"]
                - a["tracking"]["position_error_m"]["rms_whole_flight"]
            )
            < 0.05
        ), where
        assert not [m for m in modes if m.startswith("failsafe")], modes
        # the sim stops itself at the duration's step (end_time), however loaded the machine
        # (it used to be stopped by a service call, 6 to 11 steps late under load)
        assert s["loop"]["commands"] == a["loop"]["commands"] == 501, (ns, s["loop"], a["loop"])
        assert s["sim_time_reached_s"] == a["sim_time_reached_s"] == 5.0, s["sim_time_reached_s"]
        # no failsafe, nothing rejected, no lost step
        assert s["controller"]["mode"] == "tracking" and s["controller"]["rejected_total"] == 0, s[
            "controller"
        ]
        assert s["simulator"]["lockstep_timeouts"] == 0, s["simulator"]
        log = (pair[ns]["out"] / "logs" / "controller_node.log").read_text()
        assert "mode: failsafe" not in log, log[-2000:]
        assert f"recording {ns}/clock" in (pair[ns]["out"] / "logs" / "recorder.log").read_text()
