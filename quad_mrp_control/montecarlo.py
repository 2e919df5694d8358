"""A Monte Carlo campaign of the law on the batch engine, without ROS.

    python3 -m quad_mrp_control.montecarlo CONFIG --runs N --duration S --seed K --out DIR

``CONFIG`` is a scenario name (``paper_sim``) or a parameter file. Run ``i`` has the
seed ``K + i`` and its start from that seed alone
(:func:`quad_mrp_control.core.batch.campaign.initial_condition`): any subset, chunk
size or order gives the same runs bit for bit. The first runs start from the hard
cases (180° about each axis and oblique axes, 179.9°), the others from an attitude
uniform on SO(3); rates uniform in a ball of ``--max-rate``, offsets from the
reference in a ball of ``--max-offset``; with ``--disturbances``, constant force and
torque inside the certifier's capacities. The trajectory is the config's, without its
flips.

Writes ``DIR/runs.csv`` (a row a run, columns :data:`COLUMNS`) and
``DIR/summary.json`` (counts, fractions, percentiles, the worst runs by seed, the
config, the machine). A Ctrl-C keeps the finished runs and writes a summary marked
``partial``. Bad input (``--runs`` not in 1..10⁷, a config that does not load or
does not certify without ``--allow-uncertified``, an ``--out`` that cannot be
written) exits 2 with one line naming it, and writes nothing.

The unwinding column is the rotation travelled by the attitude error, ``∫‖ω̃‖dt``,
over the initial attitude error angle of the law (``4 atan‖ϑ̃(0)‖``): about 1 for
a recovery the short way.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from .core.batch.campaign import HARD_CASES, Thresholds, initial_condition, run_record
from .core.batch.closed_loop import simulate_batch, start_of_campaign
from .core.config import ConfigError, load_config
from .core.law.certifier import certify
from .scenario import find_config

MAX_RUNS = 10_000_000
COLUMNS = (
    "seed", "hard_case", "initial_angle", "initial_axis_x", "initial_axis_y", "initial_axis_z",
    "initial_rate", "initial_offset", "converged", "t_converge", "final_position_error",
    "final_mrp_error", "peak_thrust", "peak_torque_x", "peak_torque_y", "peak_torque_z",
    "bound_violation", "rotor_saturated_steps", "hybrid_jumps", "unwinding", "non_finite",
)  # fmt: skip


def _percentiles(x) -> dict | None:
    x = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    if x.size == 0:
        return None
    return {f"p{q}": float(np.percentile(x, q)) for q in (50, 90, 99)} | {
        "max": float(x.max()),
        "n": int(x.size),
    }


def run_chunk(cfg, seeds, hard: list, args, cert) -> list[dict]:
    """The rows of the runs of ``seeds`` (``hard[i]`` the hard case of run i, or None)."""
    ics = [initial_condition(int(s), cfg, args.max_rate, args.max_offset, args.disturbances, h)
           for s, h in zip(seeds, hard)]  # fmt: skip
    log = simulate_batch(
        cfg, start_of_campaign(cfg, ics), duration=args.duration, physics_rate=args.physics_rate
    )
    th = Thresholds(args.converged_position, args.converged_mrp, args.converged_window)
    rows = []
    for i, ic in enumerate(ics):
        th0 = float(np.linalg.norm(log["theta_err"][0, i]))
        angle = 4.0 * math.atan(th0)
        rec = run_record(log["t"], log["p_err"][:, i], log["theta_err"][:, i], log["omega_err"][:, i],
                         log["thrust"][:, i], log["torque"][:, i], log["rotor_saturated"][:, i],
                         log["jumps"][:, i], min(angle, 2 * math.pi - angle), cert.thrust_max,
                         cert.torque_max, th)  # fmt: skip
        axis = ic.axis
        rows.append({"seed": ic.seed, "hard_case": -1 if hard[i] is None else hard[i], "initial_angle": ic.angle,
                     "initial_axis_x": axis[0], "initial_axis_y": axis[1], "initial_axis_z": axis[2],
                     "initial_rate": float(np.linalg.norm(ic.rate)),
                     "initial_offset": float(np.linalg.norm(ic.offset)), **rec})  # fmt: skip
    return rows


def summarize(rows: list[dict], args, config_path, wall_s: float, partial: bool) -> dict:
    n = len(rows)
    conv = sum(r["converged"] for r in rows)

    def badness(r):  # not converged first, then the largest final error (non-finite largest)
        e = r["final_position_error"]
        return (r["converged"], -(e if math.isfinite(e) else math.inf))

    def finite_or_none(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    worst = sorted(rows, key=badness)[:10]
    return {
        "runs": n,
        "runs_asked": args.runs,
        "partial": partial,
        "converged": conv,
        "converged_fraction": conv / n if n else None,
        "bound_violations": sum(r["bound_violation"] for r in rows),
        "non_finite": sum(r["non_finite"] for r in rows),
        "wall_s": wall_s,
        "t_converge_s": _percentiles(r["t_converge"] for r in rows),
        "final_position_error_m": _percentiles(r["final_position_error"] for r in rows),
        "final_mrp_error": _percentiles(r["final_mrp_error"] for r in rows),
        "unwinding": _percentiles(r["unwinding"] for r in rows),
        "worst_runs": [
            {
                k: finite_or_none(w[k])
                for k in (
                    "seed",
                    "hard_case",
                    "converged",
                    "final_position_error",
                    "final_mrp_error",
                    "initial_angle",
                )
            }
            for w in worst
        ],  # fmt: skip
        "thresholds": {
            "position_m": args.converged_position,
            "mrp": args.converged_mrp,
            "window_s": args.converged_window,
        },  # fmt: skip
        "controller": "mrp",
        "config": str(config_path),
        "options": {
            k: getattr(args, k)
            for k in ("seed", "duration", "max_rate", "max_offset", "disturbances", "physics_rate", "chunk")
        },  # fmt: skip
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },  # fmt: skip
    }


def _write(out: Path, rows: list[dict], summary: dict) -> None:
    """runs.csv and summary.json, each written to a temporary name then renamed."""
    tmp = out / "runs.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in sorted(rows, key=lambda r: r["seed"]):
            w.writerow({k: "" if r[k] is None else r[k] for k in COLUMNS})
    tmp.replace(out / "runs.csv")
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2))
    tmp.replace(out / "summary.json")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="montecarlo", description=__doc__.split("\n\n")[0])
    ap.add_argument("config", help="scenario name (config/<name>.yaml) or a parameter file")
    ap.add_argument("--runs", type=int, required=True, help=f"number of runs, 1..{MAX_RUNS}")
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per run (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of run 0; run i has seed + i")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--max-rate", type=float, default=3.0, help="initial rates in this ball, rad/s")
    ap.add_argument("--max-offset", type=float, default=3.0, help="initial position offsets in this ball, m")
    ap.add_argument("--disturbances", action="store_true", help="constant disturbances inside the capacities")
    ap.add_argument("--converged-position", type=float, default=0.08, help="m (the paper's experiments)")
    ap.add_argument("--converged-mrp", type=float, default=0.03, help="‖ϑ̃‖ (the paper's experiments)")
    ap.add_argument("--converged-window", type=float, default=2.0, help="s at the end below both")
    ap.add_argument("--physics-rate", type=float, default=None, help="RK4 Hz (default: the config's)")
    ap.add_argument("--chunk", type=int, default=500, help="vehicles per batch")
    ap.add_argument("--allow-uncertified", action="store_true", help="run a config that does not certify")
    return ap


def _bad(what: str) -> int:
    print(f"montecarlo: {what}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if not 1 <= args.runs <= MAX_RUNS:
        return _bad(f"--runs {args.runs}: must be in 1..{MAX_RUNS}")
    for name in (
        "duration",
        "max_rate",
        "max_offset",
        "converged_position",
        "converged_mrp",
        "converged_window",
    ):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0 and (v > 0 or name in ("max_rate", "max_offset"))):
            return _bad(f"--{name.replace('_', '-')} {v!r}: must be a finite number > 0")
    if args.chunk < 1:
        return _bad(f"--chunk {args.chunk}: must be >= 1")
    if args.converged_window > args.duration:
        return _bad(f"--converged-window {args.converged_window} s: longer than --duration {args.duration} s")
    try:
        path = (
            Path(args.config) if Path(args.config).suffix in (".yaml", ".yml") else find_config(args.config)
        )
        cfg = load_config(path)
    except ConfigError as e:
        return _bad(f"bad config: {e}")
    cfg = cfg.with_(simulation={"flip_times": []})
    cert = certify(cfg)
    if not cert.certified and not args.allow_uncertified:
        names = ", ".join(c.name for c in cert.failing)
        return _bad(f"{path} does not certify ({names}); --allow-uncertified to run it anyway")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".montecarlo-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        return _bad(f"--out {out}: cannot be written ({e.strerror})")
    seeds = np.arange(args.seed, args.seed + args.runs)
    hard = [i if i < len(HARD_CASES) else None for i in range(args.runs)]
    rows: list[dict] = []
    t0, partial = time.perf_counter(), False
    try:
        for a in range(0, args.runs, args.chunk):
            rows += run_chunk(cfg, seeds[a : a + args.chunk], hard[a : a + args.chunk], args, cert)
            if sys.stderr.isatty():
                rate = len(rows) / (time.perf_counter() - t0)
                print(f"\rmontecarlo: {len(rows)}/{args.runs} runs, {rate:.1f} runs/s, "
                      f"ETA {(args.runs - len(rows)) / rate:.0f} s", end="", file=sys.stderr)  # fmt: skip
    except KeyboardInterrupt:
        partial = True
    summary = summarize(rows, args, path, time.perf_counter() - t0, partial)
    _write(out, rows, summary)
    print(f"\nmontecarlo: {summary['converged']} of {summary['runs']} runs converged"
          f"{' (partial: interrupted)' if partial else ''}; {summary['bound_violations']} bound violations, "
          f"{summary['non_finite']} non-finite; {out / 'runs.csv'}, {out / 'summary.json'}")  # fmt: skip
    return 130 if partial else 0


if __name__ == "__main__":
    sys.exit(main())
