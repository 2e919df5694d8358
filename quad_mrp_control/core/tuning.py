"""Gain search for a vehicle, without ROS: the search space, a candidate's config, its score.

The tuner (:mod:`quad_mrp_control.tune`) drives an optimiser over a point ``x`` of the
unit cube; this module turns ``x`` into the ``controller`` section of a config
(:func:`candidate_config`), and scores a config (:func:`score`): certified (every
condition of :func:`~quad_mrp_control.core.law.certifier.certify` with the sound
readings, margins included) and then flown on the batch engine.

Search space (:data:`SPACE`), each coordinate log-uniform between its bounds:

- the position loop in its own units: ``k_p``, ``k_v``, ``k_zeta`` (1/s), ``M_p`` (m/s),
  ``M_v`` as ``M_p (1 + r_v)``, ``M_zeta`` (m/s²);
- the attitude loop per axis group (roll and pitch together, yaw apart) in the terms
  of its linear region, which do not depend on the vehicle's size: the natural frequency
  ``ωn`` (rad/s) and damping ratio ``ζ`` of ``J θ̈ = −(kϑ/16) θ − kω θ̇`` (about hover
  ``T(0)ᵀ = I/4`` and ``ϑ̃ ≈ θ/4``, so ``kϑ = 16 J ωn²``, ``kω = 2 ζ ωn J``), and the
  levels ``Mϑ, Mω, Mϵ`` as fractions of the axis' actuator torque limit ``τi,max``;
- the attitude integral is the MRP one (``attitude_integral: mrp``) with its weight
  ``c_eps``: the paper's rate integral has a growing mode in the linearised loop (it
  integrates the nominal ωd), which with gentle position gains ratchets σϵ to its level
  and holds the vehicle off the track; a candidate with such a mode is not accepted.

``k_eps`` and the assumptions of the certificate (``b_Mp``, ``d_Mtheta``, the envelope)
are the start config's: they describe the job and the vehicle, not the law's tuning.

Score (lower is better), of one config:

- not certified: ``UNCERTIFIED + Σ violation`` over the failing conditions, each
  ``(lhs − rhs)/|rhs|`` (so that the optimiser is drawn towards the certified set);
- certified: fly :data:`N_RANDOM` + 2 vehicles for ``duration`` s on the job's
  trajectory with the rig's motor model, latency and noise: one from the reference
  (tracking: RMS of ‖p̃‖ after ``duration/3``), one upside down (roll 180°, at the
  reference's position: the attitude recovery time, until the error stays below 10°,
  and ‖p̃‖ at the end: the fall while it rights itself, and the climb back), and random
  starts (:func:`~quad_mrp_control.core.batch.campaign.initial_condition` with seeds
  ``seed..``): the worst final ‖p̃‖. ``score = d(rms) + RECOVERY_WEIGHT · t_recover +
  d(final_flipped) + d(worst_final) + LOST · lost + d(ensemble_rms_max) + LOST ·
  ensemble_lost`` where :func:`distance_cost` ``d`` is a distance up to 1 m and grows as
  its logarithm beyond (so that a shorter fall still scores better when none is back on
  the track), and ``lost`` counts the starts that end more than :data:`LOST_M` off the
  track, or not finite;
- the family, not the point: :data:`ENSEMBLE_PLANTS` plants drawn inside the vehicle's
  declared uncertainty (:func:`~quad_mrp_control.core.batch.ensemble.draw_plants`: mass,
  inertia, drag, wind, the motor lag ±50 %; the same plants for every candidate of a
  search, from its seed) fly with twice the rig's latency from the reference and upside
  down: ``ensemble_rms_max`` is the worst member's RMS after ``duration/3`` from the
  reference, ``ensemble_flipped_worst`` the worst final ‖p̃‖ from upside down (the tail of
  the family, ``+ d(ensemble_flipped_worst)`` in the score), ``ensemble_lost`` the
  members lost, of both starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .batch.campaign import HARD_CASES, initial_condition
from .batch.closed_loop import simulate_batch, start_of_campaign
from .batch.ensemble import draw_plants
from .law.certifier import certify, least_thrust
from .law.readings import sound as sound  # the readings the tuner certifies with (tuning.sound)
from .law.rotation import exp_so3
from .law.saturation import per_axis

UNCERTIFIED = 1.0e3  # the score of an uncertified candidate, before its violations
LOST = 1.0  # added for each start that does not end on the track
LOST_M = 1.0  # m: a start this far from the track at the end did not recover
CONVERGED_M = 0.1  # m: back on the track (t_converge)
RECOVERY_WEIGHT = 0.1  # m per s of recovery time
N_RANDOM = 6  # random starts per candidate
ENSEMBLE_PLANTS = 4  # plants inside the declared uncertainty per candidate, from the reference
ENSEMBLE_SEED = 1000  # the plants' seed: the search's seed plus this
THRUST_MIN_MARGIN = 1.02  # controller.thrust_min of a candidate: this times the least thrust


@dataclass(frozen=True)
class Coordinate:
    name: str
    lo: float
    hi: float
    unit: str = ""

    def value(self, u: float) -> float:
        """The coordinate at ``u`` in [0, 1] (clipped), log-uniform between lo and hi."""
        u = min(max(float(u), 0.0), 1.0)
        return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))

    def unit_of(self, value: float) -> float:
        """The inverse of :meth:`value` (clipped to [0, 1])."""
        u = (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return min(max(u, 0.0), 1.0)


SPACE = (
    Coordinate("k_p", 0.1, 4.0, "1/s"),
    Coordinate("k_v", 0.5, 15.0, "1/s"),
    Coordinate("k_zeta", 0.02, 2.0, "1/s"),
    Coordinate("M_p", 0.1, 4.0, "m/s"),
    Coordinate("r_v", 0.05, 10.0, ""),  # M_v = M_p (1 + r_v): (22a) by construction
    Coordinate("M_zeta", 0.02, 4.0, "m/s²"),
    Coordinate("wn_rp", 3.0, 80.0, "rad/s"),
    Coordinate("zeta_rp", 0.3, 2.0, ""),
    Coordinate("wn_y", 1.0, 40.0, "rad/s"),
    Coordinate("zeta_y", 0.3, 2.0, ""),
    Coordinate("Mtheta_rp", 0.005, 1.0, "τmax"),
    Coordinate("Mtheta_y", 0.002, 1.0, "τmax"),
    Coordinate("Momega_rp", 0.005, 1.0, "τmax"),
    Coordinate("Momega_y", 0.002, 1.0, "τmax"),
    Coordinate("Meps_rp", 0.002, 0.5, "τmax"),
    Coordinate("Meps_y", 0.002, 0.5, "τmax"),
    Coordinate("c_eps", 0.05, 5.0, "rad/s"),  # the MRP integral's weight (attitude_integral: mrp)
)
NAMES = tuple(c.name for c in SPACE)


def point(x) -> dict:
    """The named coordinates of a point ``x`` of the unit cube."""
    return {c.name: c.value(u) for c, u in zip(SPACE, x)}


def candidate_config(cfg, x):
    """``cfg`` with the ``controller`` gains and levels of the point ``x`` (see the
    module docstring), ``law: mrp``. ``Mϵ`` is at least 1.05 ``dMϑ`` on every axis (the
    integral must be able to hold the torque disturbance the certificate assumes);
    with ``thrust: projected``, ``thrust_min`` is :data:`THRUST_MIN_MARGIN` times the least
    thrust at which the candidate's torque bound (60) allocates with every rotor ≥ 0
    (``allocation_lower``); with the paper's thrust, 0."""
    q = point(x)
    J = tuple(float(j) for j in cfg.vehicle.inertia)
    tmax = tuple(float(t) for t in cfg.vehicle.torque_max)
    wn = (q["wn_rp"], q["wn_rp"], q["wn_y"])
    ze = (q["zeta_rp"], q["zeta_rp"], q["zeta_y"])
    frac = {
        "M_theta": (q["Mtheta_rp"], q["Mtheta_rp"], q["Mtheta_y"]),
        "M_omega": (q["Momega_rp"], q["Momega_rp"], q["Momega_y"]),
        "M_eps": (q["Meps_rp"], q["Meps_rp"], q["Meps_y"]),
    }
    d = cfg.controller.d_Mtheta
    levels = {k: [f * t for f, t in zip(v, tmax)] for k, v in frac.items()}
    levels["M_eps"] = [max(m, 1.05 * di) for m, di in zip(levels["M_eps"], per_axis(d))]
    cand = cfg.with_(
        controller={
            "law": "mrp",
            "attitude_integral": "mrp",
            "c_eps": q["c_eps"],
            "k_p": q["k_p"],
            "k_v": q["k_v"],
            "k_zeta": q["k_zeta"],
            "M_p": q["M_p"],
            "M_v": q["M_p"] * (1.0 + q["r_v"]),
            "M_zeta": q["M_zeta"],
            "k_theta": [16.0 * j * w * w for j, w in zip(J, wn)],
            "k_omega": [2.0 * z * w * j for j, w, z in zip(J, wn, ze)],
            **levels,
        }
    )
    # the least thrust at which the torques (60) stay realisable with every rotor ≥ 0; the
    # paper's thrust has its own, m(g − Ka3 − Mv − Mζ), which the allocation condition checks
    if cand.controller.thrust == "paper":
        return cand.with_(controller={"thrust_min": 0.0})
    return cand.with_(controller={"thrust_min": THRUST_MIN_MARGIN * least_thrust(cand)})


