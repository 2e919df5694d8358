"""Metrics of a flight: pure functions on arrays (numpy only; no rosbags, no rclpy).

The same functions serve a recorded bag, the core's in-memory log and the
launcher's live streams: each arrives as a
:class:`~quad_mrp_control.tools.analysis.series.Series` (duck-typed here:
``channels``, ``levels``, ``diagnostics``, ``latency`` ...). They are the one
implementation of a run's figures, with one key set: :func:`run_summary`
(``tracking``, ``margins``, ``hybrid_jumps``) is what the scenario CLI and the
launcher write to summary.json, and :func:`compute_metrics` (analyze's
metrics.json) holds the same blocks, its tracking ones at its top level:
``position_error_m`` {``rms``, ``max``, ``mean``, ``samples`` (after convergence),
``rms_whole_flight``, ``max_whole_flight``, ``mean_last_5s``, ``max_last_5s``},
``attitude_error_mrp`` (the same but ``rms_whole_flight``), ``yaw_error_deg``
{``rms``, ``max``, ``samples``, ``max_last_5s``}, ``attitude_error_angle_deg``,
``attitude_recovery`` and ``convergence`` (units in the block's name).

Definitions (all times are message stamps, s since the first odometry):

* position error ``p̃ = p − pd``: ``p`` from the ground truth when the bag
  has it, else from the odometry; ``pd`` from the reference, interpolated
  at the position's stamps (cubic Hermite with ṗd). Without a reference,
  the controller's own ``~/position_error`` (odometry − reference).
* attitude error ``‖ϑ̃‖``: the controller's MRP error ``~/mrp_error``; else
  the principal MRP of ``R_dᵀR`` from ``~/desired_attitude`` (``tan(angle/4)``).
* yaw error: ZYX yaw of the vehicle − yaw of ``Rr`` (the controller's ψd), wrapped to (−π, π].
* convergence time: the first time after which ‖p̃‖ stays below the
  threshold to the end of the record (``None`` if it ends above it).
* "after convergence": samples with ``t ≥`` the convergence time, or
  ``t ≥ after`` when ``after`` is given (``--after``).
* "last 5 s": samples with ``t ≥`` the signal's last time − 5 s.
* attitude recovery: the first time the angle of ``R_dᵀR`` is below 10°.
* margins: certified bound (40)/(60) or actuator limit minus the largest
  thrust / |torque| over the whole flight (negative: exceeded).
* command latency (``command_latency_ms``, ``source`` says whose): the
  simulator's own measurement when the bag has its ``/diagnostics``
  (``source: "simulator"``): wall time in sim_node from publishing the
  odometry of step k to receiving the command stamped k, the first such
  command while step k is pending (later ones are ``late_commands``); its
  p50/p99 come from a histogram of 10 µs bins, and the values are those of
  the last ``/diagnostics`` in the bag (``n``: commands answered by then).
  Without them (a real rig) the recorder's view below (``source: "recorder"``).
* the recorder's view (``recorder_latency_ms``): receive time at the
  recorder of the command stamped k − receive time there of the odometry
  stamped k (the latest re-send before it). It includes the recorder's own
  delivery and queueing (large in lockstep, where the loop runs faster than
  real time), so it is not the loop latency when the simulator's is there.
* odometry gaps: intervals between consecutive stamps above twice the
  nominal (median) interval.
"""

from __future__ import annotations

import math

import numpy as np

from ...core.law.rotation import rotation_angle_many, wrap_angle

LAST_S = 5.0  # s: the "last 5 s" of each error signal, to its last sample
ATTITUDE_RECOVERY_DEG = 10.0  # the attitude has recovered once R_dᵀR turns by less than this
#: the blocks of :func:`tracking_metrics`: summary.json's ``tracking`` (scenario CLI, launcher),
#: and the top level of analyze's metrics.json, by the same names
TRACKING_BLOCKS = (
    "convergence",
    "position_error_m",
    "attitude_error_mrp",
    "attitude_error_angle_deg",
    "attitude_recovery",
    "yaw_error_deg",
)


