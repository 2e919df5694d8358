"""Cost of the simulator's inner loop: dynamics step and controller update.

Run from anywhere as ``python benchmarks/bench_core.py``; prints numbers, no
pass/fail. Everything is measured in one run, each figure the median of 5
repeats (time.perf_counter):

(a) ``Quadrotor.step(dt)`` at the configured 1 kHz physics rate, for
    dt = 10 ms (100 Hz control, 10 RK4 substeps) and dt = 2 ms (500 Hz, 2),
    with the rotor commands of a closed-loop paper_sim run;
(b) ``TrackingController.update`` per call on the same paper_sim run (the
    tracking phase before the first flip; measurements from
    ``Quadrotor.measure``, references from ``make_trajectory``);
(c) a baseline: a plain numpy loop of the same number of 3x3 matrix-vector
    products, so the figures can be compared across machines as ratios.

It also prints the closed-loop real-time factor implied by (a) and (b),
``period / (step + update)``, for 100 Hz and 500 Hz control (simulation
and controller in one process, no messaging).
"""

from __future__ import annotations

import gc
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from quad_mrp_control.core.config import load_config  # noqa: E402
from quad_mrp_control.core.law.controller import TrackingController, VehicleState  # noqa: E402
from quad_mrp_control.core.reference.trajectory import make_trajectory  # noqa: E402
from quad_mrp_control.core.sim.dynamics import Quadrotor  # noqa: E402

REPEATS = 5
CONFIG = ROOT / "config" / "paper_sim.yaml"
SIM_TIME = {100.0: 5.0, 500.0: 2.0}  # simulated seconds per repeat (before the flip at 10 s)


def closed_loop_once(cfg, rate: float) -> dict:
    """One paper_sim run at control rate ``rate``; mean µs per call of each part."""
    cfg = cfg.with_(simulation={"control_rate": rate})
    dt = 1.0 / rate
    n = int(round(SIM_TIME[rate] * rate))
    ctrl = TrackingController(cfg)
    quad = Quadrotor.from_config(cfg)
    traj = make_trajectory(cfg)
    clock = time.perf_counter
    t_meas = t_upd = t_step = 0.0
    gc.collect()
    for k in range(n):
        t = k * dt
        t0 = clock()
        p, v, R, w = quad.measure()
        t1 = clock()
        ref = traj.sample(t)
        meas = VehicleState(p, v, R, w)
        t2 = clock()
        cmd = ctrl.update(t, meas, ref)
        t3 = clock()
        quad.step(dt, rotor_cmd=cmd.rotor_thrusts)
        t4 = clock()
        t_meas += t1 - t0
        t_upd += t3 - t2
        t_step += t4 - t3
    return {"calls": n, "measure": t_meas / n * 1e6, "update": t_upd / n * 1e6, "step": t_step / n * 1e6}


def matvec_once(n: int) -> float:
    """µs per 3x3 matrix-vector product in a plain numpy loop of ``n`` products."""
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 3))
    x = rng.normal(size=3)
    gc.collect()
    t0 = time.perf_counter()
    for _ in range(n):
        y = M @ x
    t1 = time.perf_counter()
    del y
    return (t1 - t0) / n * 1e6


def main() -> None:
    cfg = load_config(CONFIG)
    s = cfg.simulation
    runs = {rate: [] for rate in SIM_TIME}
    base = []
    n_calls = int(round(SIM_TIME[100.0] * 100.0))
    closed_loop_once(cfg, 100.0)  # warm-up (imports, caches)
    for _ in range(REPEATS):
        for rate in SIM_TIME:
            runs[rate].append(closed_loop_once(cfg, rate))
        base.append(matvec_once(n_calls))
    med = {
        rate: {key: statistics.median(r[key] for r in rs) for key in ("measure", "update", "step")}
        for rate, rs in runs.items()
    }
    b = statistics.median(base)

    print(
        f"bench_core: {CONFIG.relative_to(ROOT)}, physics_rate {s.physics_rate:g} Hz, "
        f"rotor_lag {s.rotor_lag}, noise {s.noise}; median of {REPEATS} repeats"
    )
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    print()
    print(f"{'':48s} {'µs/call':>10s} {'x baseline':>11s}")

    def row(name, us):
        print(f"{name:48s} {us:10.2f} {us / b:11.1f}")

    sub100 = max(1, round(s.physics_rate / 100.0))
    sub500 = max(1, round(s.physics_rate / 500.0))
    row("(c) baseline: 3x3 numpy matvec", b)
    row(f"(a) Quadrotor.step(0.01)  [{sub100} RK4 substeps]", med[100.0]["step"])
    row("    per RK4 substep", med[100.0]["step"] / sub100)
    row(f"(a) Quadrotor.step(0.002) [{sub500} RK4 substeps]", med[500.0]["step"])
    row("(b) TrackingController.update @100 Hz", med[100.0]["update"])
    row("(b) TrackingController.update @500 Hz", med[500.0]["update"])
    row("    (info) Quadrotor.measure", med[100.0]["measure"])
    print()
    print("implied closed-loop real-time factor, period / (step + update):")
    for rate in SIM_TIME:
        m = med[rate]
        period = 1e6 / rate
        rtf = period / (m["step"] + m["update"])
        rtf_m = period / (m["step"] + m["update"] + m["measure"])
        print(f"  {rate:5.0f} Hz control: {rtf:6.1f}x   (incl. measure(): {rtf_m:6.1f}x)")


if __name__ == "__main__":
    main()
