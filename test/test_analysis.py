"""analyze: bags written from core closed-loop runs give the core's own metrics, the figures, and
clear failures (no DDS: the bags are written with rosbags, see bag_fixtures.py)."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import matplotlib  # noqa: F401
import numpy as np
import pytest
import rosbags  # noqa: F401  (required: a missing one fails, not skips)

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_fixtures import (
    LATENCY_S,
    REJECTED,
    SIM_LATENCY_MS,
    bare_file,
    write_bag,  # noqa: E402
    write_run_dir,
)

from quad_mrp_control import analyze, diagnostics, scenario  # noqa: E402
from quad_mrp_control.core.config import load_config  # noqa: E402
from quad_mrp_control.core.law.certifier import certify  # noqa: E402
from quad_mrp_control.core.law.rotation import rot_to_quat  # noqa: E402
from quad_mrp_control.core.sim.closed_loop import simulate  # noqa: E402
from quad_mrp_control.tools import orchestrator  # noqa: E402
from quad_mrp_control.tools.analysis import metrics as M  # noqa: E402
from quad_mrp_control.tools.analysis.figures import DPI, FIGURES  # noqa: E402
from quad_mrp_control.tools.analysis.series import (
    merge_reference_points,
    series_from_bag,  # noqa: E402
    series_from_core_log,
)

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"


def png_size(path) -> tuple[int, int]:
    data = Path(path).read_bytes()[:24]
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", path
    return struct.unpack(">II", data[16:24])


def expected_size(name) -> tuple[int, int]:
    w, h = FIGURES[name][1]
    return int(round(w * DPI)), int(round(h * DPI))


@pytest.fixture(scope="module")
def hover():
    cfg = load_config(CONFIG / "hover.yaml")
    return cfg, simulate(cfg, 6.0)


@pytest.fixture(scope="module")
def paper():
    cfg = load_config(CONFIG / "paper_sim.yaml")
    return cfg, simulate(cfg, 11.5)  # the upside-down start and the first flip (10 s)


@pytest.fixture(scope="module")
def hover_bag(hover, tmp_path_factory):
    cfg, log = hover
    return write_bag(tmp_path_factory.mktemp("hover") / "bag", log, cfg)


@pytest.fixture(scope="module")
def paper_run(paper, tmp_path_factory):
    cfg, log = paper
    return write_run_dir(
        tmp_path_factory.mktemp("runs") / "paper_sim-20260101T000000", log, cfg, CONFIG / "paper_sim.yaml"
    )


def close(a, b, tol=1e-6):
    if a is None or b is None:
        return a is b
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=tol, atol=tol)


# -- pure pieces ---------------------------------------------------------------------------------
def test_hermite_convergence_intervals_and_wrap():
    tk = np.linspace(0.0, 2.0, 11)
    y, dy = tk**3 - tk, 3 * tk**2 - 1  # a cubic: Hermite is exact
    t = np.linspace(-0.5, 2.5, 301)
    out = M.hermite(t, tk, y, dy)
    inside = (t >= 0) & (t <= 2)
    assert np.allclose(out[inside], t[inside] ** 3 - t[inside], atol=1e-12)
    assert np.all(np.isnan(out[~inside]))
    assert not np.isnan(M.hermite([1.05], np.array([0.0, 1.0, 1.1, 5.0]), np.arange(4.0), max_gap=1.0)[0])
    assert np.isnan(M.hermite([3.0], np.array([0.0, 1.0, 1.1, 5.0]), np.arange(4.0), max_gap=1.0)[0])
    tt = np.arange(10.0)
    assert M.convergence_time(tt, [5, 4, 0.05, 0.2, 0.05, 0.01, 0.01, 0.01, 0.01, 0.01], 0.1) == 4.0
    assert M.convergence_time(tt, np.full(10, 0.01), 0.1) == 0.0
    assert M.convergence_time(tt, np.r_[np.zeros(9), 1.0], 0.1) is None
    st = M.interval_stats(np.r_[np.arange(0, 1, 0.01), np.arange(1.04, 2, 0.01)])
    assert st["gaps_over_2x_nominal"] == 1 and abs(st["max_interval_s"] - 0.05) < 1e-9
    assert abs(st["nominal_interval_s"] - 0.01) < 1e-9
    assert M.margins([1.0, -3.0], 4.0)["margin"] == 1.0


def test_reference_points_merge_by_time_later_wins():
    a = (np.array([0, 10, 20]), {"x": np.array([[0.0], [1.0], [2.0]])})
    b = (np.array([20, 30, 10]), {"x": np.array([[22.0], [33.0], [11.0]])})
    t, out = merge_reference_points([a, b])
    assert t.tolist() == [0, 10, 20, 30]
    assert out["x"][:, 0].tolist() == [0.0, 11.0, 22.0, 33.0]


def test_diagnostic_values_parse_as_printed():
    P = diagnostics.parse
    assert P("torque_bound_Nm", "[0.806, 0.972, 1.18]") == [0.806, 0.972, 1.18]
    assert P("thrust_bound_N", "9.00905") == 9.00905
    assert P("hybrid_jumps", "3") == 3 and P("certified", "True") is True
    assert P("mode", "tracking") == "tracking" and P("torque_bound_Nm", "[]") == []
    assert P("real_time_factor", "1") == 1.0 and isinstance(P("real_time_factor", "1"), float)


def test_metrics_and_series_import_no_rosbags_or_rclpy():
    code = (
        "import sys; import quad_mrp_control.tools.analysis.metrics, quad_mrp_control.tools.analysis.series, "
        "quad_mrp_control.tools.analysis.figures, quad_mrp_control.diagnostics; "
        "bad = [m for m in ('rosbags', 'rclpy') if m in sys.modules]; assert not bad, bad"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr


# -- a bag against the core log ---------------------------------------------------------------------
KEYS = ("position_error_m", "attitude_error_mrp", "attitude_error_angle_deg", "yaw_error_deg")


def test_bag_metrics_equal_the_core_logs(hover, hover_bag):
    cfg, log = hover
    bag = M.compute_metrics(series_from_bag(hover_bag, config=cfg), 0.1)
    core = M.compute_metrics(series_from_core_log(log, cfg), 0.1)
    assert bag["convergence"]["time_s"] is not None
    assert bag["convergence"] == core["convergence"]
    for k in KEYS:
        for f in core[k]:
            assert close(bag[k][f], core[k][f]), (k, f, bag[k][f], core[k][f])
    assert bag["position_error_source"] == "ground truth − reference"
    for k in ("thrust_certified", "torque_certified", "thrust_actuator", "torque_actuator", "rotor_actuator"):
        assert close(bag["margins"][k]["margin"], core["margins"][k]["margin"], 1e-9), k
    assert bag["margins"]["within_certified_bounds"] is True
    assert bag["hybrid_jumps"] == core["hybrid_jumps"] == int(log["jumps"][-1])
    # against the log directly: the definitions, not just the same code twice
    pe = np.linalg.norm(log["p_err"], axis=1)
    after = log["t"] >= bag["convergence"]["time_s"] - 1e-9
    assert close(bag["position_error_m"]["rms"], np.sqrt(np.mean(pe[after] ** 2)))
    assert close(bag["yaw_error_deg"]["max"], np.degrees(np.max(np.abs(log["yaw_err"][after]))))
    assert np.all(pe[after] < 0.1) and pe[np.nonzero(~after)[0][-1]] >= 0.1
    # what only a bag has
    lat = bag["recorder_latency_ms"]
    assert (
        abs(lat["p50"] - (LATENCY_S * 1e3 + 0.2)) < 1e-3 and abs(lat["max"] - (LATENCY_S * 1e3 + 0.4)) < 1e-3
    )
    assert lat["n"] == len(log["t"]) and lat["unmatched_commands"] == 0
    cmd = bag["command_latency_ms"]
    assert cmd["source"] == "simulator" and (cmd["p50"], cmd["p99"], cmd["max"]) == SIM_LATENCY_MS
    od = bag["odometry"]
    assert od["messages"] == len(log["t"]) and abs(od["rate_hz"] - 100.0) < 1e-6
    assert od["gaps_over_2x_nominal"] == 0 and od["duplicate_stamps"] == 2
    assert bag["rejected"] == {"total": sum(REJECTED.values()), "by_field": REJECTED}
    assert bag["missing_topics"] == []
    assert bag["messages_per_topic"]["/odom"] == len(log["t"]) + 2
    assert bag["simulator"]["latency_ms_p50"] == 1.4


def test_cli_on_a_run_directory_writes_the_figures_and_metrics(paper, paper_run, tmp_path, capsys):
    cfg, log = paper
    out = tmp_path / "out"
    assert analyze.main([str(paper_run), "--out", str(out), "--after", "3"]) == 0
    text = capsys.readouterr().out
    for name in FIGURES:
        f = out / FIGURES[name][0]
        assert f.stat().st_size > 10_000, f
        assert png_size(f) == expected_size(name), f
    m = json.loads((out / "metrics.json").read_text())
    assert m["label"] == "paper_sim-20260101T000000" and m["run_dir"] == str(paper_run)
    assert m["levels_source"].startswith("config") and m["levels_source"].endswith("config.yaml")
    assert m["convergence"]["window_from"] == "--after" and m["convergence"]["window_start_s"] == 3.0
    assert m["convergence"]["time_s"] is None  # 1.5 s after the flip it is still off the path
    core = M.compute_metrics(series_from_core_log(log, cfg), 0.1, after=3.0)
    for k in KEYS:
        for f in core[k]:
            assert close(m[k][f], core[k][f]), (k, f)
    cert = certify(cfg)
    assert close(m["margins"]["thrust_certified"]["bound"], cert.thrust_max, 1e-12)
    flips = [x for x in m["modes"] if x["mode"] == "flip"]
    assert len(flips) == 1 and abs(flips[0]["t_s"] - 10.0) < 0.02
    assert m["figures"]["skipped"] == {} and len(m["figures"]["written"]) == 5
    md = (out / "metrics.md").read_text()
    assert "| metric | value |" in md and "convergence time" in md and "not converged" in md
    assert "not converged" in text and "wrote 5 figures" in text
    # default --out of a run directory
    assert analyze.main([str(paper_run)]) == 0
    assert (paper_run / "analysis" / "metrics.json").is_file()


def test_bag_without_ground_truth_and_debug_topics(hover, tmp_path, capsys):
    cfg, log = hover
    bag = write_bag(
        tmp_path / "rig",
        log,
        cfg,
        namespace="/uav1",
        drop_odom=(200, 201, 202),
        groups=("odom", "reference", "commands", "clock"),
    )
    out = tmp_path / "out"
    assert analyze.main([str(bag), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert m["namespace"] == "/uav1"
    for t in (
        "/uav1/ground_truth/odom",
        "/uav1/controller_node/sigma_p",
        "/uav1/controller_node/mrp_error",
        "/diagnostics",
    ):
        assert t in m["missing_topics"] and t in text
    assert "/uav1/odom" not in m["missing_topics"]
    assert m["position_error_source"] == "odometry − reference"
    assert m["attitude_error_mrp"] is None and m["rejected"] is None and m["hybrid_jumps"] is None
    assert m["odometry"]["gaps_over_2x_nominal"] == 1 and abs(m["odometry"]["max_interval_s"] - 0.04) < 1e-9
    assert m["levels_source"] == "none" and m["margins"]["thrust_certified"] is None
    assert set(m["figures"]["skipped"]) == {"fig6_saturations.png"}
    assert "skipped fig6_saturations.png" in text
    for name in ("fig5", "fig7", "fig8", "fig9"):
        assert png_size(out / FIGURES[name][0]) == expected_size(name)
    # odometry − reference equals the core's measured position error
    pe = np.linalg.norm(log["p_meas"] - log["pd"], axis=1)
    assert abs(m["position_error_m"]["max_whole_flight"] - pe.max()) < 1e-6
    # --config supplies the levels and limits such a bag lacks
    assert analyze.main([str(bag), "--out", str(out), "--config", str(CONFIG / "hover.yaml")]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["levels_source"] == f"config {CONFIG / 'hover.yaml'}"
    assert close(m["margins"]["thrust_certified"]["bound"], certify(cfg).thrust_max, 1e-12)


def _latency_lines(text: str) -> tuple[str, str]:
    """The printed "command latency" and "recorder's view" lines of analyze's summary."""
    cmd = [ln for ln in text.splitlines() if ln.strip().startswith("command latency p50 / p99 / max:")]
    rec = [ln for ln in text.splitlines() if ln.strip().startswith("recorder's view: ")]
    assert len(cmd) == 1 and len(rec) == 1, text
    return cmd[0], rec[0]


