"""Batch engine throughput against RotorPy's batched simulator, measured in the same run.

The anchor of the campaign throughput target (ours >= 8x RotorPy's batched simulator: torch on
the CPU, rk4, its batched SE3 law). Runs in the PROJECT venv:

* ours: ``simulate_batch`` (core/batch/closed_loop.py) on config/paper_sim.yaml, N campaign
  starts (``start_of_campaign(cfg, [initial_condition(seed, cfg) ...])``, default 2,000), at
  the config's 100 Hz control rate for ``--steps`` control steps (default 300), RK4 physics
  at 400 Hz and at the config's 1000 Hz;
* RotorPy: benchmarks/rotorpy_anchor.py in a RotorPy venv, as a subprocess (timeout
  ``--timeout`` s), the same N and steps at 100 Hz. The python is ``--rotorpy-python``, else
  $ROTORPY_PYTHON, else <repo>/.venv-rotorpy/bin/python, else /work/rotorpy-venv/bin/python;
  ``scripts/bench_rotorpy_venv`` makes one. Without one, our figures alone.

A vehicle-step is one control period with its physics (ours: 4 or 10 RK4 substeps; RotorPy:
one RK4 step of the whole period, its own way). The machine is shared and noisy: the two are
measured back to back, ``--rounds`` times (default 2), with the CPU count and load average at
the start. Prints vehicle-steps/s, the ratios ours / RotorPy and the wall time of a 10,000-run
x 20 s campaign at each rate; no pass/fail.

Run from anywhere as ``python benchmarks/bench_vs_rotorpy.py`` (a few minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from quad_mrp_control.core.batch.campaign import initial_condition  # noqa: E402
from quad_mrp_control.core.batch.closed_loop import simulate_batch, start_of_campaign  # noqa: E402
from quad_mrp_control.core.config import load_config  # noqa: E402

ANCHOR = ROOT / "benchmarks" / "rotorpy_anchor.py"
CAMPAIGN_RUNS, CAMPAIGN_S = 10_000, 20.0


def find_rotorpy_python(explicit: str | None) -> str | None:
    for cand in (explicit, os.environ.get("ROTORPY_PYTHON"), ROOT / ".venv-rotorpy" / "bin" / "python",
                 Path("/work/rotorpy-venv/bin/python")):  # fmt: skip
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return str(cand)
    return None


def ours(cfg, start, steps: int, physics_rate: float) -> tuple[float, float]:
    """Wall s and vehicle-steps/s of one ``simulate_batch`` of ``steps`` control steps."""
    duration = (steps - 1) / cfg.simulation.control_rate  # simulate_batch flies round(d * rate) + 1
    t0 = time.perf_counter()
    log = simulate_batch(cfg, start, duration=duration, physics_rate=physics_rate)
    wall = time.perf_counter() - t0
    k = len(log["t"])
    assert k == steps, (k, steps)
    return wall, start.n * k / wall


def rotorpy(py: str, n: int, steps: int, timeout: float, extra: list[str]) -> dict | str:
    """The anchor's JSON, or a line saying why not."""
    cmd = [py, str(ANCHOR), "--n", str(n), "--steps", str(steps), *extra]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout:g} s"
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        return f"exit {proc.returncode}: " + " | ".join(tail)
    return json.loads(lines[-1])


