"""An ensemble of plants inside a vehicle's declared uncertainty, flown on the batch engine.

A vehicle file declares how far the real vehicle may be from its model
(``vehicle.mass_uncertainty``, ``vehicle.inertia_uncertainty``,
``vehicle.parasitic_drag_max``, ``vehicle.rotor_drag_max``, ``vehicle.wind_max``;
the certifier's ``robust_*`` conditions, ``core/law/robust.py``). The certificate
bounds the commands; whether the gains keep each of those vehicles on track is
measured here: :func:`draw_plants` draws plants (``sim/plant.py``) inside the
declaration, :func:`fly_ensemble` flies them all from the config's start on the
batch engine with the law of the model, and reports per plant the tracking RMS over
the last ``window`` s, whether it was lost, its largest commands against the
certified bounds and whether any rotor command was clipped.

The draws, from ``numpy.random.default_rng(seed)`` in a fixed order per plant:
mass factor ``U(1 - u, 1 + u)``; inertia factor per body axis ``U(1 - uJ, 1 + uJ)``;
each parasitic drag coefficient ``U(0, max)`` and the rotor drag ``U(0, max)``; the
motor time constant factor ``U(1 - s, 1 + s)`` (``lag_spread``, the declared lag
being a datasheet figure); the mean wind horizontal, in a uniform direction, of speed
``U(0, (1 - 3 GUST_FRACTION) wmax)``, with a gust of ``σ = GUST_FRACTION wmax`` per
horizontal axis (mean and 3σ within ``wind_max``, as the certifier reads it) and a
gust seed of its own. The law, the latency and the rest are the config's.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..law.certifier import certify
from ..sim.plant import Plant, has_drag
from .closed_loop import simulate_batch, start_of_configs

GUST_FRACTION = 0.1  # gust σ per horizontal axis over wind_max
LOST_ERROR = 1.0  # m: a plant whose error over the window exceeds this (or is not finite) is lost
WINDOW_S = 10.0  # s: the tracking RMS is taken over the last this much of a flight
RMS_TARGET = 0.05  # m: the 95th percentile a family must meet (ensemble --rms-max)


def window_errors(t, p_err, window: float = WINDOW_S):
    """‖p̃‖ over the last ``window`` s of a flight, its first sample included: ``t`` (K,),
    ``p_err`` (K, 3) or (K, n, 3) -> (k,) or (k, n)."""
    t = np.asarray(t)
    last = t >= t[-1] - window - 1e-9
    return np.linalg.norm(np.asarray(p_err)[last], axis=-1)


def rms(err):
    """The RMS over the first axis (samples) of :func:`window_errors`, m."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.sqrt(np.mean(err**2, axis=0))


def draw_plants(cfg, n: int, seed: int = 0, lag_spread: float = 0.5) -> list[Plant]:
    """``n`` plants inside ``cfg.vehicle``'s declared uncertainty (module docstring)."""
    if int(n) < 1:
        raise ValueError(f"n must be >= 1, got {n!r}")
    if not 0.0 <= lag_spread < 1.0:
        raise ValueError(f"lag_spread must be in [0, 1), got {lag_spread!r}")
    v = cfg.vehicle
    base = Plant.of(cfg)
    rng = np.random.default_rng(seed)
    u, uj = v.mass_uncertainty, v.inertia_uncertainty
    out = []
    for i in range(int(n)):
        fm = rng.uniform(1 - u, 1 + u)
        fj = rng.uniform(1 - uj, 1 + uj, 3)
        cd = rng.uniform(0.0, 1.0, 3) * np.asarray(v.parasitic_drag_max, float)
        kr = rng.uniform(0.0, 1.0) * v.rotor_drag_max
        fl = rng.uniform(1 - lag_spread, 1 + lag_spread)
        heading = rng.uniform(0.0, 2 * math.pi)
        speed = rng.uniform(0.0, 1.0) * (1 - 3 * GUST_FRACTION) * v.wind_max
        gust_seed = int(rng.integers(0, 2**31 - 1))
        sigma = GUST_FRACTION * v.wind_max
        aero = has_drag(cd, kr)
        out.append(
            replace(
                base,
                mass=v.mass * fm,
                inertia=tuple(float(j * f) for j, f in zip(v.inertia, fj)),
                rotor_time_constant=base.rotor_time_constant * fl,
                parasitic_drag=tuple(float(c) for c in cd),
                rotor_drag=float(kr),
                wind=(speed * math.cos(heading), speed * math.sin(heading), 0.0) if aero else (0.0, 0.0, 0.0),
                gust_intensity=(sigma, sigma, 0.0) if aero else (0.0, 0.0, 0.0),
                gust_seed=gust_seed + i,
            )
        )
    return out