def test_bag_with_simulator_diagnostics_reports_the_simulators_latency_with_the_recorders_view_apart(
    hover, tmp_path, capsys
):
    # lockstep as it went wrong: the recorder queues (0.25 s between the receive times), the
    # simulator measured about 1 ms; the command latency is the simulator's
    cfg, log = hover
    bag = write_bag(
        tmp_path / "lockstep", log, cfg, latency_s=0.25, sim_latency_ms=(0.9, 1.1, 1.3), sim_mode="lockstep"
    )
    out = tmp_path / "out"
    assert analyze.main([str(bag), "--out", str(out), "--config", str(CONFIG / "hover.yaml")]) == 0
    cmd_line, rec_line = _latency_lines(capsys.readouterr().out)
    assert "command latency p50 / p99 / max: 0.90 / 1.10 / 1.30 ms, measured by the simulator" in cmd_line
    assert "odometry k published to command k received" in cmd_line and "250." not in cmd_line
    assert rec_line.strip().startswith(
        "recorder's view: command − odometry receive time, p50 / p99 / max: 250.20 / "
    )
    assert "receive times at the recorder" in rec_line and "not the loop latency" in rec_line
    assert f"({len(log['t'])} commands;" in rec_line
    m = json.loads((out / "metrics.json").read_text())
    lat, rec = m["command_latency_ms"], m["recorder_latency_ms"]
    assert lat["source"] == "simulator" and (lat["p50"], lat["p99"], lat["max"]) == (0.9, 1.1, 1.3)
    assert lat["n"] == m["simulator"]["answered"] and "simulator" in lat["measured"]
    assert abs(rec["p50"] - 250.2) < 1e-3 and abs(rec["max"] - 250.4) < 1e-3 and rec["n"] == len(log["t"])
    assert "recorder" in rec["measured"] and "source" not in rec
    md = (out / "metrics.md").read_text()
    assert "| command latency p50 / p99 / max | 0.90 / 1.10 / 1.30 ms, measured by the simulator" in md
    assert "| recorder's view: command − odometry receive time, p50 / p99 / max | 250.20 / " in md


