"""A Monte Carlo campaign of the law on the batch engine, without ROS.

    python3 -m quad_mrp_control.montecarlo CONFIG --runs N --duration S --seed K --out DIR
        [--controller mrp|se3] [--workers W | --scheduler tcp://HOST:PORT] [--figures] [--overwrite]
    python3 -m quad_mrp_control.montecarlo CONFIG --replay SEED --duration S --seed K --out DIR
    python3 -m quad_mrp_control.montecarlo --compare DIR_A DIR_B [...] --out DIR

``CONFIG`` is a parameter file (a path that exists is read as one, whatever its name) or
a scenario name (``paper_sim``: ``config/paper_sim.yaml``). Run ``i`` has the
seed ``K + i`` and its start from that seed alone
(:func:`quad_mrp_control.core.batch.campaign.initial_condition`): any subset, chunk
size or order gives the same runs bit for bit. The first runs start from the hard
cases (180° about each axis and oblique axes, 179.9°), the others from an attitude
uniform on SO(3); rates uniform in a ball of ``--max-rate``, offsets from the
reference in a ball of ``--max-offset``; with ``--disturbances``, constant force and
torque inside the certifier's capacities. The trajectory is the config's, without its
flips.

``--controller`` picks the law (default: the config's ``controller.law``): ``mrp``, the
paper's, or ``se3``, the geometric baseline, which nothing bounds; both are measured
against the MRP law's certified bounds (40), (60) and the actuator limits of the config.
Chunks of ``--chunk`` runs go to a Dask cluster: ``--workers W`` starts a local one of W
processes (at most one a usable CPU: more is capped, with a warning), ``--scheduler
tcp://HOST:PORT`` uses a running one (its workers need this package installed; one that
does not answer within ``--connect-timeout`` s exits 2 naming it); without either, the
chunks run in this process. The rows are the same whichever, bit for bit.

Writes ``DIR/runs.csv`` (a row a run, columns :data:`COLUMNS`) and
``DIR/summary.json`` (counts, fractions, percentiles, the worst runs by seed, the
bounds, the config, the machine); with ``--figures``, the campaign's figures
(:mod:`quad_mrp_control.tools.analysis.campaign_figures`). A progress bar with rate and
ETA goes to a terminal (tqdm); elsewhere, a line a finished chunk. An ``--out`` that holds
a campaign already (``runs.csv`` or ``summary.json``) is refused unless ``--overwrite``.

The end (:class:`quad_mrp_control.core.batch.campaign.Ending`): SIGINT (a Ctrl-C, or a
SIGINT to a campaign started with it ignored, as ``montecarlo ... &`` in a script starts
it) and SIGTERM stop the campaign; so does a lost Dask cluster (the scheduler gone, no
worker for ``--no-workers-timeout`` s, or a chunk that killed its workers). Each keeps the
chunks that finished: ``runs.csv`` has their rows and ``summary.json`` is marked
``partial``, with ``ended``, ``ended_why`` and the runs and chunks done of those asked; one
line says what happened. Exit 130 after SIGINT, 143 after SIGTERM, 3 for a lost cluster,
1 (after writing, the traceback) for a chunk that raised; 0 when every run finished.

``--replay SEED`` flies the run of ``SEED`` (of the campaign of ``--seed K``, same
options) again through the scalar core (:func:`quad_mrp_control.core.sim.closed_loop.simulate`,
unguarded as the batch engine) and writes ``DIR/replay-SEED/`` with ``log.npz``,
``config.yaml`` and ``run.json`` (its row): ``analyze DIR/replay-SEED`` draws it.

``--compare`` puts finished campaigns side by side (say ``--controller mrp`` and ``se3`` on
the same seeds): the figures overlaid, and ``comparison.md`` / ``comparison.json`` with
the convergence, times, errors, peaks against the bounds and unwinding of each.

Bad input (``--runs`` not in 1..10⁷, a config that does not load or does not certify
without ``--allow-uncertified``, an ``--out`` that cannot be written or holds a campaign,
a scheduler that does not answer) exits 2 with one line naming it, and writes nothing.

The unwinding column is the angle the attitude error travels until it is within 10°
(the total variation of the angle of ``Rdᵀ R``), plus what is left, over its initial
value: 1 for a recovery the short way, ``(2π - θ0)/θ0`` for one that unwinds
(:mod:`quad_mrp_control.core.batch.campaign`).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import logging
import math
import os
import platform
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core.batch.campaign import (
    HARD_CASES,
    Ending,
    Interrupted,
    Thresholds,
    capped_workers,
    end_fields,
    end_line,
    ending_of,
    initial_condition,
    run_record,
    signal_exit_code,
)
from .core.batch.closed_loop import simulate_batch, start_of_campaign
from .core.config import LAWS, ConfigError, load_config, params_file_text
from .core.law.certifier import certify
from .core.sim.closed_loop import simulate
from .scenario import find_config, scenario_names

MAX_RUNS = 10_000_000
# what a run's record reads of the batch log (the rest is not kept: a log is K × N of each)
RECORDED = (
    "p_err",
    "theta_err",
    "omega_err",
    "thrust",
    "torque",
    "rotor_saturated",
    "jumps",
    "att_err_angle",
)
COLUMNS = (
    "seed", "hard_case", "initial_angle", "initial_axis_x", "initial_axis_y", "initial_axis_z",
    "initial_rate", "initial_offset", "converged", "not_converged_on", "t_converge", "final_position_error",
    "final_mrp_error", "peak_thrust", "peak_torque_x", "peak_torque_y", "peak_torque_z",
    "bound_violation", "rotor_saturated_steps", "hybrid_jumps", "unwinding", "peak_error_angle", "passed_180", "non_finite",
)  # fmt: skip


def _percentiles(x) -> dict | None:
    x = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    if x.size == 0:
        return None
    return {f"p{q}": float(np.percentile(x, q)) for q in (50, 90, 99)} | {
        "max": float(x.max()),
        "n": int(x.size),
    }


def _options(args) -> dict:
    """What a run depends on besides its seed (picklable, for the workers)."""
    names = ("duration", "max_rate", "max_offset", "disturbances", "physics_rate", "converged_position",
             "converged_mrp", "converged_window")  # fmt: skip
    return {k: getattr(args, k) for k in names}


def _row(ic, hard: int | None, log: dict, i, opts: dict, cert) -> dict:
    """The row of run ``ic`` from vehicle ``i`` of ``log`` (``i`` None: a scalar log)."""

    def series(name):
        x = np.asarray(log[name])
        return x if i is None else x[:, i]

    angle = float(series("att_err_angle")[0])  # the initial attitude error angle (true, ≤ π)
    th = Thresholds(opts["converged_position"], opts["converged_mrp"], opts["converged_window"])
    rec = run_record(log["t"], series("p_err"), series("theta_err"), series("omega_err"), series("thrust"),
                     series("torque"), series("rotor_saturated"), series("jumps"), angle,
                     cert.thrust_max, cert.torque_max, th, series("att_err_angle"))  # fmt: skip
    axis = ic.axis
    return {"seed": ic.seed, "hard_case": -1 if hard is None else hard, "initial_angle": ic.angle,
            "initial_axis_x": axis[0], "initial_axis_y": axis[1], "initial_axis_z": axis[2],
            "initial_rate": float(np.linalg.norm(ic.rate)), "initial_offset": float(np.linalg.norm(ic.offset)),
            **rec}  # fmt: skip


def _initial(cfg, seeds, hard, opts: dict) -> list:
    return [initial_condition(int(s), cfg, opts["max_rate"], opts["max_offset"], opts["disturbances"], h)
            for s, h in zip(seeds, hard)]  # fmt: skip


def run_chunk(cfg, seeds, hard: list, opts: dict, cert) -> list[dict]:
    """The rows of the runs of ``seeds`` (``hard[i]`` the hard case of run i, or None) on the
    batch engine; a pure function of its arguments (a Dask task)."""
    ics = _initial(cfg, seeds, hard, opts)
    log = simulate_batch(cfg, start_of_campaign(cfg, ics), duration=opts["duration"],
                         physics_rate=opts["physics_rate"], fields=RECORDED)  # fmt: skip
    return [_row(ic, hard[i], log, i, opts, cert) for i, ic in enumerate(ics)]


def replay(cfg, seed: int, hard: int | None, opts: dict, cert) -> tuple[dict, dict, object]:
    """(the scalar core's log, the row, the config it flew) of the run of ``seed``: its
    start, disturbances and noise seed in the config, unguarded as in the batch engine."""
    (ic,) = _initial(cfg, [seed], [hard], opts)
    st = start_of_campaign(cfg, [ic])
    sim = {"seed": int(seed), "force_disturbance": tuple(ic.force_disturbance.tolist()),
           "torque_disturbance": tuple(ic.torque_disturbance.tolist()), "duration": float(opts["duration"])}  # fmt: skip
    if opts["physics_rate"] is not None:
        sim["physics_rate"] = float(opts["physics_rate"])
    run_cfg = cfg.with_(simulation=sim)
    log = simulate(run_cfg, opts["duration"], initial=(st.p[0], st.v[0], st.R[0], st.w[0]), guard=False)
    return log, _row(ic, hard, log, None, opts, cert), run_cfg


def bounds_of(cfg, cert) -> dict:
    """The lines a campaign's peaks are read against: the MRP law's certified bounds (40),
    (60) and the config's actuator limits."""
    v = cfg.vehicle
    return {"certified": bool(cert.certified), "reading": cert.reading, "thrust_certified": float(cert.thrust_max),
            "torque_certified": [float(x) for x in cert.torque_max], "thrust_actuator": float(v.thrust_max),
            "torque_actuator": [float(x) for x in v.torque_max]}  # fmt: skip


def _past(rows: list[dict], bounds: dict) -> dict:
    """How many runs' peaks went past each line (non-finite peaks count as past)."""

    def count(key, bound, reaching: bool):  # as bound_violation: T ≥ its bound, |τi| > its bound
        return sum(not (r[key] < bound if reaching else r[key] <= bound) for r in rows)  # NaN is past

    out = {}
    for line in ("certified", "actuator"):
        out[f"thrust_{line}"] = count("peak_thrust", bounds[f"thrust_{line}"], True)
        for j, ax in enumerate("xyz"):
            out[f"torque_{ax}_{line}"] = count(f"peak_torque_{ax}", bounds[f"torque_{line}"][j], False)
    return out


LISTED = 1000  # runs listed by seed in summary.json (not converged, past the bounds); runs.csv has all


def _finite_or_none(v):
    """JSON has no NaN: a non-finite number is written as null."""
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _brief(r: dict) -> dict:
    """A run in a list of summary.json: its seed and start, what failed, where it ended."""
    keys = ("seed", "hard_case", "not_converged_on", "initial_angle", "initial_rate", "initial_offset",
            "final_position_error", "final_mrp_error", "peak_thrust")  # fmt: skip
    return {k: _finite_or_none(r[k]) for k in keys}


def summarize(rows: list[dict], args, config_path, wall_s: float, end: dict, bounds: dict) -> dict:
    """summary.json of ``rows``; ``end`` the fields of
    :func:`~quad_mrp_control.core.batch.campaign.end_fields` (partial or not, how it ended,
    the runs and chunks done of those asked)."""
    n = len(rows)
    conv = sum(r["converged"] for r in rows)

    def badness(r):  # not converged first, then the largest final error (non-finite largest)
        e = r["final_position_error"]
        return (r["converged"], -(e if math.isfinite(e) else math.inf))

    worst = sorted(rows, key=badness)[:10]
    return {
        **end,
        "converged": conv,
        "converged_fraction": conv / n if n else None,
        "bound_violations": sum(r["bound_violation"] for r in rows),
        "non_finite": sum(r["non_finite"] for r in rows),
        "wall_s": wall_s,
        "t_converge_s": _percentiles(r["t_converge"] for r in rows),
        "final_position_error_m": _percentiles(r["final_position_error"] for r in rows),
        "final_mrp_error": _percentiles(r["final_mrp_error"] for r in rows),
        "unwinding": _percentiles(r["unwinding"] for r in rows),
        "passed_180": sum(r["passed_180"] for r in rows),  # see core/batch/campaign.run_record
        "not_converged": [_brief(r) for r in sorted(rows, key=lambda r: r["seed"]) if not r["converged"]][
            :LISTED
        ],
        "bound_violating": [_brief(r) for r in sorted(rows, key=lambda r: r["seed"]) if r["bound_violation"]][
            :LISTED
        ],
        "worst_runs": [
            {
                k: _finite_or_none(w[k])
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
        "peaks": {
            "thrust_N": _percentiles(r["peak_thrust"] for r in rows),
            **{f"torque_{a}_Nm": _percentiles(r[f"peak_torque_{a}"] for r in rows) for a in "xyz"},
        },
        "runs_past": _past(rows, bounds),
        "bounds": bounds,
        "rotor_saturated_runs": sum(r["rotor_saturated_steps"] > 0 for r in rows),
        "hybrid_jumps_max": max((r["hybrid_jumps"] for r in rows), default=None),
        "controller": args.controller,
        "config": str(config_path),
        "options": {
            k: getattr(args, k)
            for k in (
                "seed",
                "duration",
                "max_rate",
                "max_offset",
                "disturbances",
                "physics_rate",
                "chunk",
                "workers",
                "workers_asked",
                "scheduler",
            )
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
    ap.add_argument("config", nargs="?", help="scenario name (config/<name>.yaml) or a parameter file")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--compare", nargs="+", metavar="DIR", help="finished campaigns to put side by side")
    what.add_argument("--runs", type=int, help=f"number of runs, 1..{MAX_RUNS}")
    what.add_argument(
        "--replay", type=int, metavar="SEED", help="fly the run of SEED through the scalar core"
    )
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds per run (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of run 0; run i has seed + i")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--controller", choices=LAWS, default=None, help="the law (default: the config's)")
    ap.add_argument("--max-rate", type=float, default=3.0, help="initial rates in this ball, rad/s")
    ap.add_argument("--max-offset", type=float, default=3.0, help="initial position offsets in this ball, m")
    ap.add_argument("--disturbances", action="store_true", help="constant disturbances inside the capacities")
    ap.add_argument("--converged-position", type=float, default=0.08, help="m (the paper's experiments)")
    ap.add_argument("--converged-mrp", type=float, default=0.03, help="‖ϑ̃‖ (the paper's experiments)")
    ap.add_argument("--converged-window", type=float, default=2.0, help="s at the end below both")
    ap.add_argument("--physics-rate", type=float, default=None, help="RK4 Hz (default: the config's)")
    ap.add_argument("--chunk", type=int, default=2500,
                    help="vehicles per batch, a task (default 2500: 1.5x the throughput of 500; its log "
                         "takes about 0.6 GB per 20 s)")  # fmt: skip
    ap.add_argument(
        "--workers", type=int, default=0, help="a local Dask cluster of W processes (0: in process)"
    )
    ap.add_argument("--scheduler", default=None, help="a running Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--connect-timeout", type=float, default=20.0,
                    help="s to wait for --scheduler to answer (default 20): then exit 2")  # fmt: skip
    ap.add_argument("--no-workers-timeout", type=float, default=60.0,
                    help="s the cluster may have no worker before the campaign counts it lost and "
                         "writes what finished (default 60)")  # fmt: skip
    ap.add_argument("--overwrite", action="store_true",
                    help="replace the campaign (runs.csv, summary.json, mc_*.png) or comparison --out holds")  # fmt: skip
    ap.add_argument("--figures", action="store_true", help="draw the campaign's figures into --out")
    ap.add_argument("--allow-uncertified", action="store_true", help="run a config that does not certify")
    return ap


def _bad(what: str) -> int:
    print(f"montecarlo: {what}", file=sys.stderr)
    return 2


def _check(args) -> str | None:
    """What is wrong with the arguments, or None."""
    if args.runs is not None and not 1 <= args.runs <= MAX_RUNS:
        return f"--runs {args.runs}: must be in 1..{MAX_RUNS}"
    if args.replay is not None and args.replay < 0:
        return f"--replay {args.replay}: a seed is >= 0"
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
            return f"--{name.replace('_', '-')} {v!r}: must be a finite number > 0"
    if args.physics_rate is not None and not (math.isfinite(args.physics_rate) and args.physics_rate > 0):
        return f"--physics-rate {args.physics_rate!r}: must be a finite number > 0"
    if args.chunk < 1:
        return f"--chunk {args.chunk}: must be >= 1"
    if args.workers < 0:
        return f"--workers {args.workers}: must be >= 0"
    for name in ("connect_timeout", "no_workers_timeout"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            return f"--{name.replace('_', '-')} {v!r}: must be a finite number > 0"
    if args.workers and args.scheduler:
        return "--workers and --scheduler: give one (a local cluster, or a running one)"
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://")):
        return f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT"
    if args.converged_window > args.duration:
        return f"--converged-window {args.converged_window} s: longer than --duration {args.duration} s"
    return None


def _writable(out: Path) -> str | None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".montecarlo-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        return f"--out {out}: cannot be written ({e.strerror})"
    return None


# what a campaign or a comparison leaves in --out: another one there would replace it
RESULT_FILES = ("runs.csv", "summary.json", "comparison.md", "comparison.json")
FIGURES = "mc_*.png"


def previous_results(names) -> list[str]:
    """Of ``names`` (the entries of ``--out``), the rows, summary or tables of a campaign or
    a comparison, which a new one there would replace (its figures too)."""
    return sorted(n for n in names if n in RESULT_FILES)


def _out_problem(out: Path, overwrite: bool) -> str | None:
    """Why ``--out`` cannot take a campaign or a comparison (None: it can)."""
    if overwrite or not out.is_dir():
        return None
    held = previous_results(p.name for p in out.iterdir())
    if not held:
        return None
    return (f"--out {out}: holds a campaign or a comparison already ({', '.join(held)}); choose a new "
            f"directory, or --overwrite to replace it")  # fmt: skip


def _clear(out: Path) -> None:
    """Remove what a campaign or a comparison left in ``out`` (``--overwrite``): no file of
    the old one outlives it beside the new one's."""
    for name in RESULT_FILES:
        for p in (out / name, out / f"{name}.tmp"):
            p.unlink(missing_ok=True)
    for p in out.glob(FIGURES):
        p.unlink()


def config_path(name: str) -> Path:
    """The parameter file CONFIG names: a path that exists, whatever its name (a directory is
    refused), else a scenario's ``config/NAME.yaml``; ConfigError naming CONFIG otherwise."""
    p = Path(name)
    if p.exists():
        if p.is_dir():
            raise ConfigError("CONFIG", name, "is a directory, not a parameter file")
        return p
    try:
        return find_config(name)
    except ConfigError:
        raise ConfigError(
            "CONFIG", name, f"no such file, and not a scenario name (known: {', '.join(scenario_names())})"
        ) from None


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


# -- signals: SIGINT and SIGTERM stop the campaign, which writes what finished ----------


def _raise_interrupted(signum, frame):
    # the first stop signal stops the campaign; one more right behind it (``timeout`` sends
    # its child the SIGTERM it was sent itself, so `pkill -f` of both delivers two) must not
    # interrupt the writing of what finished: it came out of the except clause as "nothing
    # written" with 28 chunks done
    _set_stop_signals(signal.SIG_IGN)
    raise Interrupted(signum)


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _set_stop_signals(handler) -> dict:
    """Set SIGINT's and SIGTERM's handler (main thread only); their previous handlers."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in STOP_SIGNALS}


def _restore_signals(previous: dict) -> None:
    for s, h in previous.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)


class _OneLine(logging.Filter):
    """Distributed's log records without their tracebacks (a lost scheduler logs one a
    reconnection attempt): the message and the exception's type and text, on one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info:
            e = record.exc_info[1]
            msg = record.getMessage()
            record.msg = f"{msg} {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}".strip()
            record.args = ()
            record.exc_info = record.exc_text = record.stack_info = None
        return True


def _quiet_distributed() -> None:
    from dask import distributed  # noqa: F401  (configures its loggers)

    for h in logging.getLogger("distributed").handlers:
        if not any(isinstance(f, _OneLine) for f in h.filters):
            h.addFilter(_OneLine())


def _one_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def _root_cause(e: BaseException) -> str:
    """The reason under Dask's retries: the innermost system error (``Connection refused``),
    else the exception's own line (``Timed out trying to connect ... after 20 s``)."""
    chain, c = [], e
    while c is not None and len(chain) < 20:
        chain.append(c)
        c = c.__cause__ or c.__context__
    errs = [c for c in chain if isinstance(c, OSError) and c.strerror]
    if errs:
        return f"{errs[-1].strerror}; {str(e).splitlines()[0]}" if str(e) else errs[-1].strerror
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def _tcp_probe(address: str, timeout: float) -> str | None:
    """Why a plain TCP connection to a ``tcp://HOST:PORT`` address fails (``Connection
    refused``, a name that does not resolve, no answer), or None (it connects, or the
    address is not TCP): the reason Dask's retries can hide, as the one that ended its
    wait may be a back-off sleep."""
    import socket
    from urllib.parse import urlsplit

    try:
        u = urlsplit(address)
        host, port = u.hostname, u.port
    except ValueError as e:
        return str(e)
    if u.scheme != "tcp" or host is None or port is None:
        return None
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except socket.gaierror as e:
        return f"{host}: {e.strerror}"
    except TimeoutError:
        return f"no answer from {host}:{port} in {timeout:g} s"
    except OSError as e:
        return e.strerror or type(e).__name__
    return None


def _connect(args):
    """(a Client of ``--scheduler``, None) or (None, the one line saying why not)."""
    from dask.distributed import Client

    _quiet_distributed()
    try:
        return Client(args.scheduler, timeout=f"{args.connect_timeout}s"), None
    except Exception as e:  # noqa: BLE001 - whatever it is, the address gives no scheduler
        why = _tcp_probe(args.scheduler, min(args.connect_timeout, 5.0))
        line = str(e).splitlines()[0] if str(e) else type(e).__name__
        if why:
            why = f"{why}; {line}"
        elif isinstance(e, (OSError, TimeoutError)):
            why = _root_cause(e)
        else:  # a port that answers, but not with Dask's protocol
            why = f"it answers, but not as a Dask scheduler: {type(e).__name__}"
        return None, f"--scheduler {args.scheduler}: cannot connect ({why})"


def _local_client(args):
    """A Client of a local cluster of ``args.workers`` single-threaded processes."""
    from dask.distributed import Client, LocalCluster

    _quiet_distributed()
    # silence_logs: the worker processes log at CRITICAL only (a chunk's failure reaches the
    # client through its future; a worker's heartbeat to a scheduler already closing at a stop
    # signal logged a traceback from the worker's own process, past _quiet_distributed)
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.CRITICAL)  # fmt: skip
    return Client(cluster)


def _close(client, local: bool) -> None:
    """Close the client (and the local cluster); what is written is written, so a failure
    here (a scheduler gone) is not reported again."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    cluster = client.cluster if local else None
    for thing in (client, cluster):
        if thing is None:
            continue
        try:
            thing.close(timeout=10)
        except Exception:  # noqa: BLE001 - the campaign's results are written already
            pass


def _chunks(args):
    seeds = np.arange(args.seed, args.seed + args.runs)
    hard = [i if i < len(HARD_CASES) else None for i in range(args.runs)]
    for a in range(0, args.runs, args.chunk):
        yield seeds[a : a + args.chunk], hard[a : a + args.chunk]


class _Progress:
    """A tqdm bar with rate and ETA on a terminal; elsewhere (a log, a test) a line a
    finished chunk."""

    def __init__(self, total: int, chunks: int):
        from tqdm import tqdm

        self.total, self.chunks, self.done, self.chunks_done = total, chunks, 0, 0
        self.bar = (tqdm(total=total, unit="run", desc="montecarlo", smoothing=0.1)
                    if sys.stderr.isatty() else None)  # fmt: skip

    def chunk(self, runs: int) -> None:
        self.done += runs
        self.chunks_done += 1
        if self.bar is not None:
            self.bar.update(runs)
        else:
            print(f"montecarlo: chunk {self.chunks_done} of {self.chunks} done: {self.done} of "
                  f"{self.total} runs", file=sys.stderr, flush=True)  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@dataclass
class Campaign:
    """What ran: the rows of the chunks that finished, and what stopped it (``stop``, an
    :class:`~quad_mrp_control.core.batch.campaign.Ending`; ``error`` the exception of a
    chunk that raised)."""

    rows: list = field(default_factory=list)
    chunks_done: int = 0
    chunks: int = 0
    stop: Ending = field(default_factory=Ending)
    error: BaseException | None = None


def _lost(e: BaseException, where: str) -> str | None:
    """What a Dask exception says was lost (None: not a loss of the cluster)."""
    from distributed.scheduler import KilledWorker

    if isinstance(e, KilledWorker):
        return (f"a chunk killed the workers that ran it ({type(e).__name__}); out of memory? a "
                f"smaller --chunk")  # fmt: skip
    if isinstance(e, concurrent.futures.CancelledError):
        return f"the scheduler {where} went away; the chunks in flight were cancelled"
    if isinstance(e, (OSError, TimeoutError)):
        return f"the scheduler {where} does not answer ({_one_line(e)})"
    return None


def run_campaign(cfg, args, cert, progress, client=None) -> Campaign:
    """The campaign of ``args``, in process (``client`` None) or on Dask. SIGINT, SIGTERM
    (:class:`Interrupted`), a lost cluster or a chunk that raises stop it; the chunks that
    finished are kept."""
    chunks = list(_chunks(args))
    camp = Campaign(chunks=len(chunks))
    opts = _options(args)

    def took(part):
        camp.rows += part
        camp.chunks_done += 1
        progress.chunk(len(part))

    try:
        if client is None:
            for seeds, hard in chunks:
                took(run_chunk(cfg, seeds, hard, opts, cert))
        else:
            _on_dask(client, cfg, cert, opts, chunks, args, took, camp)
    except Interrupted as e:
        camp.stop = Ending("interrupted", e.signum)
    except KeyboardInterrupt:
        camp.stop = Ending("interrupted", int(signal.SIGINT))
    except Exception as e:  # noqa: BLE001 - written as partial, then raised again
        where = args.scheduler or "of the local cluster"
        why = _lost(e, where) if client is not None else None
        if why is not None:
            camp.stop = Ending("cluster_lost", why=why)
        else:
            camp.stop, camp.error = Ending("error", why=_one_line(e)), e
    return camp


def _on_dask(client, cfg, cert, opts, chunks, args, took, camp) -> None:
    """The chunks on the cluster of ``client``, each result taken (and released) as it
    finishes; a cluster without a worker for ``--no-workers-timeout`` s is lost."""
    # cfg and cert go with each task (8 kB), not scattered: scattered data dies with the
    # workers that hold it, and the scheduler then cancels every task that needs it
    pending = {client.submit(run_chunk, cfg, seeds, hard, opts, cert, pure=False) for seeds, hard in chunks}
    poll = min(1.0, args.no_workers_timeout / 2.0)
    # a stop signal is noted here and acted on between two waits (within `poll` s): raised
    # inside Dask's wait, it would break the client's event loop in the middle of a call
    noted: list[int] = []
    previous = _set_stop_signals(lambda signum, frame: noted.append(signum))
    try:
        _wait_all(client, pending, poll, args, took, camp, noted)
    finally:
        _restore_signals(previous)


def _wait_all(client, pending: set, poll: float, args, took, camp, noted: list) -> None:
    from dask.distributed import wait

    idle_since = None  # when the cluster was last seen without a worker
    while pending:
        if noted:
            raise Interrupted(noted[0])
        try:
            done, pending = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for fut in done:
            took(fut.result())
            fut.release()  # the result off the worker
        if done:
            idle_since = None
            continue
        now = time.monotonic()
        if client.nthreads():
            idle_since = None
        elif idle_since is None:
            idle_since = now
        elif now - idle_since >= args.no_workers_timeout:
            where = args.scheduler or "local"
            camp.stop = Ending("cluster_lost", why=(f"no worker on the scheduler {where} for "
                                                   f"{args.no_workers_timeout:g} s"))  # fmt: skip
            return


def _replay(cfg, args, cert, out: Path) -> int:
    i = args.replay - args.seed
    hard = i if 0 <= i < len(HARD_CASES) else None
    log, row, run_cfg = replay(cfg, args.replay, hard, _options(args), cert)
    d = out / f"replay-{args.replay}"
    d.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(d / "log.npz", **log)
    (d / "config.yaml").write_text(
        params_file_text(
            run_cfg, f"montecarlo --replay {args.replay} (campaign seed {args.seed}) of {cfg.name}"
        )
    )
    (d / "run.json").write_text(json.dumps({k: row[k] for k in COLUMNS}, indent=2))
    verdict = "converged" if row["converged"] else "not converged"
    print(f"montecarlo: replayed seed {args.replay} ({cfg.controller.law}): {verdict}, final ‖p̃‖ "
          f"{row['final_position_error']:.4g} m, ‖ϑ̃‖ {row['final_mrp_error']:.4g}; {d} "
          f"(python3 -m quad_mrp_control.analyze {d})")  # fmt: skip
    return 0


COMPARED = (  # (row of comparison.md, summary path, format)
    ("runs", ("runs",), "{:d}"),
    ("converged fraction", ("converged_fraction",), "{:.4f}"),
    ("t_converge p50 / p90 / p99, s", ("t_converge_s", ("p50", "p90", "p99")), "{:.2f}"),
    ("final ‖p̃‖ p50 / p99 / max, m", ("final_position_error_m", ("p50", "p99", "max")), "{:.4g}"),
    ("final ‖ϑ̃‖ p50 / p99 / max", ("final_mrp_error", ("p50", "p99", "max")), "{:.4g}"),
    ("peak T p50 / p99 / max, N", (("peaks", "thrust_N"), ("p50", "p99", "max")), "{:.3g}"),
    ("peak abs τx p50 / p99 / max, N m", (("peaks", "torque_x_Nm"), ("p50", "p99", "max")), "{:.3g}"),
    ("peak abs τy p50 / p99 / max, N m", (("peaks", "torque_y_Nm"), ("p50", "p99", "max")), "{:.3g}"),
    ("peak abs τz p50 / p99 / max, N m", (("peaks", "torque_z_Nm"), ("p50", "p99", "max")), "{:.3g}"),
    ("runs past the certified bounds (T or any τ)", ("bound_violations",), "{:d}"),
    ("runs past the actuator thrust limit", (("runs_past", "thrust_actuator"),), "{:d}"),
    ("runs with a rotor saturated", ("rotor_saturated_runs",), "{:d}"),
    ("unwinding p50 / p90 / max", ("unwinding", ("p50", "p90", "max")), "{:.3g}"),
    ("runs through 180° from a start below 175°", ("passed_180",), "{:d}"),
    ("non-finite runs", ("non_finite",), "{:d}"),
)


def _cell(summary: dict, where: tuple, fmt: str) -> str:
    node: object = summary
    head = where[0] if isinstance(where[0], tuple) else (where[0],)
    for k in head:
        node = node.get(k) if isinstance(node, dict) else None
    if node is None:
        return "–"
    if len(where) == 1:
        return fmt.format(node)
    return " / ".join(fmt.format(node[k]) for k in where[1])  # type: ignore[index]


def compare(dirs: list[Path], out: Path) -> int:
    """Campaigns side by side: figures, comparison.md and comparison.json in ``out``."""
    from .tools.analysis.campaign_figures import campaign_figures, read_runs

    camps, summaries = {}, {}
    for d in dirs:
        try:
            summary = json.loads((d / "summary.json").read_text())
            rows = read_runs(d / "runs.csv")
        except (OSError, ValueError) as e:
            return _bad(f"--compare {d}: not a finished campaign ({e})")
        label = f"{Path(summary['config']).stem} {summary['controller']}"
        label = label if label not in camps else f"{label} ({d.name})"
        camps[label], summaries[label] = rows, summary
    seeds = {lab: [r["seed"] for r in rows] for lab, rows in camps.items()}
    same_seeds = len({tuple(v) for v in seeds.values()}) == 1
    first = next(iter(summaries.values()))
    campaign_figures(camps, first["bounds"], out, {"position_m": first["thresholds"]["position_m"],
                                                  "mrp": first["thresholds"]["mrp"]})  # fmt: skip
    labels = list(summaries)
    lines = [f"| | {' | '.join(labels)} |", "|---" * (len(labels) + 1) + "|"]
    for name, where, fmt in COMPARED:
        lines.append(f"| {name} | {' | '.join(_cell(summaries[lab], where, fmt) for lab in labels)} |")
    b = first["bounds"]
    note = (f"Same seeds: {'yes' if same_seeds else 'no'}. Certified bounds (the MRP law's): T < "
            f"{b['thrust_certified']:.3f} N, |τ| ≤ ({', '.join(f'{x:.4g}' for x in b['torque_certified'])}) N m; "
            f"actuator limits T ≤ {b['thrust_actuator']:.3f} N, |τ| ≤ "
            f"({', '.join(f'{x:.4g}' for x in b['torque_actuator'])}) N m.")  # fmt: skip
    (out / "comparison.md").write_text("\n".join(lines) + "\n\n" + note + "\n")
    (out / "comparison.json").write_text(
        json.dumps({"same_seeds": same_seeds, "campaigns": summaries}, indent=2)
    )
    print("\n".join(lines) + "\n" + note)
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    # SIGINT and SIGTERM stop a campaign, which writes what finished. SIGINT is set
    # explicitly: a campaign started in the background of a script inherits it ignored.
    previous = _set_stop_signals(_raise_interrupted)
    try:
        return _main(args)
    except Interrupted as e:  # before the first chunk ran, or while loading
        print(f"montecarlo: interrupted by {e} before the campaign ran; nothing written", file=sys.stderr)
        return signal_exit_code(e.signum)
    finally:
        _restore_signals(previous)


def _main(args) -> int:
    if args.compare:
        out = Path(args.out)
        problem = _out_problem(out, args.overwrite) or _writable(out)
        if problem:
            return _bad(problem)
        if args.overwrite:
            _clear(out)
        return compare([Path(d) for d in args.compare], out)
    if args.config is None:
        return _bad("give a CONFIG (or --compare DIR ...)")
    problem = _check(args)
    if problem:
        return _bad(problem)
    try:
        path = config_path(args.config)
        cfg = load_config(path)
    except ConfigError as e:
        return _bad(f"bad config: {e}")
    args.controller = args.controller or cfg.controller.law
    cfg = cfg.with_(simulation={"flip_times": []}, controller={"law": args.controller})
    cert = certify(cfg)
    if args.controller == "mrp" and not cert.holds and not args.allow_uncertified:
        names = ", ".join(c.name for c in cert.failing)
        return _bad(f"{path} does not certify ({names}); --allow-uncertified to run it anyway")
    out = Path(args.out)
    if args.replay is not None:
        problem = _writable(out)
        return _bad(problem) if problem else _replay(cfg, args, cert, out)
    problem = _out_problem(out, args.overwrite)
    if problem:
        return _bad(problem)
    args.workers_asked = args.workers
    if args.workers:
        args.workers, warning = capped_workers(args.workers, _usable_cpus())
        if warning:
            print(f"montecarlo: {warning}", file=sys.stderr)
    client = None
    if args.scheduler:
        client, problem = _connect(args)
        if problem:
            return _bad(problem)
    try:
        problem = _writable(out)
        if problem:
            return _bad(problem)
        if args.overwrite:
            _clear(out)
        if args.workers:
            client = _local_client(args)
        return _campaign(cfg, args, cert, path, out, client)
    finally:
        _set_stop_signals(signal.SIG_DFL)  # the results are written: a second signal ends it now
        if client is not None:
            _close(client, local=bool(args.workers))


def _campaign(cfg, args, cert, path, out: Path, client) -> int:
    """Run the campaign, write what finished (whatever stopped it), say so; the exit code."""
    bounds = bounds_of(cfg, cert)
    t0 = time.perf_counter()
    progress = _Progress(args.runs, math.ceil(args.runs / args.chunk))
    try:
        camp = run_campaign(cfg, args, cert, progress, client)
    finally:
        _set_stop_signals(signal.SIG_IGN)  # nothing stops the writing of what finished
        progress.close()
    rows = camp.rows
    ending = ending_of(camp.stop, len(rows), args.runs)
    end = end_fields(ending, len(rows), args.runs, camp.chunks_done, camp.chunks)
    summary = summarize(rows, args, path, time.perf_counter() - t0, end, bounds)
    _write(out, rows, summary)
    if args.figures and rows and not end["partial"]:
        from .tools.analysis.campaign_figures import campaign_figures

        th = {"position_m": args.converged_position, "mrp": args.converged_mrp}
        campaign_figures({args.controller: rows}, bounds, out, th)
    print(f"montecarlo: {summary['converged']} of {summary['runs']} runs converged ({args.controller})"
          f"{' (partial)' if end['partial'] else ''}; {summary['bound_violations']} past the certified "
          f"bounds, {summary['non_finite']} non-finite; {summary['wall_s']:.1f} s; {out / 'runs.csv'}, "
          f"{out / 'summary.json'}")  # fmt: skip
    line = end_line(ending, len(rows), args.runs)
    if line:
        print(f"montecarlo: {line}", file=sys.stderr)
    if ending.how == "error" and camp.error is not None:
        raise camp.error
    return ending.exit_code


if __name__ == "__main__":
    sys.exit(main())