# -- small pure functions ------------------------------------------------------------------
def hermite(t, tk, yk, dyk=None, max_gap: float | None = None) -> np.ndarray:
    """Interpolate samples ``yk`` (n, ...) at times ``tk`` (increasing) to ``t``.

    Cubic Hermite with the derivatives ``dyk`` when given, else linear. NaN
    outside ``[tk[0], tk[-1]]`` and inside intervals longer than ``max_gap``.
    """
    t, tk = np.asarray(t, float), np.asarray(tk, float)
    yk = np.asarray(yk, float)
    shape = (len(t),) + yk.shape[1:]
    out = np.full(shape, np.nan)
    if len(tk) == 0 or len(t) == 0:
        return out
    if len(tk) == 1:
        out[t == tk[0]] = yk[0]
        return out
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
    h = tk[i + 1] - tk[i]
    s = (t - tk[i]) / h
    inside = (t >= tk[0]) & (t <= tk[-1])
    if max_gap is not None:
        inside &= h <= max_gap
    ex = (slice(None),) + (None,) * (yk.ndim - 1)
    s_, h_ = s[ex], h[ex]
    y0, y1 = yk[i], yk[i + 1]
    if dyk is None:
        val = y0 + s_ * (y1 - y0)
    else:
        dyk = np.asarray(dyk, float)
        d0, d1 = dyk[i], dyk[i + 1]
        s2, s3 = s_ * s_, s_ * s_ * s_
        val = (
            (2 * s3 - 3 * s2 + 1) * y0
            + (s3 - 2 * s2 + s_) * h_ * d0
            + (-2 * s3 + 3 * s2) * y1
            + (s3 - s2) * h_ * d1
        )
    out[inside] = val[inside]
    return out