def test_bag_without_simulator_diagnostics_reports_the_recorders_view_labelled_as_such(
    hover, tmp_path, capsys
):
    cfg, log = hover
    bag = write_bag(tmp_path / "rig", log, cfg, groups=("odom", "reference", "commands"))
    out = tmp_path / "out"
    assert analyze.main([str(bag), "--out", str(out)]) == 0
    cmd_line, rec_line = _latency_lines(capsys.readouterr().out)
    p50 = f"{LATENCY_S * 1e3 + 0.2:.2f}"
    assert f"command latency p50 / p99 / max: {p50} / " in cmd_line
    assert "recorder's view (no simulator latency in the bag): receive times at the recorder" in cmd_line
    assert "measured by the simulator" not in cmd_line
    assert f"p50 / p99 / max: {p50} / " in rec_line and "not the loop latency" in rec_line
    m = json.loads((out / "metrics.json").read_text())
    lat, rec = m["command_latency_ms"], m["recorder_latency_ms"]
    assert m["simulator"] is None and lat["source"] == "recorder"
    assert {k: v for k, v in lat.items() if k != "source"} == rec
    assert "recorder's view (no simulator latency in the bag)" in (out / "metrics.md").read_text()


def test_simulator_latency_only_when_it_answered():
    assert M.simulator_latency(
        {"latency_ms_p50": 2.0, "latency_ms_p99": 3.0, "latency_ms_max": 4.0, "answered": 7, "steps": 8}
    ) == {"p50": 2.0, "p99": 3.0, "max": 4.0, "n": 7, "steps": 8}
    # sim_node reports −1 before its first answered command; an older one had no latency keys
    assert (
        M.simulator_latency(
            {"latency_ms_p50": -1.0, "latency_ms_p99": -1.0, "latency_ms_max": -1.0, "answered": 0}
        )
        is None
    )
    assert M.simulator_latency({"steps": 3}) is None and M.simulator_latency(None) is None