def start_point(cfg) -> np.ndarray:
    """The point of the unit cube nearest to ``cfg``'s own controller section (the
    optimiser's start; coordinates outside the space are clipped)."""
    c = cfg.controller
    J = np.asarray(cfg.vehicle.inertia, float)
    tmax = np.asarray(cfg.vehicle.torque_max, float)
    kt, kw = np.asarray(per_axis(c.k_theta)), np.asarray(per_axis(c.k_omega))
    wn = np.sqrt(kt / (16.0 * J))
    ze = kw / (2.0 * wn * J)
    lv = {k: np.asarray(per_axis(getattr(c, k))) / tmax for k in ("M_theta", "M_omega", "M_eps")}
    q = {
        "k_p": c.k_p,
        "k_v": c.k_v,
        "k_zeta": c.k_zeta,
        "M_p": c.M_p,
        "r_v": c.M_v / c.M_p - 1.0,
        "M_zeta": c.M_zeta,
        "wn_rp": float(np.mean(wn[:2])),
        "zeta_rp": float(np.mean(ze[:2])),
        "wn_y": float(wn[2]),
        "zeta_y": float(ze[2]),
        "Mtheta_rp": float(np.mean(lv["M_theta"][:2])),
        "Mtheta_y": float(lv["M_theta"][2]),
        "Momega_rp": float(np.mean(lv["M_omega"][:2])),
        "Momega_y": float(lv["M_omega"][2]),
        "Meps_rp": float(np.mean(lv["M_eps"][:2])),
        "Meps_y": float(lv["M_eps"][2]),
        "c_eps": c.c_eps if c.c_eps > 0 else 0.5,
    }
    return np.array([cs.unit_of(max(q[cs.name], 1e-12)) for cs in SPACE])


