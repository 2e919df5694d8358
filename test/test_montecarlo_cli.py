"""python -m quad_mrp_control.montecarlo: a campaign on the batch engine from one command;
its runs are functions of their seeds (any chunking gives the same rows), and bad input
exits 2 with one line and writes nothing."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG_DIR
from proc_helpers import clean_env

from quad_mrp_control.analyze import main as analyze_main
from quad_mrp_control.montecarlo import COLUMNS
from quad_mrp_control.montecarlo import main as mc_main

pytestmark = pytest.mark.batch  # the batch engine: plain values, no ROS

ROOT = Path(__file__).resolve().parent.parent


def _run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "quad_mrp_control.montecarlo", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=clean_env(PYTHONPATH=str(ROOT)))  # fmt: skip


def test_a_campaign_writes_a_row_a_run_and_its_summary_the_same_whatever_the_chunks(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    r = _run("paper_sim", "--runs", 14, "--duration", 3, "--seed", 5, "--out", a, "--chunk", 14)
    assert r.returncode == 0, r.stderr
    assert (
        _run("paper_sim", "--runs", 14, "--duration", 3, "--seed", 5, "--out", b, "--chunk", 4).returncode
        == 0
    )
    assert (a / "runs.csv").read_text() == (b / "runs.csv").read_text()
    rows = list(csv.DictReader((a / "runs.csv").open()))
    assert len(rows) == 14 and tuple(rows[0]) == COLUMNS
    assert [int(x["seed"]) for x in rows] == list(range(5, 19))
    assert [int(x["hard_case"]) for x in rows[:10]] == list(range(10)) and rows[10]["hard_case"] == "-1"
    s = json.loads((a / "summary.json").read_text())
    assert s["runs"] == 14 and not s["partial"] and s["non_finite"] == 0 and s["bound_violations"] == 0
    assert s["converged"] == sum(x["converged"] == "True" for x in rows)
    assert len(s["worst_runs"]) == 10 and "machine" in s and s["controller"] == "mrp"
    assert "runs converged" in r.stdout


@pytest.mark.parametrize("args, says", [
    (("--runs", 0), "--runs 0: must be in 1.."),
    (("--runs", 10**9), "--runs 1000000000: must be in 1.."),
    (("--runs", 5, "--duration", -1), "--duration -1.0: must be"),
    (("--runs", 5, "--duration", 1, "--converged-window", 2), "longer than --duration"),
    (("--runs", 5, "--workers", -1), "--workers -1: must be >= 0"),
    (("--runs", 5, "--workers", 2, "--scheduler", "tcp://127.0.0.1:1"), "give one"),
    (("--runs", 5, "--scheduler", "127.0.0.1:8786"), "expected tcp://HOST:PORT"),
    (("--runs", 5, "--physics-rate", 0), "--physics-rate 0.0: must be"),
    (("--replay", -3), "--replay -3: a seed is >= 0"),
    (("--runs", 5, "--connect-timeout", 0), "--connect-timeout 0.0: must be"),
    (("--runs", 5, "--no-workers-timeout", -1), "--no-workers-timeout -1.0: must be"),
])  # fmt: skip
def test_bad_arguments_exit_2_naming_them_and_write_nothing(tmp_path, args, says):
    out = tmp_path / "out"
    r = _run("paper_sim", *args, "--out", out)
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert not out.exists()


def test_an_unreachable_scheduler_exits_2_with_one_line_naming_it_and_why(tmp_path):
    """Port 1 of the loopback refuses connections: one line, the address and the reason,
    no traceback, nothing written. (Dask's own error may carry only its timeout, when its
    wait ended in a back-off sleep between two refused attempts: the reason is probed.)"""
    out = tmp_path / "out"
    r = _run("paper_sim", "--runs", 2, "--duration", 2.5, "--out", out, "--scheduler", "tcp://127.0.0.1:1",
             "--connect-timeout", 1)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith(
        "montecarlo: --scheduler tcp://127.0.0.1:1: cannot connect (Connection refused"
    )
    assert not out.exists()


def _garbage(tmp_path):
    p = tmp_path / "garbage.bin"
    p.write_bytes(bytes(range(256)) * 4)
    return p


@pytest.mark.parametrize("config, says", [
    (_garbage, "config key '<file>' = '{path}': is not UTF-8 text"),
    (lambda d: d, "'CONFIG' = '{path}': is a directory, not a parameter file"),
    (lambda d: d / "nothing.yaml", "'CONFIG' = '{path}': no such file, and not a scenario name (known: "),
    (lambda d: "paper_simm", "'CONFIG' = 'paper_simm': no such file, and not a scenario name (known: "),
], ids=["binary-file", "directory", "missing-yaml", "unknown-name"])  # fmt: skip
def test_a_config_that_is_not_a_parameter_file_is_refused_by_name_and_why(tmp_path, config, says):
    path = config(tmp_path)
    r = _run(path, "--runs", 2, "--duration", 2.5, "--out", tmp_path / "out")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert says.format(path=path) in r.stderr, r.stderr
    assert "paper_sim" in r.stderr or "known" not in says  # the known names are listed
    assert not (tmp_path / "out").exists()


def test_an_existing_file_is_read_as_the_config_whatever_its_name(tmp_path):
    conf = tmp_path / "my_vehicle.conf"  # not .yaml: still a path that exists
    conf.write_text((CONFIG_DIR / "paper_sim.yaml").read_text())
    r = _run(conf, "--runs", 2, "--duration", 2.5, "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["config"] == str(conf)


def test_an_out_holding_a_campaign_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "out"
    campaign = ("paper_sim", "--runs", 2, "--duration", 2.5, "--out", out)
    assert _run(*campaign, "--seed", 1).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "mc_final_error_cdf.png").write_bytes(b"an old figure")
    r = _run(*campaign, "--seed", 7)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"--out {out}: holds a campaign or a comparison already (runs.csv, summary.json)" in r.stderr
    assert all((out / name).read_bytes() == data for name, data in before.items())  # untouched
    r = _run(*campaign, "--seed", 7, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert [int(x["seed"]) for x in csv.DictReader((out / "runs.csv").open())] == [7, 8]
    assert not (out / "mc_final_error_cdf.png").exists()  # no figure of the old campaign stays
    r = _run("--compare", out, out, "--out", out)  # a comparison would draw over its figures
    assert r.returncode == 2 and "holds a campaign or a comparison already" in r.stderr, r.stderr


@pytest.mark.timeout(240)
def test_local_workers_beyond_the_usable_cpus_are_capped_with_one_warning(tmp_path):
    """The child may run on one CPU only (its affinity): --workers 3 starts one worker."""
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.montecarlo", "paper_sim", "--runs", "2", "--duration", "2.5",
         "--out", str(out), "--workers", "3"],
        capture_output=True, text=True, timeout=200, cwd=ROOT, env=clean_env(PYTHONPATH=str(ROOT)),
        preexec_fn=lambda: os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if "usable CPU" in ln]
    assert said == ["montecarlo: --workers 3: this machine has 1 usable CPU; starting 1 worker (one a CPU)"]
    options = json.loads((out / "summary.json").read_text())["options"]
    assert options["workers"] == 1 and options["workers_asked"] == 3


def test_an_unwritable_out_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = _run("paper_sim", "--runs", 2, "--duration", 2.5, "--out", blocker / "sub")
    assert r.returncode == 2 and "cannot be written" in r.stderr, r.stderr


def test_a_config_that_does_not_certify_is_refused_by_name_unless_allowed(tmp_path):
    doc = yaml.safe_load((CONFIG_DIR / "paper_experiment.yaml").read_text())
    doc["/**"]["ros__parameters"]["vehicle"]["yaw_coefficients"] = [0.024] * 4  # a real rotor's ci
    cfg = tmp_path / "real_ci.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    r = _run(cfg, "--runs", 2, "--duration", 2.5, "--out", tmp_path / "x")
    assert r.returncode == 2 and "does not certify" in r.stderr and "rotor_yaw" in r.stderr, r.stderr
    assert not (tmp_path / "x" / "runs.csv").exists()
    r = _run(cfg, "--runs", 2, "--duration", 2.5, "--out", tmp_path / "y", "--allow-uncertified")
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("controller", ["mrp", "se3"])
def test_a_replayed_run_is_the_campaign_row_again_and_analyze_draws_it(tmp_path, controller):
    """--replay SEED flies the run through the scalar core (the Supervisor, unguarded):
    the same row as the batch engine's (hard case 2 and an ordinary seed, noise on), and a
    log directory that analyze reads."""
    out = tmp_path / "c"
    r = _run(
        "paper_sim", "--runs", 12, "--duration", 4, "--seed", 0, "--out", out, "--controller", controller
    )
    assert r.returncode == 0, r.stderr
    rows = {int(x["seed"]): x for x in csv.DictReader((out / "runs.csv").open())}
    for seed in (2, 11):
        r = _run("paper_sim", "--replay", seed, "--duration", 4, "--seed", 0, "--out", out, "--controller",
                 controller)  # fmt: skip
        assert r.returncode == 0, r.stderr
        d = out / f"replay-{seed}"
        one = json.loads((d / "run.json").read_text())
        batch = rows[seed]
        assert int(batch["hard_case"]) == one["hard_case"] == (2 if seed == 2 else -1)
        assert str(one["converged"]) == batch["converged"]
        for k in ("final_position_error", "final_mrp_error", "peak_thrust", "peak_torque_x", "peak_torque_z",
                  "unwinding", "initial_angle"):  # fmt: skip
            assert one[k] == pytest.approx(float(batch[k]), rel=1e-9, abs=1e-12), k
        for k in ("rotor_saturated_steps", "hybrid_jumps"):
            assert one[k] == int(batch[k]), k
    assert analyze_main([str(out / "replay-11"), "--out", str(tmp_path / "an")]) == 0
    m = json.loads((tmp_path / "an" / "metrics.json").read_text())
    assert m["margins"]["thrust_max_N"] == pytest.approx(float(rows[11]["peak_thrust"]), rel=1e-12)
    assert (tmp_path / "an" / "fig9_errors.png").is_file()


def test_the_baseline_campaign_reports_its_peaks_against_the_mrp_laws_bounds(tmp_path):
    out = tmp_path / "se3"
    r = _run("paper_sim", "--runs", 6, "--duration", 3, "--out", out, "--controller", "se3")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert s["controller"] == "se3" and s["bounds"]["thrust_certified"] > 0
    past = sum(float(x["peak_thrust"]) >= s["bounds"]["thrust_certified"] for x in rows)  # T ≥ its bound (40)
    assert s["runs_past"]["thrust_certified"] == past
    assert s["peaks"]["thrust_N"]["max"] == pytest.approx(max(float(x["peak_thrust"]) for x in rows))
    assert all(x["hybrid_jumps"] == "0" for x in rows)
    mrp = tmp_path / "mrp"
    assert (
        _run("paper_sim", "--runs", 6, "--duration", 3, "--out", mrp, "--controller", "mrp").returncode == 0
    )
    r = _run("--compare", mrp, out, "--out", tmp_path / "cmp")
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| | paper_sim mrp | paper_sim se3 |" in md and "Same seeds: yes" in md
    assert f"| runs past the certified bounds (T or any τ) | 0 | {s['bound_violations']} |" in md
    assert sorted(p.name for p in (tmp_path / "cmp").glob("mc_*.png")) == [
        "mc_angle_vs_convergence.png", "mc_convergence_time.png", "mc_final_error_cdf.png",
        "mc_peaks_vs_bounds.png",
    ]  # fmt: skip
    r = _run("--compare", tmp_path / "nothing", "--out", tmp_path / "cmp2")
    assert r.returncode == 2 and "not a finished campaign" in r.stderr


@pytest.mark.timeout(240)
def test_a_dask_cluster_local_or_running_gives_the_in_process_rows_bit_for_bit(tmp_path, monkeypatch):
    """--workers 2: a dask.distributed LocalCluster (two processes) runs the chunks; and
    --scheduler tcp://: a running cluster's. The workers import the package from
    PYTHONPATH, which the test sets itself."""
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    a, b = tmp_path / "a", tmp_path / "b"
    common = ("paper_sim", "--runs", 9, "--duration", 2.5, "--seed", 3, "--chunk", 2)
    assert mc_main([*map(str, common), "--out", str(a)]) == 0
    assert mc_main([*map(str, common), "--out", str(b), "--workers", "2"]) == 0
    assert (a / "runs.csv").read_bytes() == (b / "runs.csv").read_bytes()
    assert json.loads((b / "summary.json").read_text())["options"]["workers"] == 2
    # --scheduler: a cluster that was running before the campaign, left running after it
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        c = tmp_path / "c"
        assert mc_main([*map(str, common), "--out", str(c), "--scheduler", cluster.scheduler_address]) == 0
        assert (a / "runs.csv").read_bytes() == (c / "runs.csv").read_bytes()
        with Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