def test_levels_from_diagnostics_without_a_config(hover, hover_bag):
    cfg, _ = hover
    s = series_from_bag(hover_bag)
    assert s.levels_source.startswith("diagnostics")
    cert = certify(cfg)
    assert close(s.levels["thrust_bound"], cert.thrust_max, 1e-5)
    assert close(s.levels["torque_bound"], cert.torque_max, 1e-5)
    assert s.levels["M_p"] is None


def test_bare_mcap_and_sqlite3_bags_read_alike(hover, hover_bag, tmp_path):
    cfg, log = hover
    ref = M.compute_metrics(series_from_bag(hover_bag, config=cfg), 0.1)
    bare = bare_file(hover_bag, tmp_path / "flight.mcap")
    sq = write_bag(tmp_path / "sq", log, cfg, storage="sqlite3", stamp0_ns=1_765_000_000_123_456_789)
    assert list(sq.glob("*.db3"))
    bare_db = bare_file(sq, tmp_path / "alone" / "flight.db3")
    for path in (bare, sq, bare_db):
        s = series_from_bag(path, config=cfg)
        assert s.channels["odom"].t[0] == 0.0 and abs(s.channels["odom"].t[-1] - 6.0) < 1e-9
        m = M.compute_metrics(s, 0.1)
        assert m["convergence"] == ref["convergence"], path
        for k in KEYS:
            for f in ref[k]:
                assert close(m[k][f], ref[k][f], 1e-8), (path, k, f)
        assert m["missing_topics"] == []
    assert series_from_bag(bare, config=cfg).label == "flight"


