"""A 1000 s soak of the reference buffer fed by moving windows, pruned and unpruned.

Run from anywhere as ``python benchmarks/bench_reference_soak.py [--sim-s 1000]``;
prints numbers, no pass/fail. Core only (no ROS, no messages), so it takes seconds.

What the controller does when it missed the whole-trajectory message: the reference node's windows arrive at 1 Hz, each 3 s of the paper
trajectory at 50 Hz, cut from one sampling (the overlap is bit for bit what the
buffer holds, so each window adds 50 new points). Each window is merged as the
controller's reference thread merges it (``ReferenceBuffer.merged`` with the
certified envelope), then

* ``pruned``: pruned 1 s (``REFERENCE_KEEP_S``) behind the current time, as
  the node does after each merge;
* ``unpruned``: kept whole, the baseline (every point the buffer was ever sent).

Each variant runs in its own child process so that its resident memory (RSS,
from /proc) is its own. Every ``--every`` sim seconds it reports the points
held, the merge time of the windows in that interval (median and max, ms) and
the RSS; the last columns are the unpruned/pruned ratios. The sampling at the
current time is compared between the two (bit for bit) in
test/test_reference_buffer.py, not here.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from quad_mrp_control.core.config import load_config  # noqa: E402
from quad_mrp_control.core.reference.reference_buffer import ReferenceBuffer, ReferencePoints  # noqa: E402
from quad_mrp_control.core.reference.trajectory import certified_envelope, make_trajectory  # noqa: E402

RATE, WINDOW, KEEP = 50, 3.0, 1.0  # Hz of the points, s ahead per window, s kept behind
FIELDS = ("position", "velocity", "acceleration", "rotation", "angular_velocity", "angular_acceleration")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def sampled(sim_s: float) -> ReferencePoints:
    """The paper trajectory at RATE over [0, sim_s + WINDOW], sampled once (like the
    reference node's one serialization that every window is cut from)."""
    traj = make_trajectory(load_config(ROOT / "config" / "paper_sim.yaml"))
    ts = np.arange(int((sim_s + WINDOW) * RATE) + 1) / RATE
    out = {f: np.empty((ts.size, 3, 3) if f == "rotation" else (ts.size, 3)) for f in FIELDS}
    for i, t in enumerate(ts):  # no list of Reference objects: RSS stays low
        r = traj.sample(float(t))
        for f in FIELDS:
            out[f][i] = getattr(r, f)
    return ReferencePoints(ts, **out)


def buffer_mb(buf: ReferenceBuffer) -> float:
    """What the buffer holds: its arrays, and the time list (a float object and a pointer each)."""
    if buf.empty():
        return 0.0
    arrays = [getattr(buf._pts, f) for f in ReferencePoints.__dataclass_fields__] + [buf._C]
    return (sum(a.nbytes for a in arrays) + 32 * len(buf)) / 2**20


def run_variant(variant: str, sim_s: int, every: int) -> None:
    """One variant in this process: a JSON line per report."""
    cfg = load_config(ROOT / "config" / "paper_sim.yaml")
    env = certified_envelope(cfg)
    pts = sampled(sim_s)
    buf = ReferenceBuffer()
    merge_ms = []
    rss0 = rss_mb()
    for k in range(sim_s):
        now = float(k)
        w = pts.select(slice(k * RATE, int((k + WINDOW) * RATE) + 1))
        c0 = time.perf_counter()
        buf = buf.merged(w, env, 0.05)
        if variant == "pruned":
            buf.prune(now - KEEP)
        merge_ms.append((time.perf_counter() - c0) * 1e3)
        buf.sample(now)
        if (k + 1) % every == 0:
            print(
                json.dumps(
                    {
                        "t": k + 1,
                        "points": len(buf),
                        "merge_ms_p50": statistics.median(merge_ms),
                        "merge_ms_max": max(merge_ms),
                        "rss_mb": rss_mb(),
                        "rss_growth_mb": rss_mb() - rss0,
                        "buffer_mb": buffer_mb(buf),
                    }
                ),
                flush=True,
            )
            merge_ms = []


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=int, default=1000, help="simulated seconds (windows at 1 Hz)")
    ap.add_argument("--every", type=int, default=100, help="report every this many sim seconds")
    ap.add_argument("--variant", choices=("pruned", "unpruned"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.variant:
        run_variant(a.variant, a.sim_s, a.every)
        return
    rows = {}
    for variant in ("pruned", "unpruned"):
        c0 = time.perf_counter()
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--variant",
                variant,
                "--sim-s",
                str(a.sim_s),
                "--every",
                str(a.every),
            ],
            check=True,
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        rows[variant] = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
        print(f"{variant}: {time.perf_counter() - c0:.1f} s wall for {a.sim_s} sim s")
    print(f"\nwindows: 1 Hz, {WINDOW:g} s at {RATE} Hz (50 new points each); pruned {KEEP:g} s behind now")
    print("RSS: the process's (+ its growth since the soak began); buffer: its arrays and time list")
    cols = f"{'points':>7} {'merge p50/max ms':>16} {'RSS(+growth) MB':>16} {'buf MB':>6}"
    print(f"{'':>6} | {'pruned':^48} | {'unpruned':^48} | unpruned / pruned")
    print(f"{'sim s':>6} | {cols} | {cols} | {'points':>6} {'merge':>5} {'RSS':>5} {'buffer':>6}")

    def cells(r):
        rss = f"{r['rss_mb']:.1f}(+{r['rss_growth_mb']:.1f})"
        return (
            f"{r['points']:>7} {r['merge_ms_p50']:>7.2f}/{r['merge_ms_max']:<8.2f} "
            f"{rss:>16} {r['buffer_mb']:>6.2f}"
        )

    for p, u in zip(rows["pruned"], rows["unpruned"]):
        print(
            f"{p['t']:>6} | {cells(p)} | {cells(u)} | {u['points'] / p['points']:>6.0f} "
            f"{u['merge_ms_p50'] / p['merge_ms_p50']:>5.1f} {u['rss_mb'] / p['rss_mb']:>5.2f} "
            f"{u['buffer_mb'] / p['buffer_mb']:>6.0f}"
        )


if __name__ == "__main__":
    main()