def convergence_time(t, e, threshold: float):
    """First time after which ``e`` stays below ``threshold`` (None if the record ends above it)."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    ok = np.isfinite(e)
    t, e = t[ok], e[ok]
    if not len(t):
        return None
    above = np.nonzero(e >= threshold)[0]
    if not above.size:
        return float(t[0])
    j = above[-1] + 1
    return float(t[j]) if j < len(t) else None


def error_stats(x) -> dict:
    """RMS, max |x|, mean |x| and count of the finite samples."""
    x = np.asarray(x, float)
    x = np.abs(x[np.isfinite(x)])
    if not x.size:
        return {"rms": None, "max": None, "mean": None, "n": 0}
    return {
        "rms": float(np.sqrt(np.mean(x * x))),
        "max": float(np.max(x)),
        "mean": float(np.mean(x)),
        "n": int(x.size),
    }


SIMULATOR_LATENCY = (
    "measured by the simulator: wall time from its publishing odometry k to its "
    "receiving the command stamped k"
)
RECORDER_LATENCY = (
    "recorder's view: command k receive time − odometry k receive time at the recorder, "
    "which includes the recorder's own queueing (not the loop latency)"
)


def simulator_latency(sim: dict | None) -> dict | None:
    """The simulator's latency (ms) from its last ``/diagnostics`` values, or None when they
    lack it or report no answered command (sim_node sends −1 then)."""
    sim = sim or {}
    vals = [sim.get(k) for k in ("latency_ms_p50", "latency_ms_p99", "latency_ms_max")]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals):
        return None
    n = sim.get("answered")
    if min(vals) < 0 or n == 0:
        return None
    return {
        "p50": float(vals[0]),
        "p99": float(vals[1]),
        "max": float(vals[2]),
        "n": int(n) if isinstance(n, int) and not isinstance(n, bool) else None,
        "steps": sim.get("steps"),
    }


def latency_stats(lat_s) -> dict | None:
    if lat_s is None or len(lat_s) == 0:
        return None
    ms = np.asarray(lat_s, float) * 1e3
    return {
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
        "min": float(np.min(ms)),
        "n": int(ms.size),
    }


def interval_stats(t, nominal: float | None = None, max_gaps: int = 20) -> dict:
    """Rate and gaps of a stamp sequence (s): nominal = median interval unless given; the
    first ``max_gaps`` gaps (intervals > 2× nominal) are listed."""
    t = np.sort(np.asarray(t, float))
    if len(t) < 2:
        return {
            "messages": int(len(t)),
            "rate_hz": None,
            "nominal_interval_s": None,
            "max_interval_s": None,
            "max_interval_at_s": None,
            "gaps_over_2x_nominal": 0,
            "gaps": [],
        }
    dt = np.diff(t)
    nom = float(np.median(dt)) if nominal is None else float(nominal)
    k = int(np.argmax(dt))
    span = float(t[-1] - t[0])
    big = np.nonzero(dt > 2.0 * nom)[0]
    return {
        "messages": int(len(t)),
        "rate_hz": (len(t) - 1) / span if span > 0 else None,
        "nominal_interval_s": nom,
        "max_interval_s": float(dt[k]),
        "max_interval_at_s": float(t[k]),
        "gaps_over_2x_nominal": int(big.size),
        "gaps": [{"after_s": float(t[j]), "interval_s": float(dt[j])} for j in big[:max_gaps]],
    }


def match_nearest(t_query, t_src, tol: float) -> np.ndarray:
    """Index into ``t_src`` (increasing) of the sample nearest each query, −1 if farther than ``tol``."""
    tq, ts = np.asarray(t_query, float), np.asarray(t_src, float)
    if not len(ts):
        return np.full(len(tq), -1)
    j = np.clip(np.searchsorted(ts, tq), 0, len(ts) - 1)
    jl = np.clip(j - 1, 0, len(ts) - 1)
    pick = np.where(np.abs(tq - ts[jl]) <= np.abs(tq - ts[j]), jl, j)
    return np.where(np.abs(tq - ts[pick]) <= tol, pick, -1)


def margins(values, bound) -> dict | None:
    """Bound minus the largest |value| per column (values (n,) or (n,k))."""
    if values is None or bound is None or len(values) == 0:
        return None
    v = np.abs(np.asarray(values, float))
    mx = np.nanmax(v, axis=0)
    b = np.asarray(bound, float)
    m = b - mx
    return {
        "max_abs": mx.tolist() if m.ndim else float(mx),
        "bound": b.tolist() if b.ndim else float(b),
        "margin": m.tolist() if m.ndim else float(m),
        "min_margin": float(np.min(m)),
    }


# -- the shared derived signals ----------------------------------------------------------------
def _median_dt(t) -> float:
    d = np.diff(np.asarray(t, float))
    d = d[d > 0]
    return float(np.median(d)) if d.size else 0.0


def derived(series) -> dict:
    """The error signals the metrics and the figures share (see the module docstring)."""
    out: dict = {"notes": []}
    att_name, att = series.attitude_channel()
    out["attitude_source"] = {"truth": "ground truth", "odom": "odometry"}.get(att_name)
    out["position"] = (att.t, att["p"]) if att is not None else None
    ref = series.channels.get("reference") if series.has("reference") else None
    out["reference"] = ref
    # position error
    pe = None
    if att is not None and ref is not None and len(ref) >= 2:
        gap = 10.0 * max(_median_dt(ref.t), 1e-9)
        pd = hermite(att.t, ref.t, ref["p"], ref["v"], max_gap=gap)
        e = att["p"] - pd
        ok = np.all(np.isfinite(e), axis=1)
        if ok.any():
            pe = {
                "t": att.t[ok],
                "vec": e[ok],
                "norm": np.linalg.norm(e[ok], axis=1),
                "source": f"{out['attitude_source']} − reference",
            }
            if not ok.all():
                out["notes"].append(f"{int((~ok).sum())} position samples outside the reference's span")
    if pe is None and series.has("position_error"):
        c = series.channels["position_error"]
        pe = {
            "t": c.t,
            "vec": c["value"],
            "norm": np.linalg.norm(c["value"], axis=1),
            "source": "controller ~/position_error (odometry − reference)",
        }
    out["position_error"] = pe
    # attitude (MRP) error
    th = None
    if series.has("mrp_error"):
        c = series.channels["mrp_error"]
        th = {
            "t": c.t,
            "vec": c["value"],
            "norm": np.linalg.norm(c["value"], axis=1),
            "source": "controller ~/mrp_error",
        }
    ang = None
    if att is not None and series.has("desired_attitude"):
        d = series.channels["desired_attitude"]
        j = match_nearest(d.t, att.t, tol=0.5 * max(_median_dt(att.t), 1e-6))
        ok = j >= 0
        if ok.any():
            Rerr = np.einsum("nji,njk->nik", d["R"][ok], att["R"][j[ok]])
            a = rotation_angle_many(Rerr)
            ang = {"t": d.t[ok], "angle": a, "source": f"R_dᵀR, R from the {out['attitude_source']}"}
            if th is None:
                th = {
                    "t": d.t[ok],
                    "vec": None,
                    "norm": np.tan(a / 4.0),
                    "source": f"principal MRP of R_dᵀR ({out['attitude_source']})",
                }
    out["mrp_error"] = th
    out["attitude_angle_error"] = ang
    # yaw
    ye = None
    if att is not None and ref is not None and len(ref) >= 2:
        gap = 10.0 * max(_median_dt(ref.t), 1e-9)
        psi_d = hermite(att.t, ref.t, ref["yaw"], ref["yaw_rate"], max_gap=gap)
        e = wrap_angle(att["rpy"][:, 2] - psi_d)
        ok = np.isfinite(e)
        if ok.any():
            ye = {"t": att.t[ok], "err": e[ok], "yaw_d": psi_d[ok]}
    out["yaw_error"] = ye
    return out


def _after(d: dict | None, key: str, t_start):
    if d is None or t_start is None:
        return None
    m = d["t"] >= t_start - 1e-9
    return d[key][m]


def _clean(x):
    """JSON-safe: numpy scalars and arrays to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _last(d: dict, key: str) -> np.ndarray:
    """``d[key]`` over the last :data:`LAST_S` s of ``d["t"]``."""
    return d[key][d["t"] >= d["t"][-1] - LAST_S]


