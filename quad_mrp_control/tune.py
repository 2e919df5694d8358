"""Certified gains for a vehicle: a seeded CMA-ES search on the batch engine, without ROS.

    python3 -m quad_mrp_control.tune CONFIG --out TUNED.yaml [--budget-s S] [--seed K]
        [--generations G] [--popsize P] [--duration D]
    python3 -m quad_mrp_control.tune --resume TUNED.report.json --out TUNED.yaml [--generations G]

``CONFIG`` describes the vehicle (its ``vehicle:`` section: mass, inertia, arm, ci, rotor
and actuator limits, motor model and time constant), the job (``trajectory:``) and the
rig (``simulation:`` rates, latency, noise). Its ``controller:`` section, if any, is the
search's start (missing keys: Table 1's). The search (:mod:`quad_mrp_control.core.tuning`)
varies the position gains and levels, and the attitude loop's natural frequency, damping
and levels per axis group (roll and pitch, yaw). A candidate counts only when every
condition of the certifier holds with the readings that are bounds (``lambda_ddot:
complete``, ``iota: sound``), rotor sufficiency and the loop margins included; the
certified ones of a generation fly together on the batch engine (tracking from the
reference, recovery from upside down, random starts) and the best score wins.

Writes ``TUNED.yaml`` (the whole config with the chosen controller section, which
``controller_node``, ``scenario``, ``certify`` and the launcher take unchanged; its header
gives the figures it was chosen by), ``TUNED.report.json`` (every candidate: its
coordinates, certified or not and why, its score and figures) and ``TUNED.report.png``
(tracking error against the least delay margin of the certified candidates, the chosen
one marked). A progress bar with the best score goes to a terminal.

The search stops at ``--generations`` or when ``--budget-s`` has passed, whichever comes
first; with the same ``--seed`` and ``--generations`` (and a budget that does not bind)
it is repeatable bit for bit. When no candidate certifies it says which conditions bind
(the ones failing most often, and those of the least-violating candidate), writes the
report and no TUNED.yaml, and exits 1. Bad input (a config that does not load, a vehicle
that cannot hover, an unwritable ``--out``, a report that does not resume) exits 2 with one
line naming it.

SIGINT (a Ctrl-C, or a SIGINT to a search started with it ignored, as ``tune ... &`` in a
script starts it) and SIGTERM stop the search after the generations that finished (the
one in flight is dropped): it writes TUNED.yaml with the best certified candidate so far
(its header says PARTIAL, with the figures of the search, not flown again at the file's
rate), the report marked ``partial`` and its figure, and exits 130 (SIGINT) or 143
(SIGTERM). ``--resume REPORT`` continues a search from its report: the generations it
lists are asked of a new CMA-ES of the same seed and told their scores again, without
flying them, which puts it in the state the stopped one was in bit for bit; the search
then goes on to ``--generations`` (counted from its start) within a new ``--budget-s``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core.batch.campaign import SIGNAL_NAMES, Interrupted, signal_exit_code
from .core.batch.ensemble import RMS_TARGET
from .core.config import (
    KEYS,
    REQUIRED_KEYS,
    ConfigError,
    config_from_dict,
    params_file_text,
    read_params_file,
    ros_parameters,
)
from .core.law.certifier import certify
from .core.tuning import (
    ENSEMBLE_PLANTS,
    N_RANDOM,
    NAMES,
    REFUSED_SCORE,
    SPACE,
    best_of,
    candidate_config,
    evaluate_many,
    generations_of,
    point,
    resume_problem,
    sound,
    start_point,
)


def _bad(msg: str) -> int:
    print(f"tune: {msg}", file=sys.stderr)
    return 2


def load_vehicle(path) -> object:
    """The config of ``path`` with Table 1's values for every ``controller.*`` key it does
    not give (a vehicle description needs no controller section); ConfigError naming
    the key otherwise, or naming ``vehicle.rotor_thrust_max`` for a vehicle that cannot
    hover (Σ Ti,max ≤ m g)."""
    path = Path(path)
    try:
        params = dict(ros_parameters(read_params_file(path)))
    except ConfigError as e:
        raise ConfigError(e.key, e.value, e.rule, path) from None
    ctrl = dict(params.get("controller") or {})
    for name in REQUIRED_KEYS:
        sec, _, field = name.partition(".")
        if sec == "controller" and field not in ctrl:
            ctrl[field] = KEYS[name].default
    params["controller"] = ctrl
    try:
        cfg = config_from_dict(params, name=path.stem)
    except ConfigError as e:
        raise ConfigError(e.key, e.value, e.rule, path) from None
    v = cfg.vehicle
    if not sum(v.rotor_thrust_max) > v.mass * v.gravity:
        raise ConfigError(
            "vehicle.rotor_thrust_max",
            list(v.rotor_thrust_max),
            f"cannot hover: Σ Ti,max = {sum(v.rotor_thrust_max):g} N <= m g = {v.mass * v.gravity:g} N",
            path,
        )
    if not v.thrust_max > v.mass * v.gravity:
        raise ConfigError(
            "vehicle.thrust_max", v.thrust_max, f"cannot hover: <= m g = {v.mass * v.gravity:g} N", path
        )
    return cfg


def search_physics_rate(cfg) -> float:
    """The RK4 rate the search flies at: a whole multiple of the control rate, at least
    twice it and two steps per motor time constant (the final figures use the config's)."""
    s = cfg.simulation
    need = max(2.0 * s.control_rate, 2.0 / cfg.vehicle.rotor_time_constant)
    return min(s.physics_rate, s.control_rate * math.ceil(need / s.control_rate))


DEFAULTS = {"seed": 0, "popsize": 12, "duration": 30.0, "sigma0": 0.15}  # (a resumed search: its report's)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tune", description=__doc__.split("\n\n")[0])
    ap.add_argument("config", nargs="?", default=None,
                    help="parameter file: vehicle, trajectory, simulation (controller: the start); "
                         "with --resume, default the report's")  # fmt: skip
    ap.add_argument("--out", required=True, help="the tuned parameter file to write (TUNED.yaml)")
    ap.add_argument(
        "--budget-s", type=float, default=600.0, help="wall-time budget of this session, s (default 600)"
    )
    ap.add_argument("--seed", type=int, default=None, help="seed of the search and of the random starts (0)")
    ap.add_argument("--generations", type=int, default=10_000,
                    help="stop after this many generations, counted from the search's start")  # fmt: skip
    ap.add_argument("--popsize", type=int, default=None, help="candidates per generation (default 12)")
    ap.add_argument("--duration", type=float, default=None, help="flight of each candidate, s (default 30)")
    ap.add_argument("--sigma0", type=float, default=None,
                    help="the search's initial step in the unit cube (default 0.15; smaller stays "
                         "near the start, for a start inside a thin certified set)")  # fmt: skip
    ap.add_argument("--resume", metavar="REPORT", default=None,
                    help="continue the search of REPORT (TUNED.report.json of an interrupted or finished "
                         "search): same config, seed, popsize and duration")  # fmt: skip
    return ap


def _figure(records, chosen, path: Path) -> None:
    """The report's figure: left, the certified candidates' tracking RMS against their least
    delay margin; right, the same RMS against their family's worst (the ensemble, twice the
    latency): the spread between the point and the family. The chosen one starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cert = [r for r in records if r["certified"] and r["rms"] is not None and r["delay_margin"] is not None]
    fam = [r for r in cert if r.get("ensemble_rms_max") is not None]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    if cert:
        ax.scatter([1e3 * r["delay_margin"] for r in cert], [100 * r["rms"] for r in cert], s=12, c="0.5",
                   label=f"certified candidates ({len(cert)})")  # fmt: skip
    if fam:
        bx.scatter([100 * r["rms"] for r in fam], [100 * r["ensemble_rms_max"] for r in fam], s=12, c="0.5",
                   label=f"certified candidates ({len(fam)})")  # fmt: skip
        lo = min(min(100 * r["rms"] for r in fam), min(100 * r["ensemble_rms_max"] for r in fam))
        hi = max(max(100 * r["rms"] for r in fam), max(100 * r["ensemble_rms_max"] for r in fam))
        bx.plot([lo, hi], [lo, hi], c="0.8", lw=1, label="family = point")
    if chosen is not None and chosen.get("delay_margin") is not None and chosen.get("rms") is not None:
        ax.scatter([1e3 * chosen["delay_margin"]], [100 * chosen["rms"]], s=120, marker="*", c="C3",
                   label="chosen", zorder=3)  # fmt: skip
        if chosen.get("ensemble_rms_max") is not None:
            bx.scatter([100 * chosen["rms"]], [100 * chosen["ensemble_rms_max"]], s=120, marker="*", c="C3",
                       label="chosen", zorder=3)  # fmt: skip
    ax.set_xlabel("least delay margin of the loops [ms]")
    ax.set_ylabel("tracking RMS after the transient [cm]")
    bx.set_xlabel("tracking RMS on the model [cm]")
    bx.set_ylabel("worst of the family, twice the latency [cm]")
    for a, some in ((ax, cert), (bx, fam)):
        a.grid(True, alpha=0.3)
        if some:
            a.legend(loc="best", fontsize=9)
        else:
            a.text(0.5, 0.5, "no certified candidate", ha="center", va="center", transform=a.transAxes)
    if cert:
        ax.set_yscale("log")
    if fam and hi > 10 * lo > 0:  # log scales only where the figures span a decade
        bx.set_xscale("log")
        bx.set_yscale("log")
    ax.set_title(f"tune: {path.stem.removesuffix('.report')}", loc="left")
    bx.set_title("the point and the family", loc="left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass
class Search:
    """What a search did: every candidate's record (of the generations it finished), the
    generations finished, and the stop signal that ended it (None: it ran to its end)."""

    records: list = field(default_factory=list)
    generations: int = 0
    replayed: int = 0  # generations taken from --resume's report (told again, not flown)
    stopped_by: int | None = None


class ResumeError(ValueError):
    """The report's generations do not replay (another cma, another start)."""


def search_base(cfg):
    """The config every candidate of the search is made from (the MRP integral, the sound
    readings) and the RK4 rate it flies at."""
    c_eps = cfg.controller.c_eps if cfg.controller.c_eps > 0 else 0.5
    base = sound(cfg.with_(controller={"law": "mrp", "attitude_integral": "mrp", "c_eps": c_eps}))
    return base, search_physics_rate(base)


def search(cfg, args, progress=None, prior: list | None = None) -> Search:
    """Run the CMA-ES search up to ``args.generations`` generations (counted from its start)
    or ``args.budget_s`` s of this session. ``prior``: the records of a report to continue
    (its generations are asked and told again, not flown; ResumeError if they do not
    replay). SIGINT or SIGTERM (:class:`Interrupted`) stops it after the generations that
    finished; the one in flight is not kept."""
    import cma

    base, rate = search_base(cfg)
    x0 = start_point(base)
    es = cma.CMAEvolutionStrategy(
        x0.tolist(),
        float(args.sigma0),
        {"bounds": [0.0, 1.0], "seed": args.seed + 1, "popsize": args.popsize, "verbose": -9},
    )
    es.inject([x0.tolist()])  # the start is the first candidate (its own figures, if it certifies)
    out = Search()
    for g, (U, scores) in enumerate(generations_of(prior or [])):
        X = es.ask()
        if not np.array_equal(np.asarray(X, float), U):
            raise ResumeError(f"generation {g} does not replay (another cma version or start point?)")
        es.tell(X, scores)
    if prior:
        out.records = sorted(prior, key=lambda r: (r["generation"], r["index"]))
        out.generations = out.replayed = 1 + max(r["generation"] for r in prior)
    t0 = time.monotonic()
    best = best_of(out.records)
    try:
        while out.generations < args.generations and time.monotonic() - t0 < args.budget_s:
            gen = out.generations
            X = es.ask()
            cands, idx, found = [], [], []
            scores = [REFUSED_SCORE] * len(X)
            for i, x in enumerate(X):
                try:
                    cands.append(sound(candidate_config(base, x)))
                    idx.append(i)
                except ConfigError as e:  # a cross-key rule of the config: a candidate too far out
                    found.append({"generation": gen, "index": i, "u": [float(v) for v in x], "x": point(x),
                                  "certified": False, "score": None, "failing": [e.key], "rms": None,
                                  "delay_margin": None})  # fmt: skip
            evs = evaluate_many(base, cands, args.duration, args.seed, rate)
            for i, e in zip(idx, evs):
                scores[i] = e.score
                found.append({"generation": gen, "index": i, "u": [float(v) for v in X[i]], "x": point(X[i]),
                              **e.as_dict()})  # fmt: skip
            es.tell(X, scores)
            out.records = out.records + sorted(found, key=lambda r: r["index"])  # the generation, whole
            out.generations = gen + 1
            best = best_of(out.records)
            if progress is not None:
                progress(out, best, time.monotonic() - t0)
    except Interrupted as e:
        out.stopped_by = e.signum
    except KeyboardInterrupt:
        out.stopped_by = int(signal.SIGINT)
    return out


def _binding(records) -> dict:
    """Which conditions bind: how often each failed, and the least-violating candidate's."""
    counts = Counter(n for r in records if not r["certified"] for n in r.get("failing") or [])
    scored = [r for r in records if not r["certified"] and r.get("violation") is not None]
    least = min(scored, key=lambda r: r["violation"]) if scored else None
    return {"failing_counts": dict(counts.most_common()), "least_violating": least}


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


def _set_stop_signals(handler) -> dict:
    """Set SIGINT's and SIGTERM's handler (main thread only); their previous handlers."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def _num(v, spec: str, scale: float = 1.0) -> str:
    """A figure of a record (None where it was not finite)."""
    return "n/a" if v is None else format(scale * v, spec)


def _header(args, report: dict, figures: dict, c, partial: str | None, rate: float | None) -> str:
    """TUNED.yaml's header: where it comes from and the figures it was chosen by (``figures``
    an Evaluation's dict: the final one at the file's rate, or the search's at ``rate``)."""
    head = (f"tuned by quad_mrp_control.tune from {args.config} (seed {args.seed}, {report['candidates']} "
            f"candidates, {report['certified']} certified, {report['wall_s']:.0f} s)")  # fmt: skip
    if partial:
        head += f"\nPARTIAL: {partial}"
    where = (
        "" if rate is None else f" at the search's physics rate {rate:g} Hz (not flown again at the file's)"
    )
    f = figures
    return head + (
        f"\nscore {_num(f['score'], '.4g')}{where}: tracking RMS {_num(f['rms'], '.2f', 100)} cm after "
        f"{args.duration / 3:.0f} s, from upside down upright in {_num(f['t_recover'], '.2f')} s and on the "
        f"track (< 0.1 m) in {_num(f['t_converge'], '.1f')} s, worst final error of {N_RANDOM} random starts "
        f"{_num(f['worst_final'], '.2f', 100)} cm\n"
        f"over {ENSEMBLE_PLANTS} plants inside the declared uncertainty at twice the latency: tracking RMS "
        f"median {_num(f.get('ensemble_rms_median'), '.2f', 100)} cm, worst "
        f"{_num(f.get('ensemble_rms_max'), '.2f', 100)} cm; from upside down worst final error "
        f"{_num(f.get('ensemble_flipped_worst'), '.2f', 100)} cm; lost {f.get('ensemble_lost', 'n/a')}\n"
        f"least phase margin {_num(f['phase_margin'], '.1f')} deg, least delay margin "
        f"{_num(f['delay_margin'], '.1f', 1e3)} ms; certified with lambda_ddot {c.lambda_ddot}, iota {c.iota}"
    )


def _progress_of(args):
    """(the function a search calls after each generation, the tqdm bar or None): a bar
    with the best score on a terminal, elsewhere a line a generation."""
    from tqdm import tqdm

    if sys.stderr.isatty():
        bar = tqdm(total=args.budget_s, unit="s", desc="tune",
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s {postfix}")  # fmt: skip
    else:
        bar = None

    def update(res: Search, best, elapsed: float) -> None:
        shown = "none" if best is None else f"{best['score']:.4g}"
        if bar is not None:
            bar.update(min(elapsed, args.budget_s) - bar.n)
            bar.set_postfix(gen=res.generations, best=shown)
            return
        gen = [r for r in res.records if r["generation"] == res.generations - 1]
        print(f"tune: generation {res.generations} done: {len(gen)} candidates, "
              f"{sum(1 for r in gen if r['certified'])} certified; best score so far {shown}",
              file=sys.stderr, flush=True)  # fmt: skip

    return update, bar


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    # SIGINT and SIGTERM stop the search, which writes its best so far. SIGINT is set
    # explicitly: a search started in the background of a script inherits it ignored.
    previous = _set_stop_signals(_raise_interrupted)
    try:
        return _main(args)
    except Interrupted as e:  # before the search began
        print(f"tune: interrupted by {e} before the search began; nothing written", file=sys.stderr)
        return signal_exit_code(e.signum)
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def _main(args) -> int:
    prior_report = None
    if args.resume:
        try:
            prior_report = json.loads(Path(args.resume).read_text())
        except OSError as e:
            return _bad(f"--resume {args.resume}: cannot be read ({e.strerror})")
        except ValueError as e:
            return _bad(f"--resume {args.resume}: not a tune report (not JSON: {e})")
        saved = prior_report.get("resume") if isinstance(prior_report, dict) else None
        if not isinstance(saved, dict):
            return _bad(f"--resume {args.resume}: not a tune report (no 'resume' section)")
        for k in ("seed", "popsize", "duration", "sigma0"):
            if getattr(args, k) is None:
                setattr(args, k, saved.get(k))
        args.config = args.config or prior_report.get("config")
    for k, v in DEFAULTS.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
    if args.config is None:
        return _bad("give a CONFIG (or --resume REPORT)")
    if not args.budget_s > 0 or not math.isfinite(args.budget_s):
        return _bad(f"--budget-s = {args.budget_s!r}: must be > 0")
    if args.popsize < 2 or args.generations < 1 or not args.duration > 1.0:
        return _bad("--popsize must be >= 2, --generations >= 1 and --duration > 1 s")
    if not 0.0 < args.sigma0 <= 1.0:
        return _bad(f"--sigma0 = {args.sigma0!r}: must be in (0, 1]")
    try:
        cfg = load_vehicle(args.config)
    except ConfigError as e:
        return _bad(f"bad config: {e}")
    settings = {"seed": args.seed, "popsize": args.popsize, "duration": args.duration, "sigma0": args.sigma0,
                "config_sha256": hashlib.sha256(Path(args.config).read_bytes()).hexdigest(),
                "space": list(NAMES)}  # fmt: skip
    if prior_report is not None:
        problem = resume_problem(prior_report, settings)
        if problem:
            return _bad(f"--resume {args.resume}: {problem}")
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.with_name(out.name + ".probe")
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        return _bad(f"--out {out}: cannot be written ({e.strerror})")
    import cma

    t0 = time.monotonic()
    update, bar = _progress_of(args)
    try:
        res = search(cfg, args, update, prior=prior_report["records"] if prior_report else None)
    except ResumeError as e:
        return _bad(f"--resume {args.resume}: {e}")
    finally:
        if bar is not None:
            bar.close()
    stopped = res.stopped_by
    best = best_of(res.records)
    base, rate = search_base(cfg)
    tuned = sound(candidate_config(base, np.asarray(best["u"], float))) if best is not None else None
    final = None
    if tuned is not None and stopped is None:
        try:  # the chosen candidate's figures at the config's own physics rate
            final = evaluate_many(tuned, [tuned], args.duration, args.seed)[0]
        except Interrupted as e:
            stopped = e.signum
        except KeyboardInterrupt:
            stopped = int(signal.SIGINT)
    _set_stop_signals(signal.SIG_IGN)  # nothing stops the writing of what was found
    wall = time.monotonic() - t0 + (float(prior_report.get("wall_s") or 0.0) if prior_report else 0.0)
    records = res.records
    report_json, report_png = out.with_suffix(".report.json"), out.with_suffix(".report.png")
    ended = "complete" if stopped is None else SIGNAL_NAMES.get(stopped, f"signal {stopped}")
    report = {
        "config": str(args.config),
        "seed": args.seed,
        "budget_s": args.budget_s,
        "wall_s": wall,
        "partial": stopped is not None,
        "ended": ended,
        "generations": res.generations,
        "generations_asked": args.generations,
        "resumed_from": str(args.resume) if args.resume else None,
        "replayed_generations": res.replayed,
        "candidates": len(records),
        "certified": sum(1 for r in records if r["certified"]),
        "space": [{"name": c.name, "lo": c.lo, "hi": c.hi, "unit": c.unit} for c in SPACE],
        "resume": {**settings, "cma": cma.__version__},
    }
    partial = None
    if stopped is not None:
        partial = (f"interrupted by {ended} after {res.generations} of {args.generations} generations; "
                   f"continue with: tune --resume {report_json} --out {out}")  # fmt: skip
    chosen = None
    if best is not None and tuned is not None:
        cert = certify(tuned)
        chosen = {**best, "final": None if final is None else final.as_dict(), "certificate": cert.as_dict()}
        figures = best if final is None else final.as_dict()
        head = _header(args, report, figures, tuned.controller, partial, rate if final is None else None)
        out.write_text(params_file_text(tuned, head))
    report["chosen"] = chosen
    report["binding"] = _binding(records) if best is None else None
    report["records"] = records
    report_json.write_text(json.dumps(report, indent=1, default=_json_default))
    _figure(records, chosen, report_png)
    if stopped is not None:
        what = (f"wrote {out} (the best certified candidate so far, score {best['score']:.4g}) and "
                if best is not None else "no candidate certified so far; wrote ")  # fmt: skip
        print(f"tune: {partial.split(';')[0]}: {what}{report_json} (partial); continue with: tune --resume "
              f"{report_json} --out {out}", file=sys.stderr)  # fmt: skip
        return signal_exit_code(stopped)
    if best is None:
        b = report["binding"]
        top = ", ".join(f"{k} ({n})" for k, n in list(b["failing_counts"].items())[:5])
        least = b["least_violating"]
        print(f"tune: no candidate certified in {report['candidates']} ({wall:.0f} s); the conditions that "
              f"bind: {top}; the closest candidate fails {least['failing'] if least else '?'} "
              f"(report: {report_json})", file=sys.stderr)  # fmt: skip
        return 1
    assert chosen is not None
    print(f"tune: wrote {out} ({report['certified']} of {report['candidates']} candidates certified; "
          f"tracking RMS {_num(chosen['final']['rms'], '.2f', 100)} cm, recovery "
          f"{_num(chosen['final']['t_recover'], '.2f')} s), "
          f"{report_json} and {report_png}")  # fmt: skip
    worst = chosen["final"].get("ensemble_rms_max")
    if worst is None or worst > RMS_TARGET:
        print(f"tune: the family's worst member tracks at {_num(worst, '.2f', 100)} cm RMS, above "
              f"{100 * RMS_TARGET:g} cm: what the file declares is more than these rotors carry well; "
              f"measure it with: ensemble {out}", file=sys.stderr)  # fmt: skip
    return 0


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return str(x)


if __name__ == "__main__":
    sys.exit(main())