def test_compare_overlays_two_runs(hover, tmp_path):
    cfg, _ = hover
    runs = []
    for name, kp in (("hover-kp075", 0.75), ("hover-kp050", 0.5)):
        c = cfg.with_(controller={"k_p": kp})
        cfile = tmp_path / f"{name}.yaml"
        cfile.write_text((CONFIG / "hover.yaml").read_text().replace("k_p: 0.75", f"k_p: {kp}"))
        runs.append(write_run_dir(tmp_path / "runs" / name, simulate(c, 4.0), c, cfile))
    out = tmp_path / "cmp"
    assert analyze.main(["--compare", str(runs[0]), str(runs[1]), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["compare"] == ["hover-kp075", "hover-kp050"]
    a, b = m["runs"]["hover-kp075"], m["runs"]["hover-kp050"]
    assert a["position_error_m"]["max_whole_flight"] != b["position_error_m"]["max_whole_flight"]
    for name in FIGURES:
        assert png_size(out / FIGURES[name][0]) == expected_size(name)
    md = (out / "metrics.md").read_text()
    assert "`hover-kp075`" in md and "`hover-kp050`" in md


def test_bad_inputs_exit_2_with_a_message(hover, tmp_path, capsys):
    cfg, log = hover
    (tmp_path / "notes.txt").write_text("not a bag")
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 64)
    for p, words in (
        (tmp_path / "notes.txt", "not a bag"),
        (tmp_path / "empty", "not a bag"),
        (tmp_path / "missing", "no such file"),
        (tmp_path / "junk.mcap", "not a readable bag"),
    ):
        assert analyze.main([str(p), "--out", str(tmp_path / "o")]) == 2, p
        assert words in capsys.readouterr().err, p
    nodom = write_bag(tmp_path / "nodom", log, cfg, groups=("commands", "diagnostics"))
    assert analyze.main([str(nodom), "--out", str(tmp_path / "o")]) == 2
    assert "no odometry" in capsys.readouterr().err
    assert analyze.main(["--out", str(tmp_path / "o")]) == 2
    assert analyze.main([str(nodom), "--namespace", "/uav9", "--out", str(tmp_path / "o")]) == 2
    assert "no odometry" in capsys.readouterr().err
    assert (
        analyze.main([str(nodom), "--config", str(tmp_path / "notes.txt"), "--out", str(tmp_path / "o")]) == 2
    )
    assert "config" in capsys.readouterr().err
    # the module runs as a script with the same exit status
    r = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.analyze", str(tmp_path / "notes.txt")],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not a bag" in r.stderr


# -- one metrics path: the scenario CLI, the launcher and analyze ---------------------------------
def _monitor_rows(log):
    """The launcher monitor's rows of a core run, as its streams bring them: ground truth
    ``(t, p, q, v, ω)`` (twist in the body frame, as sim_node publishes it) and commands
    ``(t, wall, T, τ)``."""
    truth = [
        (t, *p, *rot_to_quat(R), *(R.T @ v), *w)
        for t, p, R, v, w in zip(log["t"], log["p"], log["R"], log["v"], log["w"])
    ]
    cmds = [(t, 1000.0 + t, T, *tau) for t, T, tau in zip(log["t"], log["thrust"], log["torque"])]
    return truth, cmds


def _same(a, b, tol, where):
    """Two blocks of figures agree: the same keys, equal values (numbers to ``tol``)."""
    if a is None or b is None:
        assert a is b, where
        return
    if isinstance(a, dict):
        assert set(a) == set(b), (where, sorted(a), sorted(b))
        for k in a:
            _same(a[k], b[k], tol, f"{where}.{k}")
    elif isinstance(a, (bool, str)) or isinstance(b, (bool, str)):
        assert a == b, (where, a, b)
    else:
        assert close(a, b, tol), (where, a, b)


def test_the_scenario_cli_the_launcher_and_analyze_give_the_same_figures_of_the_same_run(
    paper, paper_run, tmp_path
):
    cfg, log = paper
    scen = scenario.summarize_log(cfg, log)  # the scenario CLI's summary.json
    truth, cmds = _monitor_rows(log)
    mon = orchestrator.stream_summary(
        cfg, truth, cmds, controller_diagnostics={"hybrid_jumps": int(log["jumps"][-1])}
    )
    out = tmp_path / "a"
    assert analyze.main([str(paper_run), "--out", str(out)]) == 0
    ana = json.loads((out / "metrics.json").read_text())  # analyze's metrics.json
    # one key set: the tracking blocks, the margins, the hybrid jumps
    assert set(scen["tracking"]) == set(mon["tracking"]) == set(M.TRACKING_BLOCKS)
    for k in M.TRACKING_BLOCKS:
        _same(scen["tracking"][k], ana[k], 1e-6, f"scenario/analyze {k}")
        if mon["tracking"][k] is not None:  # the launcher has no ~/mrp_error, no R_d
            _same(mon["tracking"][k], scen["tracking"][k], 1e-12, f"launcher/scenario {k}")
            _same(mon["tracking"][k], ana[k], 1e-6, f"launcher/analyze {k}")
    assert {k for k in M.TRACKING_BLOCKS if mon["tracking"][k] is None} == {
        "attitude_error_mrp",
        "attitude_error_angle_deg",
        "attitude_recovery",
    }
    _same(scen["margins"], ana["margins"], 1e-9, "margins")
    rotor = {"rotor_actuator"}  # the launcher does not take the rotor thrusts
    _same(mon["margins"], {k: v for k, v in scen["margins"].items() if k not in rotor}, 1e-12, "margins")
    assert scen["hybrid_jumps"] == mon["hybrid_jumps"] == ana["hybrid_jumps"] == int(log["jumps"][-1])
    # and the figures are the log's own
    pe = np.linalg.norm(log["p_err"], axis=1)
    last = log["t"] >= log["t"][-1] - 5.0
    for s in (scen["tracking"], mon["tracking"], ana):
        assert close(s["position_error_m"]["mean_last_5s"], np.mean(pe[last]))
        assert close(s["position_error_m"]["max_last_5s"], np.max(pe[last]))
        assert close(s["position_error_m"]["rms_whole_flight"], np.sqrt(np.mean(pe**2)))
        assert close(s["yaw_error_deg"]["max_last_5s"], np.degrees(np.max(np.abs(log["yaw_err"][last]))))
    th = np.linalg.norm(log["theta_err"], axis=1)
    assert close(scen["tracking"]["attitude_error_mrp"]["mean_last_5s"], np.mean(th[last]))
    rec = scen["tracking"]["attitude_recovery"]
    ok = np.nonzero(log["att_err_angle"] < np.radians(10.0))[0]
    assert rec["time_s"] == log["t"][ok[0]] and close(
        rec["initial_error_deg"], np.degrees(log["att_err_angle"][0])
    )
    # the run directory's summary.json is the scenario CLI's
    assert json.loads((paper_run / "summary.json").read_text()) == json.loads(json.dumps(scen))


def test_the_scenario_summary_has_the_phases_between_the_flips(paper):
    cfg, log = paper
    s = scenario.summarize_log(cfg, log)
    assert list(s["phases"]) == ["start", "after_flip_1"]
    assert (s["phases"]["start"]["t0_s"], s["phases"]["start"]["t1_s"]) == (0.0, 10.0)
    assert s["phases"]["after_flip_1"]["t1_s"] == log["t"][-1]
    pe = np.linalg.norm(log["p_err"], axis=1)
    tracking = log["mode"] == 0
    for name, (a, b) in (("start", (0.0, 10.0)), ("after_flip_1", (10.0, np.inf))):
        m = (log["t"] >= a) & (log["t"] < b) & tracking
        ph = s["phases"][name]
        assert ph["position_error_m"]["samples"] == int(m.sum())
        assert close(ph["position_error_m"]["rms"], np.sqrt(np.mean(pe[m] ** 2)))
        assert close(ph["yaw_error_deg"]["max"], np.degrees(np.max(np.abs(log["yaw_err"][m]))))
    assert s["holds"] is True and s["margins"]["within_certified_bounds"] is True


def test_odometry_the_controller_never_saw_or_took_late_is_shown(hover, tmp_path):
    """The controller's counts of odometry lost (gaps in the stamps) and taken late reach
    metrics.json, its notes and the table of metrics.md."""
    cfg, log = hover
    bag = write_bag(
        tmp_path / "lossy",
        log,
        cfg,
        controller_extra={"odometry_lost": 37, "late_odometry": 2, "late_odometry_max_s": 1.9},
    )
    out = tmp_path / "out"
    assert analyze.main([str(bag), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["controller"]["odometry_lost"] == 37 and m["controller"]["late_odometry"] == 2
    assert any("never saw 37 odometry" in n for n in m["notes"])
    assert any("took 2 odometry messages later than its odom_timeout" in n for n in m["notes"])
    table = (out / "metrics.md").read_text()
    assert "| odometry the controller never saw / took late (diagnostics) | 37 / 2 |" in table
