"""Throughput of the batch law: vehicle-steps per second of ``BatchController.update``.

Run from anywhere as ``python benchmarks/bench_batch_law.py``; prints numbers, no pass/fail.
For N = 1, 100, 1000, 10000 vehicles near the paper trajectory (random attitudes, rates and
errors, the integrals running), the median over 5 repeats of the time of one update
(time.perf_counter), and for comparison the scalar ``TrackingController.update`` per call.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from quad_mrp_control.core.batch.law import BatchController, reference_batch  # noqa: E402
from quad_mrp_control.core.config import load_config  # noqa: E402
from quad_mrp_control.core.law.controller import TrackingController, VehicleState  # noqa: E402
from quad_mrp_control.core.law.rotation import quat_to_rot_many  # noqa: E402
from quad_mrp_control.core.reference.trajectory import Reference, make_trajectory  # noqa: E402

REPEATS = 5


def inputs(cfg, n, rng):
    traj = make_trajectory(cfg)
    ref = reference_batch([traj.sample(t) for t in rng.uniform(0.0, 45.0, n)])
    q = rng.normal(size=(n, 4))
    R = quat_to_rot_many(q / np.linalg.norm(q, axis=1)[:, None])
    return ref.position + rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), R, rng.normal(size=(n, 3)), ref


def main() -> None:
    cfg = load_config(ROOT / "config" / "paper_sim.yaml")
    rng = np.random.default_rng(0)
    print(f"{'N':>6} {'update (ms)':>12} {'vehicle-steps/s':>16}")
    for n in (1, 100, 1000, 10000):
        p, v, R, w, ref = inputs(cfg, n, rng)
        batch = BatchController(cfg, n)
        steps = max(3, 2000 // n)
        times = []
        t = 0.0
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            for _ in range(steps):
                t += 0.01
                batch.update(t, p, v, R, w, ref)
            times.append((time.perf_counter() - t0) / steps)
        dt = statistics.median(times)
        print(f"{n:>6} {dt * 1e3:>12.3f} {n / dt:>16.0f}")
    p, v, R, w, ref = inputs(cfg, 200, rng)
    ctrl = TrackingController(cfg)
    states = [VehicleState(p[i], v[i], R[i], w[i]) for i in range(200)]
    refs = [Reference(*(getattr(ref, f)[i] for f in ref.__dataclass_fields__)) for i in range(200)]
    times = []
    for _ in range(REPEATS):
        ctrl.reset()
        t0 = time.perf_counter()
        for i in range(200):
            ctrl.update(0.01 * (i + 1), states[i], refs[i])
        times.append((time.perf_counter() - t0) / 200)
    dt = statistics.median(times)
    print(f"scalar TrackingController.update: {dt * 1e6:.1f} us a call, {1.0 / dt:.0f} vehicle-steps/s")


if __name__ == "__main__":
    main()