@dataclass
class Evaluation:
    """A candidate's figures: certified or not, its score and what it was scored by."""

    certified: bool
    score: float
    failing: list = field(default_factory=list)  # names of the failing conditions
    violation: float = 0.0
    rms: float = math.nan  # m, tracking after the transient
    t_recover: float = math.nan  # s, from upside down
    worst_final: float = math.nan  # m, of the random starts
    lost: int = 0  # starts that did not recover
    delay_margin: float = math.nan  # s, the least of the loops'
    phase_margin: float = math.nan  # deg, the least of the loops'
    t_converge: float = math.nan  # s, from upside down until ‖p̃‖ < CONVERGED_M and upright
    final_flipped: float = math.nan  # m, ‖p̃‖ at the end from upside down
    ensemble_rms_max: float = math.nan  # m, the worst plant's tracking RMS (twice the latency)
    ensemble_rms_median: float = math.nan  # m, the median plant's
    ensemble_lost: int = 0  # members of the ensemble lost (from the reference or upside down)
    ensemble_flipped_worst: float = math.nan  # m, the worst plant's final ‖p̃‖ from upside down

    def as_dict(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in self.__dict__.items()
        }


def _violation(cond) -> float:
    lhs, rhs = cond.lhs, cond.rhs
    if not (math.isfinite(lhs) and math.isfinite(rhs)):
        return 10.0
    return max(lhs - rhs, 0.0) / max(abs(rhs), 1e-9) + 1e-3


