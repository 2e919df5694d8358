"""``python -m quad_mrp_control.certify CONFIG [--json]``: a table for a
person, JSON for a program; exit 0 certified, 1 not certified, 2 bad config."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "config"
EXPERIMENT = CONFIG_DIR / "paper_experiment.yaml"


def run_cli(*args, cwd=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.certify", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=60,
    )


def _variant(tmp_path, section, key, value, name="variant.yaml"):
    doc = yaml.safe_load(EXPERIMENT.read_text())
    doc["/**"]["ros__parameters"][section][key] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture(scope="module")
def experiment_json():
    proc = run_cli(EXPERIMENT, "--json")
    assert proc.returncode == 3, proc.stderr  # the paper's reading holds, the sound one refuses
    return json.loads(proc.stdout)


def test_table_for_the_papers_reading_exits_3_and_prints_the_sound_reading_beside(tmp_path):
    proc = run_cli(EXPERIMENT, cwd=tmp_path)  # PYTHONPATH, not the cwd, finds the package
    assert proc.returncode == 3, proc.stderr
    out = proc.stdout
    for name in (
        "10a",
        "22a",
        "22b",
        "22c",
        "22d_vertical",
        "22d_thrust",
        "40_thrust",
        "51a",
        "51b",
        "51c",
        "eps_capacity",
    ):
        assert name in out
    assert "NOT CERTIFIED" not in out
    assert "PAPER'S READING HOLDS: paper's reading: holds; sound reading: refused by 51a" in out
    assert "the sound reading (lambda_ddot complete, iota sound, the allocation) refuses:" in out
    assert "reading: paper" in out
    assert "9.0088" in out  # thrust bound (40)
    assert "0.4922" in out and "0.5685" in out and "0.7314" in out  # torque bounds (60)
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)  # a table, not JSON


def test_json_has_the_documented_keys_and_types(experiment_json):
    d = experiment_json
    assert isinstance(d["thrust_max"], float) and round(d["thrust_max"], 2) == 9.01
    assert isinstance(d["torque_max"], list) and len(d["torque_max"]) == 3
    assert [round(x, 2) for x in d["torque_max"]] == [0.49, 0.57, 0.73]
    assert d["certified"] is False and d["holds"] is True and d["reading"] == "paper"
    assert isinstance(d["conditions"], list) and d["conditions"]
    for c in d["conditions"]:
        assert {"name", "lhs", "rhs", "holds"} <= set(c)
        assert isinstance(c["name"], str) and isinstance(c["holds"], bool)
        assert isinstance(c["lhs"], (int, float)) and isinstance(c["rhs"], (int, float))
    assert all(c["holds"] for c in d["conditions"])


def test_json_matches_the_library_certificate(experiment_json):
    from quad_mrp_control.core.config import load_config
    from quad_mrp_control.core.law.certifier import certify

    cert = certify(load_config(EXPERIMENT))
    d = experiment_json
    assert d["thrust_max"] == pytest.approx(cert.thrust_max, rel=1e-12)
    assert d["torque_max"] == pytest.approx(list(cert.torque_max), rel=1e-12)
    assert [c["name"] for c in d["conditions"]] == [c.name for c in cert.conditions]
    for c, ref in zip(d["conditions"], cert.conditions):
        assert c["lhs"] == pytest.approx(ref.lhs, rel=1e-12) and c["holds"] == ref.holds


@pytest.mark.parametrize("name", ["paper_sim.yaml", "hover.yaml"])
def test_other_paper_configs_hold_under_the_papers_reading_and_exit_3(name):
    proc = run_cli(CONFIG_DIR / name, "--json")
    assert proc.returncode == 3, proc.stderr
    d = json.loads(proc.stdout)
    assert d["certified"] is False and d["holds"] is True and d["reading"] == "paper"
    assert "allocation_upper" in [c["name"] for c in d["sound_failing"]]


@pytest.mark.parametrize("name", ["crazyflie_2_1.yaml", "x500.yaml", "ar_drone_2.yaml"])
def test_vehicle_files_are_certified_under_the_sound_reading(name):
    proc = run_cli(CONFIG_DIR / "vehicles" / name)
    assert proc.returncode == 0, proc.stdout
    assert proc.stdout.rstrip().endswith("CERTIFIED") and "reading: sound" in proc.stdout


def test_uncertified_config_exits_1_and_names_the_failing_condition(tmp_path):
    path = _variant(tmp_path, "vehicle", "torque_max", [0.48, 0.65, 0.80])
    proc = run_cli(path)
    assert proc.returncode == 1, proc.stderr
    assert "NOT CERTIFIED" in proc.stdout and "51a" in proc.stdout
    proc = run_cli(path, "--json")
    assert proc.returncode == 1
    d = json.loads(proc.stdout)
    assert d["certified"] is False
    failing = [c["name"] for c in d["conditions"] if not c["holds"]]
    assert failing == ["51a"]


def test_complete_lambda_ddot_option(tmp_path):
    """The complete reading (bounds that hold: Λü's omitted term, ‖ωd‖ and ‖ω̇d‖ derived)
    refuses Table 1 on the experiment's actuators, naming (51a)–(51c)."""
    proc = run_cli(EXPERIMENT, "--json", "--lambda-ddot", "complete")
    assert proc.returncode == 1, proc.stderr
    d = json.loads(proc.stdout)
    assert [round(x, 2) for x in d["torque_max"]] == [0.70, 0.84, 1.18]
    assert d["lambda_ddot"] == "complete"
    assert {c["name"] for c in d["conditions"] if not c["holds"]} == {"51a", "51b", "51c"}


def test_missing_file_exits_2(tmp_path):
    missing = tmp_path / "nope.yaml"
    proc = run_cli(missing)
    assert proc.returncode == 2
    assert str(missing) in proc.stderr
    assert proc.stdout == ""


def test_broken_yaml_exits_2(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("/**:\n  ros__parameters:\n    controller: {k_p: [1, 2\n")
    proc = run_cli(path, "--json")
    assert proc.returncode == 2
    assert "YAML" in proc.stderr and proc.stdout == ""


@pytest.mark.parametrize(
    "section, key, value",
    [
        ("controller", "k_v", -6.0),
        ("controller", "M_v", 1.0),
        ("controller", "saturation", "sigmoid"),
        ("vehicle", "inertia", [2.24e-3, 2.9e-3]),
    ],
)
def test_invalid_value_exits_2_and_names_the_key(tmp_path, section, key, value):
    proc = run_cli(_variant(tmp_path, section, key, value), "--json")
    assert proc.returncode == 2
    assert f"{section}.{key}" in proc.stderr
    assert proc.stdout == ""


def test_binary_file_exits_2_not_1(tmp_path):
    """A non-UTF-8 file is a bad config (2); an uncaught exception would exit
    1, which a caller reads as "not certified"."""
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00\x01binary")
    proc = run_cli(path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr


def test_missing_argument_is_a_usage_error():
    proc = run_cli()
    assert proc.returncode == 2
    assert "usage" in proc.stderr.lower()


@pytest.mark.parametrize("key", ["k_v", "M_p", "M_zeta"])
def test_an_extreme_level_answers_not_certified_not_a_traceback(tmp_path, key):
    """A level of 1e-300 divides to ~1e300; its square overflowed the certifier
    (OverflowError, exit 1 with a traceback): the answer is NOT CERTIFIED (exit 1)."""
    proc = run_cli(_variant(tmp_path, "controller", key, 1.0e-300))
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "NOT CERTIFIED" in proc.stdout


@pytest.mark.parametrize("text", ["1.0e300", "1e300"])
def test_a_huge_gain_is_a_bad_config_naming_key_value_and_file(tmp_path, text):
    """rcl reads both as doubles; so does the loader (YAML 1.1 made them strings:
    "must be a number"); the magnitude bound refuses them."""
    path = tmp_path / "huge.yaml"
    path.write_text(EXPERIMENT.read_text().replace("      k_p: 0.75", f"      k_p: {text}"))
    proc = run_cli(path)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "'controller.k_p' = 1e+300" in proc.stderr and str(path) in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