def _stats_block(st: dict) -> dict:
    return {"rms": st["rms"], "max": st["max"], "mean": st["mean"], "samples": st["n"]}


def tracking_metrics(d: dict, converge_threshold: float = 0.1, after: float | None = None) -> dict:
    """The tracking figures of a flight from its :func:`derived` signals: the blocks of
    :data:`TRACKING_BLOCKS` (``None`` for a signal the flight lacks).

    ``rms``/``max``/``mean``/``samples``: after convergence (or ``after``); ``*_whole_flight``:
    every sample; ``*_last_5s``: the last :data:`LAST_S` s of the signal. Units in the block's
    name (m, MRP, deg); times in s.
    """
    pe, th, ye, ang = d["position_error"], d["mrp_error"], d["yaw_error"], d["attitude_angle_error"]
    t_conv = convergence_time(pe["t"], pe["norm"], converge_threshold) if pe else None
    t_start = float(after) if after is not None else t_conv
    out: dict = {
        "convergence": {
            "threshold_m": float(converge_threshold),
            "time_s": t_conv,
            "window_start_s": t_start,
            "window_from": "--after" if after is not None else "convergence time",
        }
    }

    def after_stats(sig, key, deg=False):
        if t_start is None:
            return error_stats([])
        x = _after(sig, key, t_start)
        return error_stats(np.degrees(x) if deg else x)

    if pe is not None:
        n = pe["norm"]
        out["position_error_m"] = dict(
            _stats_block(after_stats(pe, "norm")),
            rms_whole_flight=float(np.sqrt(np.mean(n * n))),
            max_whole_flight=float(np.max(n)),
            mean_last_5s=float(np.mean(_last(pe, "norm"))),
            max_last_5s=float(np.max(_last(pe, "norm"))),
        )
    else:
        out["position_error_m"] = None
    if th is not None:
        out["attitude_error_mrp"] = dict(
            _stats_block(after_stats(th, "norm")),
            max_whole_flight=float(np.max(th["norm"])),
            mean_last_5s=float(np.mean(_last(th, "norm"))),
            max_last_5s=float(np.max(_last(th, "norm"))),
        )
    else:
        out["attitude_error_mrp"] = None
    if ang is not None and t_start is not None:
        st = error_stats(np.degrees(_after(ang, "angle", t_start)))
        out["attitude_error_angle_deg"] = {"rms": st["rms"], "max": st["max"]}
    else:
        out["attitude_error_angle_deg"] = None
    if ang is not None:
        below = np.nonzero(ang["angle"] < math.radians(ATTITUDE_RECOVERY_DEG))[0]
        out["attitude_recovery"] = {
            "threshold_deg": ATTITUDE_RECOVERY_DEG,
            "time_s": float(ang["t"][below[0]]) if below.size else None,
            "initial_error_deg": float(np.degrees(ang["angle"][0])),
        }
    else:
        out["attitude_recovery"] = None
    if ye is not None:
        st = after_stats(ye, "err", deg=True)
        out["yaw_error_deg"] = {
            "rms": st["rms"],
            "max": st["max"],
            "samples": st["n"],
            "max_last_5s": float(np.degrees(np.max(np.abs(_last(ye, "err"))))),
        }
    else:
        out["yaw_error_deg"] = None
    return out