def campaign(rate: float) -> str:
    """Wall time of CAMPAIGN_RUNS x CAMPAIGN_S at 100 Hz at ``rate`` vehicle-steps/s."""
    s = CAMPAIGN_RUNS * (int(round(CAMPAIGN_S * 100.0)) + 1) / rate
    return f"{s / 3600:.2f} h" if s >= 3600 else f"{s / 60:.1f} min"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="vehicles (default 2000)")
    ap.add_argument("--steps", type=int, default=300, help="control steps at 100 Hz (default 300)")
    ap.add_argument("--rounds", type=int, default=2, help="back-to-back rounds (default 2)")
    ap.add_argument("--physics-rates", type=float, nargs="+", default=None,
                    help="our RK4 rates, Hz (default 400 and the config's)")  # fmt: skip
    ap.add_argument("--rotorpy-python", default=None, help="python of a RotorPy venv")
    ap.add_argument("--timeout", type=float, default=600.0, help="s per RotorPy run (default 600)")
    ap.add_argument("--anchor-args", default="", help="extra arguments for rotorpy_anchor.py, one string")
    args = ap.parse_args()

    cfg = load_config(ROOT / "config" / "paper_sim.yaml")
    sim = cfg.simulation
    rates = args.physics_rates or [400.0, float(sim.physics_rate)]
    py = find_rotorpy_python(args.rotorpy_python)
    load = os.getloadavg()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average at start "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1/5/15 min); shared and noisy: compare "
          f"within a round; python {platform.python_version()}, numpy {np.__version__}")  # fmt: skip
    print(f"workload: N = {args.n} vehicles x {args.steps} control steps at {sim.control_rate:g} Hz "
          f"(a vehicle-step = one control period with its physics)")  # fmt: skip
    print(f"ours: simulate_batch, config/paper_sim.yaml, campaign starts seeds 0..{args.n - 1}, "
          f"RK4 at {', '.join(f'{r:g}' for r in rates)} Hz")  # fmt: skip
    if py:
        print(f"RotorPy: {py} {ANCHOR.relative_to(ROOT)} (BatchedMultirotor rk4 + BatchedSE3Control, "
              f"simulate_batch; core_loop = step + law alone)")  # fmt: skip
    else:
        print("RotorPy: no python found ($ROTORPY_PYTHON, .venv-rotorpy/bin/python, /work/rotorpy-venv); "
              "make one with `scripts/bench_rotorpy_venv` (prints its python) and run again with "
              "ROTORPY_PYTHON=<that>. Our figures alone.")  # fmt: skip

    ics = [initial_condition(seed, cfg) for seed in range(args.n)]
    start = start_of_campaign(cfg, ics)
    simulate_batch(cfg, start_of_campaign(cfg, ics[: min(50, args.n)]), duration=0.05)  # warm-up

    results = []
    for rnd in range(1, args.rounds + 1):
        print(f"\nround {rnd} (load {os.getloadavg()[0]:.2f})", flush=True)
        row = {"ours": {}}
        for rate in rates:
            wall, vs = ours(cfg, start, args.steps, rate)
            row["ours"][rate] = vs
            print(f"  ours   physics {rate:>5g} Hz: {wall:7.2f} s  {vs:>10.0f} vehicle-steps/s", flush=True)
        if py:
            res = rotorpy(py, args.n, args.steps, args.timeout, args.anchor_args.split())
            if isinstance(res, str):
                print(f"  RotorPy: no figure ({res})", flush=True)
            else:
                row["rotorpy"] = res
                print(f"  RotorPy simulate_batch ({res['threads']} thread(s)): {res['wall_s']:7.2f} s  "
                      f"{res['vehicle_steps_per_s']:>10.0f} vehicle-steps/s  [torch {res['torch']}, "
                      f"rotorpy {res['rotorpy']}, {res['integrator']}]", flush=True)  # fmt: skip
                for th in res["by_threads"]:
                    parts = [
                        f"{k} {th[k]['vehicle_steps_per_s']:.0f}"
                        for k in ("simulate_batch", "core_loop")
                        if k in th
                    ]
                    print(f"    {th['threads']} thread(s): " + ", ".join(parts) + " vehicle-steps/s")
        results.append(row)

    print("\nsummary (ratio = ours / RotorPy simulate_batch, same round; in brackets / RotorPy core_loop)")
    for rnd, row in enumerate(results, 1):
        rp = row.get("rotorpy")
        for rate, vs in row["ours"].items():
            line = f"  round {rnd} ours {rate:>5g} Hz: {vs:>10.0f} vehicle-steps/s"
            if rp:
                line += f"  ratio {vs / rp['vehicle_steps_per_s']:5.1f}x"
                if "core_loop_vehicle_steps_per_s" in rp:
                    line += f" [{vs / rp['core_loop_vehicle_steps_per_s']:.1f}x]"
            print(line)
    print(f"\n{CAMPAIGN_RUNS:,}-run x {CAMPAIGN_S:g} s campaign ({CAMPAIGN_RUNS * (int(CAMPAIGN_S * 100) + 1):,} "
          f"vehicle-steps) at each measured rate:")  # fmt: skip
    for rnd, row in enumerate(results, 1):
        items = [f"ours {rate:g} Hz {campaign(vs)}" for rate, vs in row["ours"].items()]
        rp = row.get("rotorpy")
        if rp:
            items.append(f"RotorPy {campaign(rp['vehicle_steps_per_s'])}")
            if "core_loop_vehicle_steps_per_s" in rp:
                items.append(f"RotorPy core_loop {campaign(rp['core_loop_vehicle_steps_per_s'])}")
        print(f"  round {rnd}: " + "; ".join(items))
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