def _drifting(cert) -> list:
    """(loop, rate) of the linearised loops with a growing memory mode of the attitude
    integral (``drift_rate_per_s`` > 0: the paper's rate integral integrates the nominal ωd,
    docs/certifier.md), which the certificate reports but does not refuse; the tuner does:
    with gentle position gains it ratchets σϵ to its level and the vehicle never returns."""
    margins = cert.as_dict().get("margins") or {}
    out = []
    for loop, m in margins.items():
        r = m.get("drift_rate_per_s") if isinstance(m, dict) else None
        if r is not None and math.isfinite(r) and r > 0.0:
            out.append((loop, float(r)))
    return out


def _least_margins(cert) -> tuple[float, float]:
    """(least delay margin s, least phase margin deg) over the certificate's loops."""
    margins = cert.as_dict().get("margins") or {}
    dm: list[float] = []
    pm: list[float] = []
    for m in margins.values():
        if isinstance(m, dict):
            if m.get("delay_margin_s") is not None:
                dm.append(float(m["delay_margin_s"]))
            if m.get("phase_margin_deg") is not None:
                pm.append(float(m["phase_margin_deg"]))
    return (min(dm) if dm else math.nan, min(pm) if pm else math.nan)


def evaluate(cfg, duration: float, seed: int = 0, physics_rate: float | None = None) -> Evaluation:
    """:func:`evaluate_many` of one config."""
    return evaluate_many(cfg, [cfg], duration, seed, physics_rate)[0]


def starts(cfg, seed: int) -> list:
    """The starts every candidate flies, in order: from the reference (no offset, no error,
    at rest relative to it), upside down (roll 180° at the reference's position), and
    :data:`N_RANDOM` random ones (seeds ``seed, seed + 1, ...``)."""
    base = initial_condition(seed, cfg, max_rate=0.0, max_offset=0.0)
    z = np.zeros(3)
    axis, angle = HARD_CASES[0]
    return [
        type(base)(base.seed, np.eye(3), z, z, z, z),
        type(base)(base.seed, exp_so3(axis * angle), z, z, z, z),
        *(initial_condition(seed + i, cfg) for i in range(N_RANDOM)),
    ]


def evaluate_many(cfg, candidates, duration: float, seed: int = 0, physics_rate: float | None = None) -> list:
    """Certify each of ``candidates`` (configs of ``cfg``'s vehicle, job and rig that differ
    in their gains and levels; pass them through :func:`sound` first for the tuner's
    readings), and fly the certified ones together in one batch (their vehicles each with
    their own gains, :func:`starts` for each); an :class:`Evaluation` each, in order."""
    out: list = [None] * len(candidates)
    flown = []
    for i, c in enumerate(candidates):
        cert = certify(c)
        dm, pm = _least_margins(cert)
        drifting = _drifting(cert)
        if cert.certified and not drifting:
            flown.append((i, dm, pm))
            continue
        failing = cert.failing
        v = sum(_violation(f) for f in failing) + sum(1.0 + r for _, r in drifting)
        names = [f.name for f in failing] + [f"margin_{loop}_drift" for loop, _ in drifting]
        out[i] = Evaluation(False, UNCERTIFIED + v, names, v, delay_margin=dm, phase_margin=pm)
    if flown:
        ics = starts(cfg, seed)
        m = len(ics)
        start = start_of_campaign(cfg, ics * len(flown))
        controllers = [candidates[i].controller for i, _, _ in flown for _ in range(m)]
        log = simulate_batch(cfg, start, duration=duration, physics_rate=physics_rate,
                             fields=("p_err", "att_err_angle"), controllers=controllers)  # fmt: skip
        t = log["t"]
        pe_all, ang_all = np.linalg.norm(log["p_err"], axis=2), log["att_err_angle"]
        ens = _ensemble(cfg, [candidates[i] for i, _, _ in flown], duration, seed, physics_rate)
        for j, (i, dm, pm) in enumerate(flown):
            cols = slice(j * m, (j + 1) * m)
            out[i] = _flown(t, pe_all[:, cols], ang_all[:, cols], duration, dm, pm, ens[j])
    return out