def margin_metrics(series) -> dict | None:
    """The commands against the certified bounds (40)/(60) and the actuator limits of
    ``series.levels``: maxima, :func:`margins`, whether every command was within the certified
    bounds and finite. None without commands."""
    lv = series.levels or {}
    mg: dict = {}
    if series.has("wrench"):
        w = series.channels["wrench"]
        T, tau = np.asarray(w["thrust"], float), np.asarray(w["torque"], float)
        mg["thrust_max_N"], mg["thrust_min_N"] = float(np.max(T)), float(np.min(T))
        mg["torque_max_abs_Nm"] = np.max(np.abs(tau), axis=0).tolist()
        mg["thrust_certified"] = margins(T, lv.get("thrust_bound"))
        mg["torque_certified"] = margins(tau, lv.get("torque_bound"))
        mg["thrust_actuator"] = margins(T, lv.get("thrust_limit"))
        mg["torque_actuator"] = margins(tau, lv.get("torque_limit"))
        if lv.get("thrust_bound") is not None and lv.get("torque_bound") is not None:
            mg["within_certified_bounds"] = bool(
                np.all(T < lv["thrust_bound"]) and np.all(np.abs(tau) <= np.asarray(lv["torque_bound"]))
            )
        mg["all_finite"] = bool(np.all(np.isfinite(T)) and np.all(np.isfinite(tau)))
    if series.has("rotors") and lv.get("rotor_limit") is not None:
        mg["rotor_actuator"] = margins(series.channels["rotors"]["thrust"], lv["rotor_limit"])
    return mg or None


def hybrid_jumps(series) -> tuple[int | None, str | None]:
    """(the controller's hybrid jumps, where from: ``~/jumps`` or ``/diagnostics``)."""
    ctrl = (series.diagnostics or {}).get("controller", {})
    if series.has("jumps"):
        return int(np.max(series.channels["jumps"]["value"])), "~/jumps"
    if "hybrid_jumps" in ctrl:
        return ctrl["hybrid_jumps"], "/diagnostics"
    return None, None


def run_summary(
    series, converge_threshold: float = 0.1, after: float | None = None, d: dict | None = None
) -> dict:
    """The figures every summary of a run reports, by one key set: ``tracking``
    (:func:`tracking_metrics`), ``margins`` (:func:`margin_metrics`) and ``hybrid_jumps``.
    The scenario CLI and the launcher write them to summary.json; analyze's metrics.json
    holds the same blocks (:func:`compute_metrics`, the tracking blocks at its top level)."""
    d = derived(series) if d is None else d
    return _clean(
        {
            "tracking": tracking_metrics(d, converge_threshold, after),
            "margins": margin_metrics(series),
            "hybrid_jumps": hybrid_jumps(series)[0],
        }
    )


