"""python -m quad_mrp_control.montecarlo stopped part way: SIGINT (even when the campaign
was started with it ignored, as `montecarlo ... &` in a script starts it), SIGTERM and a
lost Dask cluster each keep the chunks that finished: runs.csv has their rows,
summary.json is marked partial and says how the campaign ended, one line says so, and
the exit status names the cause (130, 143, 3)."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from proc_helpers import LineReader, clean_env, kill_all

pytestmark = pytest.mark.batch  # the batch engine: plain values, no ROS

ROOT = Path(__file__).resolve().parent.parent
# 20 chunks of 2 runs of 2.5 s: a chunk takes about a second here, so after the first one
# there is a campaign of some twenty seconds left to stop
CAMPAIGN = ("paper_sim", "--runs", "40", "--chunk", "2", "--duration", "2.5", "--seed", "3")
FIRST_CHUNK = "chunk 1 of 20 done"


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a background job of a script inherits it


def _start(out: Path, *extra: str, ignore_sigint: bool = False) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "quad_mrp_control.montecarlo", *CAMPAIGN, "--out", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env=clean_env(PYTHONPATH=str(ROOT)), preexec_fn=_ignore_sigint if ignore_sigint else None,
    )  # fmt: skip


def _partial(out: Path) -> tuple[list[dict], dict]:
    rows = list(csv.DictReader((out / "runs.csv").open()))
    return rows, json.loads((out / "summary.json").read_text())


def _assert_whole_chunks_of_the_campaign(rows: list[dict], summary: dict) -> None:
    """The rows are those of whole chunks that finished, the summary counts them."""
    n = len(rows)
    assert 2 <= n < 40 and n % 2 == 0, n
    assert summary["partial"] is True and summary["runs"] == n and summary["runs_asked"] == 40
    assert summary["chunks_done"] == n // 2 and summary["chunks"] == 20
    seeds = sorted(int(r["seed"]) for r in rows)
    assert seeds[0] == 3 and len(set(seeds)) == n  # chunk 1 (seeds 3, 4) is among them


@pytest.mark.timeout(180)
@pytest.mark.parametrize(
    "sig, code, extra",
    [(signal.SIGINT, 130, ()), (signal.SIGTERM, 143, ()), (signal.SIGINT, 130, ("--workers", "1"))],
    ids=["SIGINT", "SIGTERM", "SIGINT-local-cluster"],
)
def test_a_stop_signal_after_the_first_chunk_writes_its_rows_and_a_partial_summary(
    tmp_path, sig, code, extra
):
    """The child is started with SIGINT ignored (what `montecarlo ... &` in a script
    inherits): SIGINT must stop it all the same, in process and on a local cluster (where
    the signal is acted on between two waits for the cluster)."""
    out = tmp_path / "mc"
    p = _start(out, *extra, ignore_sigint=True)
    try:
        err = LineReader(p.stderr)
        assert err.wait_for(FIRST_CHUNK, timeout=120), err.text
        p.send_signal(sig)
        p.wait(timeout=60)
        text = err.rest()
    finally:
        kill_all([p.pid])
    assert p.returncode == code, text
    rows, summary = _partial(out)
    _assert_whole_chunks_of_the_campaign(rows, summary)
    assert summary["ended"] == sig.name and summary["ended_why"] is None
    said = [ln for ln in text.splitlines() if f"interrupted by {sig.name}" in ln]
    assert len(said) == 1 and f"{len(rows)} of 40 runs finished and written (partial), exit {code}" in said[0]
    assert "Traceback" not in text


@pytest.mark.timeout(180)
def test_a_campaign_under_timeout_signalled_with_it_writes_its_rows(tmp_path):
    """`timeout 600 montecarlo ...` ended as `pkill -f` ends it: the signal reaches both,
    and timeout sends it on to its child, so the campaign gets two SIGTERMs together. The
    second came out of the first one's except clause: "interrupted before the campaign
    ran; nothing written", with chunks done. The first stops it; the rest is written."""
    import os
    import shutil

    out = tmp_path / "mc"
    cmd = [shutil.which("timeout") or "timeout", "600", sys.executable, "-m", "quad_mrp_control.montecarlo"]
    p = subprocess.Popen(
        [*cmd, *CAMPAIGN, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=ROOT, env=clean_env(PYTHONPATH=str(ROOT)), start_new_session=True,
    )  # fmt: skip
    try:
        err = LineReader(p.stderr)
        assert err.wait_for(FIRST_CHUNK, timeout=120), err.text
        os.killpg(p.pid, signal.SIGTERM)  # timeout and its child, at once
        p.wait(timeout=60)
        text = err.rest()
    finally:
        kill_all([p.pid])
    assert "nothing written" not in text, text
    rows, summary = _partial(out)
    _assert_whole_chunks_of_the_campaign(rows, summary)
    assert summary["ended"] == "SIGTERM"


def test_the_first_stop_signal_leaves_the_next_ones_ignored_until_the_rows_are_written():
    from quad_mrp_control import montecarlo

    previous = montecarlo._set_stop_signals(montecarlo._raise_interrupted)
    try:
        with pytest.raises(montecarlo.Interrupted):
            montecarlo._raise_interrupted(signal.SIGTERM, None)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        montecarlo._restore_signals(previous)


def _wait_file(path: Path, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not path.is_file() or not path.read_text().strip():
        if time.monotonic() > end:
            return False
        time.sleep(0.1)
    time.sleep(0.2)  # written in one piece by now
    return True


@pytest.mark.timeout(240)
@pytest.mark.parametrize("lost", ["worker", "scheduler"])
def test_a_lost_cluster_writes_the_finished_chunks_and_says_what_was_lost(tmp_path, lost):
    """A running cluster (a scheduler and one worker without a nanny, as separate
    processes) loses its only worker, or its scheduler, after the first chunk: the
    campaign writes that chunk, a partial summary and one line, and exits 3. Without a
    worker for --no-workers-timeout s (the scheduler still up) the cluster counts as lost."""
    env = clean_env(PYTHONPATH=str(ROOT))
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []
    try:
        sched = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--scheduler-file", str(sched_file),
             "--host", "127.0.0.1", "--port", "0", "--no-dashboard"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        procs.append(sched)
        assert _wait_file(sched_file, 60), "the scheduler did not start"
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
             "--nthreads", "1", "--no-nanny", "--no-dashboard"],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        procs.append(worker)
        out = tmp_path / "mc"
        p = _start(out, "--scheduler", address, "--no-workers-timeout", "3")
        procs.append(p)
        err = LineReader(p.stderr)
        assert err.wait_for(FIRST_CHUNK, timeout=150), err.text
        (worker if lost == "worker" else sched).kill()
        p.wait(timeout=60)
        text = err.rest()
    finally:
        kill_all([q.pid for q in procs])
    assert p.returncode == 3, text
    rows, summary = _partial(out)
    _assert_whole_chunks_of_the_campaign(rows, summary)
    assert summary["ended"] == "cluster_lost"
    why = {
        "worker": f"no worker on the scheduler {address} for 3 s",
        "scheduler": f"the scheduler {address} went away",
    }
    assert why[lost] in summary["ended_why"], summary["ended_why"]
    said = [ln for ln in text.splitlines() if "the Dask cluster was lost" in ln]
    assert len(said) == 1 and why[lost] in said[0] and "exit 3" in said[0], text
    assert "Traceback" not in text