def ensemble_plants(cfg, seed: int) -> list:
    """The :data:`ENSEMBLE_PLANTS` plants every candidate of a search flies (module docstring)."""
    return draw_plants(cfg, ENSEMBLE_PLANTS, seed + ENSEMBLE_SEED)


def late_rig(cfg):
    """``cfg`` with twice its measurement latency (a whole number of periods stays whole)."""
    return cfg.with_(simulation={"odom_latency": 2.0 * cfg.simulation.odom_latency})


def _ensemble(cfg, candidates, duration: float, seed: int, physics_rate) -> list[tuple]:
    """(worst RMS m, median RMS m, lost, worst final ‖p̃‖ from upside down m) over
    :func:`ensemble_plants` for each candidate, with twice the latency, all in one batch:
    per candidate the plants from the reference, then the plants upside down."""
    plants = ensemble_plants(cfg, seed)
    k = len(plants)
    late = late_rig(cfg)
    ref, flipped = starts(cfg, seed)[:2]
    log = simulate_batch(
        late,
        start_of_campaign(late, ([ref] * k + [flipped] * k) * len(candidates)),
        duration=duration,
        physics_rate=physics_rate,
        fields=("p_err",),
        controllers=[c.controller for c in candidates for _ in range(2 * k)],
        plants=(plants + plants) * len(candidates),
    )
    pe = np.linalg.norm(log["p_err"], axis=2)
    after = log["t"] >= duration / 3.0
    out = []
    for j in range(len(candidates)):
        cols = pe[:, 2 * j * k : 2 * (j + 1) * k]
        finite = np.isfinite(cols).all(axis=0)
        lost = int(np.sum(~finite | ~(cols[-1] <= LOST_M)))
        on, up = cols[:, :k], cols[:, k:]
        with np.errstate(invalid="ignore", over="ignore"):
            rms = np.where(finite[:k], np.sqrt(np.mean(on[after] ** 2, axis=0)), math.inf)
        final = np.where(finite[k:], up[-1], math.inf)
        out.append((float(np.max(rms)), float(np.median(rms)), lost, float(np.max(final))))
    return out


def distance_cost(d: float) -> float:
    """A distance (m) in the score: itself up to 1 m, then ``1 + ln d`` (a fall of 300 m
    still scores worse than one of 30 m, without drowning the rest); non-finite: as 10 km."""
    if not math.isfinite(d):
        d = 1.0e4
    return d if d <= 1.0 else 1.0 + math.log(d)


def _flown(t, pe, ang, duration, dm, pm, ens=(math.nan, math.nan, 0, math.nan)) -> Evaluation:
    """The :class:`Evaluation` of one certified candidate from its starts' ‖p̃‖ and error
    angles ((K, 2 + N_RANDOM), in the order of :func:`starts`) and its ensemble's
    (worst RMS, median RMS, lost, worst final from upside down)."""
    finite = np.isfinite(pe).all(axis=0) & np.isfinite(ang).all(axis=0)
    after = t >= duration / 3.0
    rms = float(np.sqrt(np.mean(pe[after, 0] ** 2))) if finite[0] else math.inf
    upright = ang[:, 1] < math.radians(10.0)
    outside = np.flatnonzero(~upright)
    recovered = bool(finite[1] and upright[-1])
    t_recover = float(t[outside[-1] + 1]) if recovered and outside.size else (0.0 if recovered else math.inf)
    # back on the track from upside down: within CONVERGED_M (and upright) from then on
    back = upright & (pe[:, 1] < CONVERGED_M)
    away = np.flatnonzero(~back)
    t_converge = (float(t[away[-1] + 1]) if away.size else 0.0) if finite[1] and back[-1] else math.inf
    final_flipped = float(pe[-1, 1]) if finite[1] else math.inf
    finals = pe[-1, 2:]
    lost = int((~finite).sum() + (final_flipped > LOST_M) + np.sum(finals[finite[2:]] > LOST_M))
    worst = float(np.max(np.where(finite[2:], finals, 0.0)))
    total = (
        distance_cost(rms)
        + RECOVERY_WEIGHT * min(t_recover, duration)
        + distance_cost(final_flipped)
        + distance_cost(worst)
        + LOST * lost
    )
    ens_max, ens_median, ens_lost, ens_flipped = ens
    if not math.isnan(ens_max):
        total += distance_cost(ens_max) + distance_cost(ens_flipped) + LOST * ens_lost
    return Evaluation(
        True, float(total), [], 0.0, rms, t_recover, worst, lost, dm, pm, t_converge, final_flipped,
        ens_max, ens_median, ens_lost, ens_flipped,
    )  # fmt: skip