def flip_phases(flip_times, t_end: float) -> list[tuple[str, float, float]]:
    """Named intervals ``(name, t0, t1)`` of a flight between its flips: ``start``, then
    ``after_flip_1`` ... (flips at or after ``t_end`` do not count); the last ends at ``t_end``."""
    edges, names = [0.0], []
    for i, tf in enumerate(sorted(flip_times)):
        if tf < t_end:
            names.append("start" if i == 0 else f"after_flip_{i}")
            edges.append(float(tf))
    names.append("start" if not names else f"after_flip_{len(names)}")
    edges.append(float(t_end) + 1e-9)
    return list(zip(names, edges[:-1], edges[1:]))


def mode_at(modes, t) -> np.ndarray | None:
    """The controller's mode at each time ``t`` from its changes ``[(t, mode)]`` (the first
    before the first change); None without any."""
    if not modes:
        return None
    tm = np.array([float(x[0]) for x in modes])
    i = np.clip(np.searchsorted(tm, np.asarray(t, float), side="right") - 1, 0, len(tm) - 1)
    return np.asarray([x[1] for x in modes], dtype=object)[i]


def phase_metrics(series, d: dict, phases) -> dict:
    """Per phase ``(name, t0, t1)`` (e.g. :func:`flip_phases`): the errors while the controller
    tracks (its flips left out): ``position_error_m``, ``attitude_error_mrp`` and
    ``yaw_error_deg``, each rms, max, mean and samples (None for a signal the flight lacks)."""
    end = series_end(series)
    signals = []
    for block, sig, key, deg in (
        ("position_error_m", d["position_error"], "norm", False),
        ("attitude_error_mrp", d["mrp_error"], "norm", False),
        ("yaw_error_deg", d["yaw_error"], "err", True),
    ):
        if sig is not None:
            mode = mode_at(series.modes, sig["t"])
            x = np.degrees(sig[key]) if deg else sig[key]
            signals.append(
                (block, sig["t"], x, np.ones(len(x), bool) if mode is None else mode == "tracking")
            )
        else:
            signals.append((block, None, None, None))
    out = {}
    for name, a, b in phases:
        ph: dict = {"t0_s": float(a), "t1_s": float(b) if end is None else min(float(b), end)}
        for block, t, x, tracking in signals:
            ph[block] = None if t is None else _stats_block(error_stats(x[(t >= a) & (t < b) & tracking]))
        out[name] = ph
    return _clean(out)


def series_end(series) -> float | None:
    """The last time of the flight's attitude source (ground truth, else odometry), s."""
    _, att = series.attitude_channel()
    return float(att.t[-1]) if att is not None and len(att) else None