def fly_ensemble(cfg, plants, duration: float | None = None, window: float = WINDOW_S) -> dict:
    """Fly ``plants`` from ``cfg``'s start (vehicle i with noise seed ``simulation.seed + i``)
    for ``duration`` s (default ``simulation.duration``); per plant (arrays of n):
    ``rms`` (m, ‖p̃‖ over the last ``window`` s), ``lost``, ``thrust_max`` (N),
    ``torque_max`` (n, 3) N m, ``clipped_steps`` (control steps with a rotor command
    outside ``[0, Ti,max]`` before the clip); and ``thrust_bound``, ``torque_bound`` (the
    certificate's (40), (60))."""
    n = len(plants)
    start = start_of_configs([cfg] * n)  # the config's start, with a noise seed each
    start = replace(start, seeds=start.seeds + np.arange(n, dtype=start.seeds.dtype))
    log = simulate_batch(
        cfg,
        start,
        duration,
        fields=("p_err", "thrust", "torque", "rotor_saturated"),
        plants=list(plants),
    )
    t = log["t"]
    err = window_errors(t, log["p_err"], window)  # (K, n)
    finite = np.all(np.isfinite(log["p_err"]), axis=(0, 2))
    lost = ~finite | ~(np.max(err, axis=0) <= LOST_ERROR)
    cert = certify(cfg)
    return {
        "t_end": float(t[-1]),
        "window": float(window),
        "rms": rms(err),
        "lost": lost,
        "thrust_max": np.max(log["thrust"], axis=0),
        "torque_max": np.max(np.abs(log["torque"]), axis=0),
        "clipped_steps": np.sum(log["rotor_saturated"], axis=0),
        "thrust_bound": float(cert.thrust_max),
        "torque_bound": tuple(float(b) for b in cert.torque_max),
    }


def summary(result: dict, rms_max: float = RMS_TARGET) -> dict:
    """The figures of one ensemble: RMS percentiles (m), plants lost, commands past the
    certified bounds, plants with a clipped rotor command, and ``meets`` (p95 RMS at most
    ``rms_max``, none lost, none past the bounds, none clipped)."""
    rms_m, lost = result["rms"], result["lost"]
    kept = rms_m[~lost]
    past = (result["thrust_max"] > result["thrust_bound"]) | np.any(
        result["torque_max"] > np.asarray(result["torque_bound"]), axis=1
    )
    clipped = result["clipped_steps"] > 0

    def pct(q):
        return float(np.percentile(kept, q)) if kept.size else math.nan

    out = {
        "plants": int(rms_m.size),
        "rms_p50_m": pct(50),
        "rms_p95_m": pct(95),
        "rms_max_m": float(np.max(kept)) if kept.size else math.nan,
        "lost": int(np.sum(lost)),
        "past_certified_bounds": int(np.sum(past)),
        "clipped_plants": int(np.sum(clipped)),
        "rms_max_allowed_m": float(rms_max),
    }
    out["meets"] = bool(
        out["lost"] == 0
        and out["past_certified_bounds"] == 0
        and out["clipped_plants"] == 0
        and out["rms_p95_m"] <= rms_max
    )
    return out
