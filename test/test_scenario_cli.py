"""python -m quad_mrp_control.scenario: writes a log and a summary a person can use."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import CONFIG_DIR

from quad_mrp_control.analyze import main as analyze_main
from quad_mrp_control.core.config import load_config
from quad_mrp_control.core.sim.closed_loop import simulate
from quad_mrp_control.scenario import summarize_log
from quad_mrp_control.tools.analysis.metrics import TRACKING_BLOCKS

ROOT = Path(__file__).resolve().parent.parent


def run(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.scenario", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_hover_scenario_writes_npz_log_and_summary(tmp_path):
    r = run("hover", "--duration", "3", "--out", str(tmp_path / "h"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    log = np.load(tmp_path / "h" / "log.npz")
    assert log["t"][-1] == 3.0 and log["p"].shape == (301, 3)
    for key in ("thrust", "torque", "rotors", "pd", "sigma_theta", "theta_err", "mrp_set"):
        assert key in log.files
    s = json.loads((tmp_path / "h" / "summary.json").read_text())
    assert s["holds"] and s["margins"]["within_certified_bounds"]
    assert set(s["phases"]["start"]) >= {"position_error_m", "attitude_error_mrp", "yaw_error_deg"}
    assert set(s["tracking"]) == set(TRACKING_BLOCKS)
    assert "mean |p~| last 5 s" in r.stdout
    assert f"mean |p~| last 5 s {s['tracking']['position_error_m']['mean_last_5s']:.4f} m" in r.stdout
    # the CLI's figures are analysis.metrics' of the same run (summarize_log, as the launcher's)
    cfg = load_config(ROOT / "config" / "hover.yaml")
    assert s == json.loads(json.dumps(summarize_log(cfg, simulate(cfg, 3.0))))


def test_csv_format_has_a_header_and_one_row_per_step(tmp_path):
    r = run("paper_experiment", "--duration", "1", "--format", "csv", "--out", str(tmp_path), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = (tmp_path / "log.csv").read_text().splitlines()
    assert lines[0].startswith("p_0,p_1,p_2") or "t" in lines[0].split(",")
    assert len(lines) == 1 + 101


def test_unknown_scenario_and_bad_duration_exit_2(tmp_path):
    r = run("no_such_scenario", cwd=tmp_path)
    assert r.returncode == 2 and "no_such_scenario" in r.stderr
    r = run("hover", "--duration", "-1", cwd=tmp_path)
    assert r.returncode == 2 and "--duration" in r.stderr


def test_the_baseline_scenario_is_one_option_away_and_analyze_draws_its_directory(tmp_path):
    """--controller se3: the geometric law in the same scenario; the directory holds the
    config it flew, so analyze reads it as it is."""
    out = tmp_path / "s"
    r = run("hover", "--duration", "3", "--controller", "se3", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert load_config(out / "config.yaml").controller.law == "se3"
    cfg = load_config(ROOT / "config" / "hover.yaml").with_(controller={"law": "se3"})
    log = np.load(out / "log.npz")
    np.testing.assert_array_equal(log["thrust"], simulate(cfg, 3.0)["thrust"])
    assert analyze_main([str(out), "--out", str(tmp_path / "a")]) == 0
    assert (tmp_path / "a" / "fig7_thrust_torque.png").is_file()


def test_a_vehicle_the_supervisor_gives_up_on_exits_1_with_one_line_and_writes_nothing(tmp_path, capsys):
    """Table 1's gains on the X500 (uncertified there) lose the vehicle from upside down: the
    Supervisor refuses its state past the plausibility limits; the CLI says so, no traceback."""
    import dataclasses

    from quad_mrp_control.core.config import params_file_text
    from quad_mrp_control.scenario import main

    table1 = load_config(CONFIG_DIR / "paper_experiment.yaml").controller
    x500 = load_config(CONFIG_DIR / "vehicles" / "x500.yaml")
    cfg = x500.with_(
        controller={f.name: getattr(table1, f.name) for f in dataclasses.fields(table1)},
        simulation={"initial_rpy_deg": [-179.0, 0.0, 0.0]},
    )
    path = tmp_path / "x500_table1.yaml"
    path.write_text(params_file_text(cfg, "Table 1 on the X500"))
    out = tmp_path / "run"
    assert main(["--config", str(path), "--duration", "5", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "the vehicle was lost" in err and "max_speed" in err and err.count("\n") == 1, err
    assert not out.exists()
