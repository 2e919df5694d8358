"""Fly a vehicle file over plants drawn inside its declared uncertainty, without ROS.

    python3 -m quad_mrp_control.ensemble CONFIG [--plants 200] [--seed 0] [--latency S]
        [--lag-spread 0.5] [--duration S] [--window 10] [--rms-max 0.05] [--out DIR]

The plants (``core/batch/ensemble.py``: mass, inertia, drag and wind inside what
the file declares, ``vehicle.mass_uncertainty`` and the rest; the motor lag spread
by ``--lag-spread``) fly the file's trajectory from its start on the batch engine
with the law of the model, the measurement ``--latency`` late (default the file's).
Prints the tracking RMS over the last ``--window`` s (median, 95th percentile,
largest), the plants lost, the commands past the certified bounds and the plants
with a rotor command outside ``[0, Ti,max]`` before the clip. ``--out`` writes
``summary.json`` and ``plants.csv`` (one row per plant: its draws and figures).
Exit status: 0 when the ensemble meets ``--rms-max`` at the 95th percentile with
none lost, none past the bounds and none clipped; 1 when it does not; 2 on a bad
config or argument.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from .core.batch.ensemble import RMS_TARGET, WINDOW_S, draw_plants, fly_ensemble, summary
from .core.config import ConfigError, load_config
from .core.sim.plant import has_drag


def _declared(v) -> str:
    parts = [f"mass ±{100 * v.mass_uncertainty:g} %", f"inertia ±{100 * v.inertia_uncertainty:g} %"]
    if has_drag(v.parasitic_drag_max, v.rotor_drag_max):
        parts.append(f"parasitic drag ≤ {list(v.parasitic_drag_max)}, rotor drag ≤ {v.rotor_drag_max:g}")
    parts.append(f"wind ≤ {v.wind_max:g} m/s")
    return ", ".join(parts)


def _cm(x: float) -> str:
    return f"{100 * x:.2f} cm"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ensemble", description=__doc__.split("\n\n")[0])
    ap.add_argument("config", help="ROS 2 parameter YAML file (config/vehicles/*.yaml)")
    ap.add_argument("--plants", type=int, default=200, help="plants to draw (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    ap.add_argument(
        "--latency", type=float, default=None, help="measurement latency, s (default: the file's)"
    )
    ap.add_argument(
        "--lag-spread", type=float, default=0.5, help="motor lag factor in [1 - s, 1 + s] (default 0.5)"
    )
    ap.add_argument("--duration", type=float, default=None, help="s (default: simulation.duration)")
    ap.add_argument(
        "--window",
        type=float,
        default=WINDOW_S,
        help=f"s at the end the RMS is taken over (default {WINDOW_S:g})",
    )
    ap.add_argument(
        "--rms-max",
        type=float,
        default=RMS_TARGET,
        help=f"m, the 95th percentile to meet (default {RMS_TARGET:g})",
    )
    ap.add_argument("--out", type=Path, default=None, help="directory for summary.json and plants.csv")
    args = ap.parse_args(argv)

    def bad(what: str) -> int:
        print(f"ensemble: {what}", file=sys.stderr)
        return 2

    if args.plants < 1:
        return bad(f"--plants must be >= 1, got {args.plants}")
    if not 0.0 <= args.lag_spread < 1.0:
        return bad(f"--lag-spread must be in [0, 1), got {args.lag_spread}")
    if not args.window > 0:
        return bad(f"--window must be > 0, got {args.window}")
    if args.duration is not None and not args.duration > args.window:
        return bad(f"--duration must be > --window = {args.window}, got {args.duration}")
    try:
        cfg = load_config(args.config)
        if args.latency is not None:
            cfg = cfg.with_(simulation={"odom_latency": args.latency})
    except ConfigError as e:
        return bad(f"bad config: {e}")
    duration = cfg.simulation.duration if args.duration is None else args.duration
    if not duration > args.window:
        return bad(f"simulation.duration = {duration} must be > --window = {args.window}")
    v, s = cfg.vehicle, cfg.simulation
    print(
        f"ensemble: {cfg.name}, {args.plants} plants (seed {args.seed}) inside: {_declared(v)}; motor lag "
        f"× [{1 - args.lag_spread:g}, {1 + args.lag_spread:g}], latency {s.odom_latency * 1e3:g} ms, {duration:g} s"
    )
    plants = draw_plants(cfg, args.plants, args.seed, args.lag_spread)
    result = fly_ensemble(cfg, plants, duration, args.window)
    out = summary(result, args.rms_max)
    print(
        f"  tracking RMS over the last {args.window:g} s: p50 {_cm(out['rms_p50_m'])}, "
        f"p95 {_cm(out['rms_p95_m'])}, max {_cm(out['rms_max_m'])} (of the {out['plants'] - out['lost']} not lost)"
    )
    print(f"  lost: {out['lost']} of {out['plants']} (‖p̃‖ > 1 m in the window, or not finite)")
    print(
        f"  commands past the certified bounds: {out['past_certified_bounds']}; plants with a rotor "
        f"command clipped: {out['clipped_plants']}"
    )
    print(
        f"  meets (p95 ≤ {_cm(args.rms_max)}, none lost, none past the bounds, none clipped): "
        f"{'yes' if out['meets'] else 'no'}"
    )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        record = {"config": cfg.name, "seed": args.seed, "lag_spread": args.lag_spread,
                  "latency_s": s.odom_latency, "duration_s": duration, **out}  # fmt: skip
        (args.out / "summary.json").write_text(json.dumps(record, indent=2))
        with open(args.out / "plants.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["plant", "mass", "Jxx", "Jyy", "Jzz", "rotor_time_constant", "cDx", "cDy", "cDz",
                        "rotor_drag", "wind_x", "wind_y", "rms_m", "lost", "thrust_max_N", "clipped_steps"])  # fmt: skip
            for i, p in enumerate(plants):
                w.writerow([i, p.mass, *p.inertia, p.rotor_time_constant, *p.parasitic_drag, p.rotor_drag,
                            p.wind[0], p.wind[1], float(result["rms"][i]), bool(result["lost"][i]),
                            float(result["thrust_max"][i]), int(result["clipped_steps"][i])])  # fmt: skip
        print(f"wrote {args.out}/summary.json and {args.out}/plants.csv")
    return 0 if out["meets"] else 1


if __name__ == "__main__":
    sys.exit(main())
