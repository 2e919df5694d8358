"""Run one of the paper's scenarios in closed loop, without ROS.

    python3 -m quad_mrp_control.scenario paper_sim --out DIR [--duration S] [--config FILE] [--format npz|csv]
        [--controller mrp|se3]

Scenarios are the config files shipped in ``config/`` (``paper_sim``,
``paper_experiment``, ``hover``); ``--config`` runs any other file. Writes
``DIR/log.npz`` (or ``log.csv``) with time, state, reference, commands and
diagnostics at every control step, ``DIR/config.yaml`` (the config flown, so that
``analyze DIR`` draws it) and ``DIR/summary.json``: the figures of
:func:`summarize_log`, computed by :mod:`quad_mrp_control.tools.analysis.metrics` as
the launcher's summary.json and analyze's metrics.json are, by the same keys.
``--controller se3`` flies the geometric baseline instead of the paper's law.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from .core.batch.ensemble import WINDOW_S, rms, window_errors
from .core.config import LAWS, ConfigError, load_config, params_file_text
from .core.law.certifier import certify
from .core.law.controller import InputError
from .core.sim.closed_loop import simulate
from .core.sim.plant import describe, plant_changes
from .tools.analysis.metrics import derived, flip_phases, phase_metrics, run_summary
from .tools.analysis.series import series_from_core_log


def config_dirs() -> list[Path]:
    """Where the shipped configs are: the source tree, then installed share dirs."""
    dirs = [
        Path(__file__).resolve().parent.parent / "config",
        Path(sys.prefix) / "share" / "quad_mrp_control" / "config",
    ]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / "quad_mrp_control" / "config")
    return dirs


def scenario_names() -> list[str]:
    names = set()
    for d in config_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def find_config(name: str) -> Path:
    for d in config_dirs():
        p = d / f"{name}.yaml"
        if p.is_file():
            return p
    raise ConfigError("scenario", name, f"no config/{name}.yaml found (known: {scenario_names()})")


def summarize_log(cfg, log: dict, converge_threshold: float = 0.1) -> dict:
    """summary.json of a closed-loop log: the figures of
    :func:`quad_mrp_control.tools.analysis.metrics.run_summary` (``tracking``, ``margins``,
    ``hybrid_jumps``: the launcher's and analyze's, by the same keys), the phases between
    the flips (:func:`~quad_mrp_control.tools.analysis.metrics.phase_metrics`), the certificate,
    and the ``plant`` keys that make the flown vehicle differ from the model."""
    series = series_from_core_log(log, cfg, label=cfg.name)
    d = derived(series)
    cert = certify(cfg)
    t_end = float(np.asarray(log["t"])[-1])
    out = {
        "config": cfg.name,
        "duration_s": t_end,
        "certified": bool(cert.certified),
        "reading": cert.reading,  # sound, or the paper's (the file's lambda_ddot, iota: printed)
        "holds": bool(cert.holds),
        "lambda_ddot": cert.lambda_ddot,
        "plant": plant_changes(cfg.plant),  # where the flown vehicle is not the model ({}: it is)
    }
    out.update(run_summary(series, converge_threshold, d=d))
    out["phases"] = phase_metrics(series, d, flip_phases(cfg.simulation.flip_times, t_end))
    if "rotor_saturated" in log:
        out["rotor_saturated_steps"] = int(np.sum(log["rotor_saturated"]))
    # the figure the ensemble and the README's vehicle table read: RMS of ‖p̃‖ over the last 10 s
    out["tracking_rms_last_10s_m"] = float(rms(window_errors(log["t"], log["p_err"], WINDOW_S)))
    return out


def write_csv(path: Path, log: dict) -> None:
    cols, data = [], []
    for k, v in log.items():
        a = np.asarray(v)
        if a.ndim == 1:
            cols.append(k)
            data.append(a[:, None])
        else:
            flat = a.reshape(a.shape[0], -1)
            cols += [f"{k}_{i}" for i in range(flat.shape[1])]
            data.append(flat)
    np.savetxt(path, np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.9g")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="scenario", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "scenario",
        nargs="?",
        default="paper_sim",
        help="scenario name (a config in config/): paper_sim, paper_experiment, hover",
    )
    ap.add_argument("--config", help="config file to use instead of the scenario's")
    ap.add_argument("--duration", type=float, help="seconds (default: simulation.duration)")
    ap.add_argument("--out", default=None, help="output directory (default: out/<scenario>)")
    ap.add_argument("--format", choices=("npz", "csv"), default="npz")
    ap.add_argument("--controller", choices=LAWS, help="the law (default: the config's controller.law)")
    args = ap.parse_args(argv)
    try:
        path = Path(args.config) if args.config else find_config(args.scenario)
        cfg = load_config(path)
    except ConfigError as e:
        print(f"scenario: bad config: {e}", file=sys.stderr)
        return 2
    if args.controller:
        cfg = cfg.with_(controller={"law": args.controller})
    if args.duration is not None and not args.duration > 0:
        print(f"scenario: --duration must be > 0, got {args.duration}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / cfg.name)
    try:
        log = simulate(cfg, args.duration)
    except InputError as e:  # the Supervisor refused the vehicle's state: it was lost
        print(f"scenario: {cfg.name}: the vehicle was lost ({e}); nothing written", file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize_log(cfg, log)
    if args.format == "npz":
        np.savez_compressed(out / "log.npz", **log)
    else:
        write_csv(out / "log.csv", log)
    (out / "config.yaml").write_text(params_file_text(cfg, f"scenario {cfg.name}, as flown"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    tr, mg = summary["tracking"], summary["margins"]
    rec = tr["attitude_recovery"] or {}
    print(
        f"{cfg.name}: {summary['duration_s']:.1f} s, certified={summary['certified']}"
        f"{' (flown under the paper reading: not a proof)' if summary['reading'] == 'paper' else ''}, "
        f"attitude recovered (<{rec.get('threshold_deg', 10):g}°) at {rec.get('time_s')} s, "
        f"hybrid jumps {summary['hybrid_jumps']}"
    )
    if plant_changes(cfg.plant):
        print(f"  plant (not the controller's model): {describe(cfg.plant)}")
    for name, ph in summary["phases"].items():
        pe, th = ph["position_error_m"], ph["attitude_error_mrp"]
        if pe["rms"] is not None:
            print(
                f"  {name:<14} t {ph['t0_s']:5.1f}-{ph['t1_s']:5.1f} s  |p~| rms {pe['rms']:.3f} "
                f"max {pe['max']:.3f} m  |theta~| rms {th['rms']:.4f}"
            )
    print(
        f"  |p~| RMS last {WINDOW_S:g} s {100 * summary['tracking_rms_last_10s_m']:.2f} cm; "
        f"rotor commands clipped in {summary.get('rotor_saturated_steps', 0)} steps"
    )
    print(
        f"  mean |p~| last 5 s {tr['position_error_m']['mean_last_5s']:.4f} m; "
        f"max thrust {mg['thrust_max_N']:.3f} < {mg['thrust_certified']['bound']:.3f} N; "
        f"max |tau| {np.round(mg['torque_max_abs_Nm'], 3).tolist()} <= "
        f"{np.round(mg['torque_certified']['bound'], 3).tolist()} N m"
    )
    print(f"wrote {out}/log.{args.format} and {out}/summary.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