# -- Resuming a search from its report ------------------------------------------------------
#
# A search's report lists every candidate of every generation it finished, with its point
# ``u`` of the unit cube, its place ``index`` in its generation and its score. That is
# enough to continue it: a new CMA-ES of the same seed, asked and told those generations
# again (without flying them), is in the state the interrupted one was in, bit for bit
# (its random draws are the same, in the same order), and asks the same next generation.

REFUSED_SCORE = UNCERTIFIED * 10.0  # told to CMA-ES for a point whose config is refused
RESUMED = ("seed", "popsize", "duration", "sigma0", "config_sha256", "space")  # a resume must match these
RESUMED_DEFAULTS = {"sigma0": 0.15}  # what a report of a search before the key searched with


def told_score(record: dict) -> float:
    """The score CMA-ES was told for a candidate's record (a refused config has none)."""
    return REFUSED_SCORE if record.get("score") is None else float(record["score"])


def generations_of(records: list) -> list[tuple[np.ndarray, list[float]]]:
    """(the points ``(P, len(SPACE))``, their told scores) of each generation of ``records``,
    in order; ValueError naming the generation when one is not whole (a candidate missing
    or given twice, a point of another space)."""
    by_gen: dict[int, dict[int, dict]] = {}
    for r in records:
        if "u" not in r or "index" not in r:
            raise ValueError(f"generation {r.get('generation')}: a record without its point ('u', 'index')")
        by_gen.setdefault(int(r["generation"]), {})
        if int(r["index"]) in by_gen[int(r["generation"])]:
            raise ValueError(f"generation {r['generation']}: candidate {r['index']} given twice")
        by_gen[int(r["generation"])][int(r["index"])] = r
    out = []
    for g in range(len(by_gen)):
        gen = by_gen.get(g)
        if gen is None or sorted(gen) != list(range(len(gen))):
            raise ValueError(f"generation {g}: not whole (candidates {sorted(gen or {})})")
        rows = [gen[i] for i in range(len(gen))]
        U = np.array([r["u"] for r in rows], float)
        if U.ndim != 2 or U.shape[1] != len(SPACE):
            raise ValueError(f"generation {g}: points of {U.shape[-1]} coordinates, not {len(SPACE)}")
        out.append((U, [told_score(r) for r in rows]))
    return out


def best_of(records: list) -> dict | None:
    """The certified record with the least score (the earliest of equal ones, in the order
    of generation and index: the search's own order), or None."""
    best = None
    for r in sorted(records, key=lambda r: (int(r["generation"]), int(r.get("index", 0)))):
        if r.get("certified") and r.get("score") is not None and (best is None or r["score"] < best["score"]):
            best = r
    return best


def resume_problem(report: dict, settings: dict) -> str | None:
    """Why the search of ``report`` cannot be continued with ``settings`` (the values of
    :data:`RESUMED`: seed, popsize, duration, the config's SHA-256 and the space's names),
    or None. The report's ``resume`` section must hold the same values."""
    saved = report.get("resume") if isinstance(report, dict) else None
    if not isinstance(saved, dict) or not isinstance(report.get("records"), list):
        return "not a tune report (no 'resume' section and records)"
    for k in RESUMED:
        if saved.get(k, RESUMED_DEFAULTS.get(k)) != settings.get(k, RESUMED_DEFAULTS.get(k)):
            if k == "config_sha256":
                return "its config file has changed since (SHA-256 differs)"
            if k == "space":
                return "its search space is another (coordinates differ)"
            return f"it searched with --{k} {saved.get(k)!r}, not {settings.get(k)!r}"
    try:
        generations_of(report["records"])
    except (ValueError, TypeError, KeyError) as e:
        return f"its records do not replay ({e})"
    return None
