"""python -m quad_mrp_control.montecarlo: a campaign on the batch engine from one command;
its runs are functions of their seeds (any chunking gives the same rows), and bad input
exits 2 with one line and writes nothing."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG_DIR
from proc_helpers import clean_env

from quad_mrp_control.montecarlo import COLUMNS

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
])  # fmt: skip
def test_bad_arguments_exit_2_naming_them_and_write_nothing(tmp_path, args, says):
    out = tmp_path / "out"
    r = _run("paper_sim", *args, "--out", out)
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert not out.exists()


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