def compute_metrics(
    series, converge_threshold: float = 0.1, after: float | None = None, d: dict | None = None
) -> dict:
    """Every metric of one flight as a JSON-ready dict (see the module docstring); the blocks
    of :func:`run_summary` under the same names (its ``tracking`` ones at the top level)."""
    d = derived(series) if d is None else d
    att_name, att = series.attitude_channel()
    pe, th = d["position_error"], d["mrp_error"]
    out: dict = {
        "label": series.label,
        "source": series.source,
        "run_dir": getattr(series, "run_dir", None),
        "namespace": series.namespace or "/",
        "duration_s": float(att.t[-1] - att.t[0]) if att is not None and len(att) else None,
        "position_error_source": pe["source"] if pe else None,
        "attitude_error_source": th["source"] if th else None,
        "attitude_source": d["attitude_source"],
        "levels_source": series.levels_source,
    }
    out.update(tracking_metrics(d, converge_threshold, after))
    notes_metrics = []
    if out["convergence"]["window_start_s"] is None and pe is not None:
        notes_metrics.append(
            f"‖p̃‖ does not stay below {converge_threshold} m: no after-convergence statistics "
            "(raise --converge-threshold or give --after)"
        )
    out["margins"] = margin_metrics(series)
    out["hybrid_jumps"], out["hybrid_jumps_source"] = hybrid_jumps(series)
    if series.has("mrp_set"):
        out["mrp_set_changes"] = int(np.sum(np.diff(series.channels["mrp_set"]["value"]) != 0))
    ctrl = (series.diagnostics or {}).get("controller", {})
    # timing: the simulator's latency when the bag has it, the recorder's view in any case
    sim = (series.diagnostics or {}).get("simulator", {})
    rec = latency_stats(series.latency)
    notes = []
    if rec is not None:
        rec["unmatched_commands"] = int(series.latency_unmatched)
        neg = int(np.sum(np.asarray(series.latency) < 0))
        rec["negative"] = neg
        rec["measured"] = RECORDER_LATENCY
        if neg:
            notes.append(
                f"{neg} commands were received by the recorder before the odometry they answer "
                "(delivery order differs per topic): the recorder's view of the latency is "
                "not the controller's"
            )
    sim_lat = simulator_latency(sim)
    if sim_lat is not None:
        lat = dict(sim_lat, source="simulator", measured=SIMULATOR_LATENCY)
    elif rec is not None:
        lat = dict(rec, source="recorder")
        if sim:
            notes.append(
                "the simulator's diagnostics report no command latency: the command latency "
                "is the recorder's view"
            )
    else:
        lat = None
    out["command_latency_ms"] = lat
    out["recorder_latency_ms"] = rec
    od_name = "odom" if series.has("odom") else att_name
    od = series.channels.get(od_name)
    out["odometry"] = interval_stats(od.t) if od is not None else None
    if out["odometry"] is not None:
        out["odometry"]["topic"] = od_name
        out["odometry"]["duplicate_stamps"] = int(series.odom_duplicates)
        if series.odom_receive_t is not None and len(series.odom_receive_t) > 1:
            out["odometry"]["max_receive_interval_s"] = float(np.max(np.diff(np.sort(series.odom_receive_t))))
    # diagnostics
    if ctrl:
        out["rejected"] = {
            "total": ctrl.get("rejected_total"),
            "by_field": {k[len("rejected.") :]: v for k, v in ctrl.items() if k.startswith("rejected.")},
        }
        out["controller"] = {
            k: ctrl[k]
            for k in (
                "mode",
                "certified",
                "flips",
                "hybrid_jumps",
                "compute_ms_p50",
                "compute_ms_max",
                "duplicates",
                "odometry_rate_hz",
                "commands_published",
                "odometry_received",
                "odometry_lost",
                "late_odometry",
                "late_odometry_max_s",
            )
            if k in ctrl
        }
        out["controller"]["worst_level"] = ctrl.get("_level_max")
        lost, got = ctrl.get("odometry_lost"), ctrl.get("odometry_received")
        if isinstance(lost, int) and lost > 0:
            share = f" ({100 * lost / (lost + got):.2f} %)" if isinstance(got, int) and lost + got else ""
            notes.append(f"the controller never saw {lost} odometry messages{share} (gaps in their stamps)")
        late = ctrl.get("late_odometry")
        if isinstance(late, int) and late > 0:
            notes.append(
                f"the controller took {late} odometry messages later than its odom_timeout "
                f"(the oldest {ctrl.get('late_odometry_max_s', float('nan')):.3f} s after its stamp)"
            )
    else:
        out["rejected"] = None
        out["controller"] = None
    out["simulator"] = {
        k: sim[k]
        for k in (
            "latency_ms_p50",
            "latency_ms_p99",
            "latency_ms_max",
            "answered",
            "missed_cycles",
            "late_commands",
            "lockstep_timeouts",
            "rejected_commands",
            "real_time_factor",
            "steps",
        )
        if k in sim
    } or None
    out["modes"] = [{"t_s": t, "mode": m} for t, m in series.modes]
    out["messages_per_topic"] = dict(series.topic_counts)
    out["missing_topics"] = list(series.missing_topics)
    if out["odometry"] and out["odometry"]["gaps_over_2x_nominal"]:
        g = out["odometry"]["gaps"][0]
        notes.append(
            f"odometry has {out['odometry']['gaps_over_2x_nominal']} gaps over twice the nominal "
            f"interval (first after t = {g['after_s']:.3f} s: {g['interval_s'] * 1e3:.0f} ms)"
        )
    out["notes"] = list(series.notes) + d["notes"] + notes_metrics + notes
    return _clean(out)
