"""analyze: the paper's figures and the tracking metrics of a recorded flight.

    python3 -m quad_mrp_control.analyze BAG_OR_RUN_DIR [--out DIR] [--config FILE]
        [--converge-threshold M] [--after S] [--namespace NS]
    python3 -m quad_mrp_control.analyze --compare RUN_A RUN_B [--out DIR] ...

Reads a rosbag2 recording (a bag directory, a bare ``.mcap`` or ``.db3``
file, or a run directory ``runs/<scenario>-<timestamp>/`` holding ``bag/``,
``config.yaml`` and ``summary.json``) with rosbags (no ROS installation
needed), or a directory holding a core log ``log.npz`` and its ``config.yaml``
(a Monte Carlo run replayed by ``montecarlo --replay``), and writes to ``--out`` (default: ``<run dir>/analysis``, else
``./analysis_<name>``):

* ``fig5_position_attitude.png`` (paper Figs. 5/10), ``fig6_saturations.png``
  (6/11), ``fig7_thrust_torque.png`` (7/12), ``fig8_path3d.png`` (8),
  ``fig9_errors.png`` (9); a figure whose topics the bag lacks is skipped
  and the reason printed;
* ``metrics.json`` and ``metrics.md``: position, attitude (MRP) and yaw
  errors after convergence, convergence time, margins to the certified
  bounds and actuator limits, hybrid jumps, command latency, odometry rate
  and gaps, rejected inputs, messages per topic and the missing topics. The
  tracking blocks (``position_error_m`` with ``mean_last_5s`` ..., at the top
  level), ``margins`` and ``hybrid_jumps`` are those of the launcher's and the
  scenario CLI's summary.json (its ``tracking``, ``margins``), by the same keys
  and from the same code (:func:`quad_mrp_control.tools.analysis.metrics.run_summary`).

Two latency lines: "command latency" is the simulator's own measurement
(its odometry k published → command k received, from its ``/diagnostics``)
when the bag has it, else (a real rig) the recorder's view, labelled so; the
"recorder's view" line is always the recorder's receive times (command k −
odometry k), which include the recorder's own queueing, so they are not the
loop latency (in lockstep they can be far larger). metrics.json:
``command_latency_ms`` (with ``source``: "simulator" or "recorder") and
``recorder_latency_ms``.

The saturation levels and limits come from ``--config``, else the run
directory's ``config.yaml``, else the controller's ``/diagnostics`` (bounds
only), else the figures are drawn without them. ``--compare`` overlays two
runs (e.g. two gain sets) in the same figures, labelled by directory name.
Exit status: 0 on success, 2 for bad arguments, a path that is not a bag,
a bag without odometry or a config that does not load.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .core.config import ConfigError
from .tools.analysis.figures import make_figures
from .tools.analysis.metrics import compute_metrics, derived
from .tools.analysis.series import BagError, is_log_dir, series_from_bag, series_from_log_dir


def _f(x, fmt="{:.3g}", scale=1.0, unit=""):
    if x is None:
        return "–"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(_f(v, fmt, scale) for v in x) + ")" + (f" {unit}" if unit else "")
    return fmt.format(x * scale if scale != 1.0 else x) + (f" {unit}" if unit else "")


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _ms(lat: dict) -> str:
    return f"{lat['p50']:.2f} / {lat['p99']:.2f} / {lat['max']:.2f} ms"


def _commands(n) -> str:
    return f"{n} commands" if n is not None else "commands: –"


def _latency_cell(lat: dict | None) -> str:
    """The command latency: the simulator's when the bag has it, else the recorder's view."""
    if not lat:
        return "–"
    if lat.get("source") == "simulator":
        return (
            f"{_ms(lat)}, measured by the simulator: wall time from odometry k published to command k "
            f"received ({_commands(lat.get('n'))}, to its last /diagnostics)"
        )
    return (
        f"{_ms(lat)}, recorder's view (no simulator latency in the bag): receive times at the recorder, "
        f"including its queueing ({_commands(lat.get('n'))})"
    )


def _recorder_cell(rec: dict | None) -> str:
    if not rec:
        return "–"
    return (
        f"{_ms(rec)} ({_commands(rec.get('n'))}; receive times at the recorder, including its "
        "queueing: not the loop latency)"
    )


def metric_rows(m: dict) -> list[tuple[str, str]]:
    """The short table of metrics.md (and of the printed summary)."""
    conv = m.get("convergence") or {}
    win = (
        "from the convergence time"
        if conv.get("window_from") == "convergence time"
        else f"from t = {_f(conv.get('window_start_s'), '{:.2f}')} s (--after)"
    )
    pe, th, ye = m.get("position_error_m"), m.get("attitude_error_mrp"), m.get("yaw_error_deg")
    mg = m.get("margins") or {}
    lat, rec, od = m.get("command_latency_ms"), m.get("recorder_latency_ms"), m.get("odometry") or {}
    rej = m.get("rejected")
    rows = [
        ("position error source", m.get("position_error_source") or "none (no reference)"),
        ("attitude error source", m.get("attitude_error_source") or "none"),
        (
            f"convergence time (‖p̃‖ < {_f(conv.get('threshold_m'), '{:g}')} m from then on)",
            _f(conv.get("time_s"), "{:.2f}", unit="s") if conv.get("time_s") is not None else "not converged",
        ),
        (
            f"‖p̃‖ RMS / max, {win}",
            f"{_f(_get(pe, 'rms'), '{:.2f}', 100)} / {_f(_get(pe, 'max'), '{:.2f}', 100)} cm",
        ),
        ("‖p̃‖ mean over the last 5 s", _f(_get(pe, "mean_last_5s"), "{:.2f}", 100, "cm")),
        ("‖p̃‖ max, whole flight", _f(_get(pe, "max_whole_flight"), "{:.3f}", unit="m")),
        (f"‖ϑ̃‖ RMS / max, {win}", f"{_f(_get(th, 'rms'), '{:.4f}')} / {_f(_get(th, 'max'), '{:.4f}')}"),
        (
            f"yaw error RMS / max, {win}",
            f"{_f(_get(ye, 'rms'), '{:.2f}')} / {_f(_get(ye, 'max'), '{:.2f}')} deg",
        ),
        (
            "thrust max / certified bound (40) → margin",
            f"{_f(mg.get('thrust_max_N'), '{:.3f}')} / {_f(_get(mg, 'thrust_certified', 'bound'), '{:.3f}')} N → "
            f"{_f(_get(mg, 'thrust_certified', 'margin'), '{:.3f}')} N",
        ),
        (
            "max |τ| / certified bounds (60) → min margin",
            f"{_f(mg.get('torque_max_abs_Nm'), '{:.3f}')} / {_f(_get(mg, 'torque_certified', 'bound'), '{:.3f}')} N m"
            f" → {_f(_get(mg, 'torque_certified', 'min_margin'), '{:.3f}')} N m",
        ),
        (
            "margin to actuator limits: thrust / torque / rotors",
            f"{_f(_get(mg, 'thrust_actuator', 'min_margin'), '{:.3f}')} N / "
            f"{_f(_get(mg, 'torque_actuator', 'min_margin'), '{:.3f}')} N m / "
            f"{_f(_get(mg, 'rotor_actuator', 'min_margin'), '{:.3f}')} N",
        ),
        (
            "within the certified bounds",
            "–"
            if mg.get("within_certified_bounds") is None
            else ("yes" if mg["within_certified_bounds"] else "**no**"),
        ),
        ("hybrid jumps", _f(m.get("hybrid_jumps"), "{}")),
        ("command latency p50 / p99 / max", _latency_cell(lat)),
        ("recorder's view: command − odometry receive time, p50 / p99 / max", _recorder_cell(rec)),
        (
            "odometry rate / largest interval / gaps > 2× nominal",
            f"{_f(od.get('rate_hz'), '{:.1f}')} Hz / {_f(od.get('max_interval_s'), '{:.3f}')} s / "
            f"{_f(od.get('gaps_over_2x_nominal'), '{}')}",
        ),
        (
            "odometry the controller never saw / took late (diagnostics)",
            "–"
            if (m.get("controller") or {}).get("odometry_lost") is None
            else f"{m['controller']['odometry_lost']} / {m['controller'].get('late_odometry', '–')}",
        ),
        (
            "rejected inputs (diagnostics)",
            "–"
            if not rej
            else f"{rej.get('total')}"
            + (
                f" ({', '.join(f'{k}: {v}' for k, v in rej['by_field'].items())})"
                if rej.get("by_field")
                else ""
            ),
        ),
        ("levels and limits from", m.get("levels_source") or "none"),
        ("missing topics", ", ".join(m.get("missing_topics") or []) or "none"),
    ]
    return rows


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def write_markdown(path: Path, metrics: list[dict], figures: dict) -> None:
    lines = ["# Flight analysis", ""]
    if len(metrics) == 1:
        m = metrics[0]
        lines += [
            f"Run `{m['label']}` ({m['source']}), {_f(m.get('duration_s'), '{:.1f}')} s.",
            "",
            "| metric | value |",
            "|---|---|",
        ]
        lines += [f"| {_cell(a)} | {_cell(b)} |" for a, b in metric_rows(m)]
    else:
        lines += [
            "| metric | " + " | ".join(f"`{m['label']}`" for m in metrics) + " |",
            "|---|" + "---|" * len(metrics),
        ]
        rows = [metric_rows(m) for m in metrics]
        for i, (name, _) in enumerate(rows[0]):
            lines.append(f"| {_cell(name)} | " + " | ".join(_cell(r[i][1]) for r in rows) + " |")
    lines += ["", "Figures: " + ", ".join(f"`{Path(p).name}`" for p in figures["written"])]
    if figures["skipped"]:
        lines += ["", "Skipped: " + "; ".join(f"`{k}` ({v})" for k, v in figures["skipped"].items())]
    notes = [n for m in metrics for n in m.get("notes", [])]
    if notes:
        lines += ["", "Notes:", ""] + [f"- {n}" for n in notes]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="analyze",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 2)[2],
    )
    ap.add_argument("input", nargs="?", help="bag directory, .mcap/.db3 file, or run directory")
    ap.add_argument("--out", help="output directory (default: <run dir>/analysis, else ./analysis_<name>)")
    ap.add_argument(
        "--config",
        help="config file for the saturation levels and limits (default: the run directory's config.yaml)",
    )
    ap.add_argument(
        "--converge-threshold",
        type=float,
        default=0.1,
        metavar="M",
        help="‖p̃‖ threshold of the convergence time, m (default 0.1)",
    )
    ap.add_argument(
        "--after",
        type=float,
        metavar="S",
        help="compute the after-convergence statistics from t = S s instead",
    )
    ap.add_argument(
        "--compare",
        nargs=2,
        metavar=("RUN_A", "RUN_B"),
        help="overlay two runs in the same figures (labels from the directory names)",
    )
    ap.add_argument("--namespace", help="vehicle namespace, e.g. /uav1 (default: detected)")
    args = ap.parse_args(argv)
    if (args.input is None) == (args.compare is None):
        print("analyze: give one bag or run directory, or --compare RUN_A RUN_B", file=sys.stderr)
        return 2
    if not args.converge_threshold > 0:
        print(f"analyze: --converge-threshold must be > 0, got {args.converge_threshold}", file=sys.stderr)
        return 2
    inputs = [args.input] if args.input else list(args.compare)
    series = []
    for inp in inputs:
        try:
            if is_log_dir(inp):
                series.append(series_from_log_dir(inp, config=args.config))
            else:
                series.append(series_from_bag(inp, config=args.config, namespace=args.namespace))
        except BagError as e:
            print(f"analyze: {e}", file=sys.stderr)
            return 2
        except ConfigError as e:
            print(f"analyze: --config: {e}", file=sys.stderr)
            return 2
    if len(series) == 2 and series[0].label == series[1].label:
        series[0].label, series[1].label = f"A:{series[0].label}", f"B:{series[1].label}"
    if args.out:
        out = Path(args.out)
    elif len(series) == 1 and series[0].run_dir:
        out = Path(series[0].run_dir) / "analysis"
    else:
        out = Path("analysis_" + "_vs_".join(s.label.replace("/", "_") for s in series))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"analyze: --out {out}: {e.strerror}", file=sys.stderr)
        return 2
    runs = []
    for s in series:
        d = derived(s)
        runs.append((s, d, compute_metrics(s, args.converge_threshold, args.after, d)))
    figs = make_figures(runs, out, threshold=args.converge_threshold)
    metrics = [r[2] for r in runs]
    doc = (
        dict(metrics[0])
        if len(metrics) == 1
        else {"compare": [m["label"] for m in metrics], "runs": {m["label"]: m for m in metrics}}
    )
    doc["figures"] = {"written": [Path(p).name for p in figs["written"]], "skipped": figs["skipped"]}
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, ensure_ascii=False))
    write_markdown(out / "metrics.md", metrics, figs)

    for s, _, m in runs:
        print(
            f"analyze: {s.label}: {s.source}, namespace '{s.namespace or '/'}', "
            f"{_f(m.get('duration_s'), '{:.1f}')} s"
        )
        if m["missing_topics"]:
            print(f"  missing topics: {', '.join(m['missing_topics'])}")
        for name, val in metric_rows(m)[:-1]:
            print(f"  {name}: {val}")
        for n in m["notes"]:
            print(f"  note: {n}")
    for k, why in figs["skipped"].items():
        print(f"analyze: skipped {k}: {why}")
    print(f"analyze: wrote {len(figs['written'])} figures, metrics.json and metrics.md to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
