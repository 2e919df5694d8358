"""python -m quad_mrp_control.tune stopped part way: SIGINT (even when the search was started
with it ignored, as `tune ... &` in a script starts it) and SIGTERM write the best
certified candidate so far and a report marked partial, and `--resume REPORT` continues
the search: a resumed search is the uninterrupted one, bit for bit."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from proc_helpers import LineReader, clean_env, kill_all
from tune_fixtures import ROOMY

from quad_mrp_control.core.config import load_config, params_file_text
from quad_mrp_control.core.law.certifier import certify
from quad_mrp_control.tune import main

pytestmark = pytest.mark.batch  # the batch engine: plain values, no ROS

ROOT = Path(__file__).resolve().parent.parent
SEARCH = ("--popsize", "4", "--duration", "2", "--seed", "5")


def _vehicle(tmp_path) -> Path:
    path = tmp_path / "vehicle.yaml"
    path.write_text(params_file_text(ROOMY))
    return path


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a background job of a script inherits it


@pytest.mark.timeout(300)
@pytest.mark.parametrize(
    "sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
def test_a_stop_signal_writes_the_best_certified_so_far_and_a_partial_report_that_resumes(
    tmp_path, sig, code
):
    vehicle, out = _vehicle(tmp_path), tmp_path / "tuned.yaml"
    p = subprocess.Popen(
        [sys.executable, "-m", "quad_mrp_control.tune", str(vehicle), "--out", str(out), "--generations", "50",
         *SEARCH],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=clean_env(PYTHONPATH=str(ROOT)),
        preexec_fn=_ignore_sigint,
    )  # fmt: skip
    try:
        err = LineReader(p.stderr)
        assert err.wait_for("generation 1 done", timeout=200), err.text
        p.send_signal(sig)
        p.wait(timeout=60)
        text = err.rest()
    finally:
        kill_all([p.pid])
    assert p.returncode == code, text
    report = json.loads(out.with_suffix(".report.json").read_text())
    g = report["generations"]
    assert report["partial"] is True and report["ended"] == sig.name and 1 <= g < 50
    assert report["candidates"] == len(report["records"]) == 4 * g  # whole generations only
    assert report["chosen"]["certified"] and report["chosen"]["final"] is None  # not flown again
    tuned = load_config(out)
    assert certify(tuned).certified
    head = out.read_text().splitlines()
    assert head[0].startswith("# tuned by quad_mrp_control.tune")
    assert head[1].startswith(f"# PARTIAL: interrupted by {sig.name} after {g} of 50 generations")
    assert "at the search's physics rate" in head[2]
    said = [ln for ln in text.splitlines() if ln.startswith(f"tune: interrupted by {sig.name}")]
    assert len(said) == 1 and "continue with: tune --resume" in said[0] and "Traceback" not in text, text
    assert out.with_suffix(".report.png").is_file()
    # and it resumes: one generation more, the ones it had kept as they were
    partial = report["records"]
    assert main(["--resume", str(out.with_suffix(".report.json")), "--out", str(out), "--generations",
                 str(g + 1)]) == 0  # fmt: skip
    again = json.loads(out.with_suffix(".report.json").read_text())
    assert again["partial"] is False and again["generations"] == g + 1 and again["replayed_generations"] == g
    assert again["records"][: 4 * g] == partial and again["chosen"]["final"] is not None
    assert not out.read_text().splitlines()[1].startswith("# PARTIAL")


@pytest.mark.timeout(400)
def test_a_resumed_search_is_the_uninterrupted_search_bit_for_bit(tmp_path):
    """Two generations at once, and one then one more from the first one's report: the same
    candidates, scores and chosen file."""
    vehicle = _vehicle(tmp_path)
    whole, split = tmp_path / "whole" / "tuned.yaml", tmp_path / "split" / "tuned.yaml"
    assert main([str(vehicle), "--out", str(whole), "--generations", "2", *SEARCH]) == 0
    assert main([str(vehicle), "--out", str(split), "--generations", "1", *SEARCH]) == 0
    first = json.loads(split.with_suffix(".report.json").read_text())
    assert first["generations"] == 1 and not first["partial"]
    # seed, popsize and duration come from the report; its config too
    assert (
        main(["--resume", str(split.with_suffix(".report.json")), "--out", str(split), "--generations", "2"])
        == 0
    )
    a = json.loads(whole.with_suffix(".report.json").read_text())
    b = json.loads(split.with_suffix(".report.json").read_text())
    assert b["replayed_generations"] == 1 and b["resumed_from"] and b["generations"] == a["generations"] == 2
    assert [(r["u"], r["score"]) for r in b["records"]] == [(r["u"], r["score"]) for r in a["records"]]
    assert b["records"] == a["records"] and b["chosen"] == a["chosen"]
    assert whole.read_text().split("\n", 1)[1] == split.read_text().split("\n", 1)[1]
    assert yaml.safe_load(whole.read_text()) == yaml.safe_load(split.read_text())
