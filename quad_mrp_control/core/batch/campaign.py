"""A Monte Carlo campaign's runs, without the engine: their initial conditions and their records.

Initial conditions come from one seed per run (``numpy.random.default_rng(seed)``,
drawn in a fixed order), so any subset of the runs, any chunking and any worker count
give the same runs bit for bit. Frames: world ENU, body FLU (REP-103); ``R`` body →
world, ``ω`` body.

A run starts on the configured trajectory's reference at t = 0, displaced by
``offset`` (m, world), with the attitude ``R0 = Rr(0) Rerr`` where ``Rerr`` is the
initial attitude error (uniform on SO(3), or one of :data:`HARD_CASES`), the rate
``w0`` (rad/s, uniform in a ball) and the reference's velocity; optionally with
constant disturbances drawn inside the capacities the certifier assumes
(``‖dϑ‖∞ ≤ dMϑ``; ``‖dp‖`` up to ``m bMp``).

Records (:func:`run_record`): ``converged`` when ``‖p̃‖`` and ``‖ϑ̃‖`` stay below
their thresholds over the last ``window`` s (else ``not_converged_on`` says which left
them: ``position``, ``attitude``, ``both`` or ``non_finite``); ``t_converge`` the first time from which
they stay below them to the end; **unwinding** = the angle the attitude error travels
to reach the target, over the straight way: ``(∫₀^t₁ |θ̇| dt + θ(t₁)) / θ0``, the total
variation of the error angle ``θ = 4 atan‖ϑ̃‖`` (in [0, π], either MRP set) until
``t₁``, the first time it is within ``arrival_deg`` (10°), plus what is left; ``θ0``
the initial error angle (on the true attitude: the measured one's noise would add its
jitter). 1 for a recovery the short way (θ falls all the way),
``(2π - θ0)/θ0`` for one that unwinds (θ rises to π, then falls); a detour (an initial
rate turning it away first) adds twice its height. It is blind to the error's axis
turning and to ``Rd`` moving (the path of ``R̃`` on SO(3), ``∫‖ω̃‖dt``, counts those:
from a 3 m offset upside down the desired attitude swings while the vehicle rights
itself), and the noise and the integral's wobble after arrival do not count. A run
that never arrives counts its whole course. An overshoot past the target counts too
(the angle falls, rises, falls again): ``peak_error_angle``, the largest error angle
before arrival, tells the two apart: one that unwinds passes through π.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..law.rotation import exp_so3, rotation_angle
from ..law.saturation import per_axis

# 180° about each body axis, 179.9° and 180° about fixed oblique axes: the starts the
# hybrid MRP exists for (runs 0..len-1 of a campaign start from these, in this order).
_OBLIQUE = (np.array([1.0, 1.0, 0.0]), np.array([1.0, -2.0, 3.0]), np.array([-2.0, 1.0, 1.0]))
HARD_CASES: tuple[tuple[np.ndarray, float], ...] = (
    (np.array([1.0, 0.0, 0.0]), math.pi),
    (np.array([0.0, 1.0, 0.0]), math.pi),
    (np.array([0.0, 0.0, 1.0]), math.pi),
    *((a / np.linalg.norm(a), math.pi) for a in _OBLIQUE),
    *((a / np.linalg.norm(a), math.radians(179.9)) for a in _OBLIQUE),
    (np.array([1.0, 0.0, 0.0]), math.radians(179.9)),
)


@dataclass(frozen=True)
class InitialCondition:
    """The start of one run; ``attitude_error`` is ``Rr(0)ᵀ R0``."""

    seed: int
    attitude_error: np.ndarray  # (3, 3)
    rate: np.ndarray  # ω(0), rad/s, body
    offset: np.ndarray  # p(0) - pd(0), m, world
    force_disturbance: np.ndarray  # dp, N, world
    torque_disturbance: np.ndarray  # dϑ, N m, body

    @property
    def angle(self) -> float:
        """The initial attitude error angle, rad."""
        return rotation_angle(self.attitude_error)

    @property
    def axis(self) -> np.ndarray:
        """The unit axis of the initial attitude error (x if the angle is 0)."""
        R = self.attitude_error
        w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        n = np.linalg.norm(w)
        if n > 1e-9:
            return w / n
        if self.angle < 1e-9:
            return np.array([1.0, 0.0, 0.0])
        B = (R + np.eye(3)) / 2.0  # a half turn: R = 2 a aᵀ - I
        a = B[int(np.argmax(np.diag(B)))]
        return a / np.linalg.norm(a)


def _uniform_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform on SO(3): a unit quaternion from four normal draws (Shoemake)."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _in_ball(rng: np.random.Generator, radius: float) -> np.ndarray:
    """Uniform in the ball of ``radius`` (direction, then radius ∝ u^(1/3))."""
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    return d * radius * rng.random() ** (1.0 / 3.0)


def initial_condition(
    seed: int,
    cfg,
    max_rate: float = 3.0,
    max_offset: float = 3.0,
    disturbances: bool = False,
    hard_case: int | None = None,
) -> InitialCondition:
    """The start of the run of ``seed``; with ``hard_case`` (an index of :data:`HARD_CASES`)
    its attitude error is that case instead of a uniform draw (the other draws are the
    same). Every draw is made, in the same order, whatever the options: a run's rate and
    offset do not depend on whether disturbances are on."""
    rng = np.random.default_rng(seed)
    R_err = _uniform_rotation(rng)
    rate = _in_ball(rng, max_rate)
    offset = _in_ball(rng, max_offset)
    unit_f, unit_t = rng.uniform(-1.0, 1.0, 3), rng.uniform(-1.0, 1.0, 3)
    if hard_case is not None:
        axis, angle = HARD_CASES[hard_case]
        R_err = exp_so3(axis * angle)
    c, v = cfg.controller, cfg.vehicle
    dp = unit_f / max(float(np.linalg.norm(unit_f)), 1.0) * v.mass * c.b_Mp if disturbances else np.zeros(3)
    dt = unit_t * np.asarray(per_axis(c.d_Mtheta)) if disturbances else np.zeros(3)
    return InitialCondition(int(seed), R_err, rate, offset, dp, dt)


@dataclass(frozen=True)
class Thresholds:
    """Convergence: ``‖p̃‖ < position`` (m) and ``‖ϑ̃‖ < mrp`` over the last ``window`` s
    (the paper's experimental bounds by default)."""

    position: float = 0.08
    mrp: float = 0.03
    window: float = 2.0
    arrival_deg: float = 10.0  # the end of the path the unwinding measures


def run_record(
    t: np.ndarray,
    p_err: np.ndarray,
    theta_err: np.ndarray,
    omega_err: np.ndarray,
    thrust: np.ndarray,
    torque: np.ndarray,
    rotor_saturated: np.ndarray,
    jumps: np.ndarray,
    initial_angle: float,
    thrust_bound: float,
    torque_bound,
    thresholds: Thresholds = Thresholds(),
    error_angle: np.ndarray | None = None,
) -> dict:
    """The record of one run from its time series (``t`` (K,) s; ``p_err``, ``theta_err``,
    ``omega_err``, ``torque`` (K, 3); ``thrust``, ``rotor_saturated``, ``jumps`` (K,));
    the bounds are the certified ones ((40), (60)). ``error_angle`` (K,) rad, the true
    attitude error's angle, is what the unwinding follows (default: that of ``theta_err``,
    the law's, which carries the attitude noise: its jitter would add to the variation).
    A run with a non-finite value anywhere is recorded as ``non_finite`` and not converged."""
    series = (p_err, theta_err, omega_err, thrust, torque)
    finite = all(np.isfinite(x).all() for x in series)
    pe = np.linalg.norm(p_err, axis=1)
    te = np.linalg.norm(theta_err, axis=1)
    inside_p, inside_th = pe < thresholds.position, te < thresholds.mrp
    inside = inside_p & inside_th
    last = t >= t[-1] - thresholds.window
    converged = bool(finite and inside[last].all())
    if not finite:
        failed = "non_finite"
    else:  # which error left its threshold over the last window
        failed = {(False, False): "", (True, False): "position", (False, True): "attitude",
                  (True, True): "both"}[(not inside_p[last].all(), not inside_th[last].all())]  # fmt: skip
    t_converge = None
    if converged:
        outside = np.nonzero(~inside)[0]
        t_converge = float(t[outside[-1] + 1]) if outside.size else float(t[0])
    if error_angle is None:
        angle = 4.0 * np.arctan(te)
        angle = np.minimum(angle, 2.0 * np.pi - angle)  # either MRP set
    else:
        angle = np.asarray(error_angle, float)
    there = np.flatnonzero(angle <= math.radians(thresholds.arrival_deg))
    k1 = int(there[0]) if there.size else t.size - 1
    travelled = float(np.sum(np.abs(np.diff(angle[: k1 + 1]))))  # ∫₀^t₁ |θ̇| dt
    travelled += float(angle[k1]) if finite else math.nan
    peak_angle = float(np.max(angle[: k1 + 1])) if finite else math.nan
    tmax = np.asarray(torque_bound, float)
    peak_torque = np.max(np.abs(torque), axis=0) if finite else np.full(3, np.nan)
    return {
        "converged": converged,
        "not_converged_on": failed,
        "t_converge": t_converge,
        "final_position_error": float(pe[-1]),
        "final_mrp_error": float(te[-1]),
        "peak_thrust": float(np.max(thrust)) if finite else math.nan,
        "peak_torque_x": float(peak_torque[0]),
        "peak_torque_y": float(peak_torque[1]),
        "peak_torque_z": float(peak_torque[2]),
        "bound_violation": bool(
            not finite or np.any(thrust >= thrust_bound) or np.any(np.abs(torque) > tmax)
        ),
        "rotor_saturated_steps": int(np.sum(rotor_saturated)),
        "hybrid_jumps": int(jumps[-1]),
        "unwinding": travelled / initial_angle if initial_angle > 1e-9 else math.nan,
        "peak_error_angle": peak_angle,
        # within 1° of 180° before arrival from a start below 175°: the way of a run that
        # unwinds (or of an initial rate that turned the vehicle over first)
        "passed_180": bool(peak_angle >= math.radians(179.0) and initial_angle < math.radians(175.0)),
        "non_finite": not finite,
    }


# -- How a campaign (or a search) ends ---------------------------------------------------
#
# An interrupted or broken campaign keeps the chunks that finished: the shell writes their
# rows and a summary marked partial, with the fields of :func:`end_fields`, and exits with
# :attr:`Ending.exit_code`. These are the decisions, as plain functions of plain values.

SIGNAL_NAMES = {2: "SIGINT", 15: "SIGTERM"}  # the stop signals the shells catch (Linux numbers)
EXIT_CLUSTER_LOST = 3  # the cluster was lost: the finished chunks are written, the rest is not
EXIT_ERROR = 1  # a chunk raised: the finished chunks are written, then the traceback


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread by the shells' handlers; ``signum`` the
    signal's number (a KeyboardInterrupt, so that code that stops on Ctrl-C stops on both)."""

    def __init__(self, signum: int):
        super().__init__(SIGNAL_NAMES.get(signum, f"signal {signum}"))
        self.signum = int(signum)


def signal_exit_code(signum: int) -> int:
    """The exit status after the stop signal ``signum``: 128 + its number, as a shell reports
    a process that signal killed (SIGINT 130, SIGTERM 143)."""
    return 128 + int(signum)


@dataclass(frozen=True)
class Ending:
    """How a campaign ended: ``how`` is ``complete``, ``interrupted`` (``signum`` the signal),
    ``cluster_lost`` or ``error``; ``why`` one line saying what happened."""

    how: str = "complete"
    signum: int | None = None
    why: str = ""

    @property
    def exit_code(self) -> int:
        if self.how == "complete":
            return 0
        if self.how == "interrupted":
            return signal_exit_code(self.signum if self.signum is not None else 2)
        return EXIT_CLUSTER_LOST if self.how == "cluster_lost" else EXIT_ERROR

    @property
    def label(self) -> str:
        """``complete``, ``SIGINT``, ``SIGTERM``, ``cluster_lost`` or ``error``."""
        if self.how == "interrupted":
            return SIGNAL_NAMES.get(self.signum or 2, f"signal {self.signum}")
        return self.how


def ending_of(stop: Ending, runs_done: int, runs_asked: int) -> Ending:
    """The ending a campaign reports: ``stop`` (what stopped it), except that a campaign whose
    every run finished is complete whatever arrived after its last chunk."""
    return Ending() if runs_done >= runs_asked else stop


def end_fields(ending: Ending, runs_done: int, runs_asked: int, chunks_done: int, chunks: int) -> dict:
    """The fields of a summary that say how much of the campaign it covers: ``partial``,
    ``ended`` (:attr:`Ending.label`), ``ended_why``, runs and chunks done of those asked."""
    partial = ending.how != "complete"
    return {
        "partial": partial,
        "ended": ending.label,
        "ended_why": ending.why or None,
        "runs": int(runs_done),
        "runs_asked": int(runs_asked),
        "chunks_done": int(chunks_done),
        "chunks": int(chunks),
    }


def end_line(ending: Ending, runs_done: int, runs_asked: int) -> str | None:
    """The one line a partial campaign prints about its end (None when complete)."""
    if ending.how == "complete":
        return None
    what = {
        "interrupted": f"interrupted by {ending.label}",
        "cluster_lost": "the Dask cluster was lost",
        "error": "a chunk failed",
    }[ending.how]
    why = f" ({ending.why})" if ending.why else ""
    return (
        f"{what}{why}: {runs_done} of {runs_asked} runs finished and written (partial), "
        f"exit {ending.exit_code}"
    )


def capped_workers(asked: int, cpus: int) -> tuple[int, str | None]:
    """(the local Dask workers to start, the warning to print or None) for ``--workers
    asked`` on a machine with ``cpus`` usable CPUs: at most one worker a CPU (a process a
    chunk, single-threaded: more only add memory, about 0.6 GB a 2500-run chunk of 20 s,
    and contention)."""
    cpus = max(int(cpus), 1)
    if asked <= cpus:
        return asked, None
    return cpus, (
        f"--workers {asked}: this machine has {cpus} usable CPU{'s' if cpus > 1 else ''}; "
        f"starting {cpus} worker{'s' if cpus > 1 else ''} (one a CPU)"
    )
