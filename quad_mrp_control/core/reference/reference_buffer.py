"""Buffer of sampled reference points, evaluated as a full :class:`Reference` at any time.

The points come from trajectory_msgs/MultiDOFJointTrajectory messages (the
node converts them to arrays): absolute time ``t`` (s), position, velocity,
acceleration (world frame, SI), rotation ``Rr`` (body→world) and ``ωr``,
``ω̇r`` (body frame of ``Rr``, rad/s, rad/s²). Jerk and snap, which the
message does not carry, are the derivatives of the interpolant.

Interpolation on a segment ``[t_i, t_{i+1}]``, ``h = t_{i+1} - t_i``:

* position: the quintic Hermite polynomial matching ``(p, v, a)`` at both
  ends; velocity, acceleration, jerk and snap are its exact derivatives
  (``p, v, a`` are continuous across knots, jerk and snap may jump there);
* rotation: ``R(t) = R_i exp([φ(s)]×)``, ``φ`` the cubic Hermite polynomial in
  rotation-vector space with ``φ(0) = 0``, ``φ(1) = log(R_iᵀ R_{i+1})`` and end
  slopes ``h ω_i`` and ``h J_r⁻¹(φ(1)) ω_{i+1}``, so that ``Ṙ = R[ω]×`` holds
  exactly at both knots (``J_r⁻¹ ω = ω`` when ``ω`` is parallel to ``φ(1)``,
  e.g. pure yaw);
* ``ω``, ``ω̇``: linear interpolation of the knot values. This is an
  approximation (``ω`` is not the rate of the interpolated ``R`` between knots
  and ``ω̇`` not the derivative of the interpolated ``ω``), exact for
  constant-axis rotations whose rate is linear in time (e.g. yaw with constant
  ``ψ̈``); its error is ``O(h²)``.

Times should be seconds from a fixed epoch near the data (e.g. converted from
integer nanoseconds after subtracting a start stamp): float64 Unix time has a
0.24 µs resolution, and that much timing error on the knots already turns into
jerk and snap errors of order ``60 |v| δt / h³`` and ``360 |v| δt / h⁴``.
For the same reason round-off in float64 positions sets a floor on jerk and
snap that grows as ``h⁻³``, ``h⁻⁴``: on the paper path, snap errors are
1e-5 m/s⁴ at 50 Hz, 1e-4 at 100 Hz and 0.1 at 500 Hz (above ``Ks``), so
publish references at 20–100 Hz; the position error is at round-off already.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from ..law.rotation import exp_so3
from .trajectory import Envelope, Reference

ORTHONORMAL_TOL = 1e-6
# s: knots closer than this are one knot. The quintic segments divide by dt⁵, which
# underflows for dt near 1e-62 s (NaN samples); no reference is sampled faster than 1 MHz.
MIN_KNOT_SPACING = 1e-6


@dataclass(frozen=True)
class ReferencePoints:
    """N reference points (SI units; see the module docstring for frames)."""

    t: np.ndarray  # (N,) absolute times, s, strictly increasing
    position: np.ndarray  # (N,3) world, m
    velocity: np.ndarray  # (N,3) world, m/s
    acceleration: np.ndarray  # (N,3) world, m/s²
    rotation: np.ndarray  # (N,3,3) Rr body→world
    angular_velocity: np.ndarray  # (N,3) body frame of Rr, rad/s
    angular_acceleration: np.ndarray  # (N,3) body frame of Rr, rad/s²

    def select(self, index) -> ReferencePoints:
        """The points ``index`` (a slice or index array) of every field."""
        return _map(lambda f: np.asarray(getattr(self, f))[index])


class ReferenceError(ValueError):
    """A bad reference point: ``field`` and ``index`` name it, ``value`` is the offending value."""

    def __init__(self, field: str, index: int | None, value, rule: str):
        self.field, self.index, self.value = field, index, value
        where = field if index is None else f"{field}[{index}]"
        super().__init__(f"{where} {rule}")


_VECTOR_FIELDS = ("position", "velocity", "acceleration", "angular_velocity", "angular_acceleration")


def _fmt(x) -> str:
    """A one-line rendering of a scalar or array for error messages."""
    if not np.ndim(x):
        return f"{float(x):.6g}"
    text = np.array2string(np.asarray(x), precision=6, separator=", ", max_line_width=10**6)
    return text.replace("\n", "")


def _as_array(name: str, x, shape: tuple) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise ReferenceError(name, None, x, f"is not numeric ({e})") from None
    if a.shape != shape:
        raise ReferenceError(name, None, a.shape, f"has shape {a.shape}, expected {shape}")
    bad = ~np.isfinite(a.reshape(shape[0], -1)).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ReferenceError(name, i, a[i], f"= {_fmt(a[i])} is not finite")
    return a


def check_points(
    pts: ReferencePoints, envelope: Envelope | None = None, tolerance: float = 0.05
) -> ReferencePoints:
    """Validate ``pts``; return them as float arrays, or raise :class:`ReferenceError`.

    Checks shapes, N ≥ 1, finiteness, strictly increasing ``t``, rotation
    matrices (``max|RᵀR - I| ≤ 1e-6``, ``det R > 0``) and Assumption 2
    (``e3ᵀ Rr e3 ≥ 0``). With ``envelope``: ``‖(a1, a2)‖ ≤ Ka12``,
    ``|a3| ≤ Ka3``, ``‖ω‖ ≤ Kω``, ``‖ω̇‖ ≤ Kω̇`` at every point, and the
    interpolant's ``‖jerk‖ ≤ Kj``, ``‖snap‖ ≤ Ks`` at both ends and the middle
    of every segment; each as ``value ≤ K (1 + tolerance) + 1e-9``.
    """
    try:
        t = np.asarray(pts.t, dtype=float)
    except (TypeError, ValueError) as e:
        raise ReferenceError("t", None, pts.t, f"is not numeric ({e})") from None
    if t.ndim != 1 or t.size < 1:
        raise ReferenceError("t", None, t.shape, f"has shape {t.shape}, expected (N,) with N >= 1")
    n = t.size
    t = _as_array("t", t, (n,))
    arrays = {name: _as_array(name, getattr(pts, name), (n, 3)) for name in _VECTOR_FIELDS}
    R = _as_array("rotation", pts.rotation, (n, 3, 3))
    dt = np.diff(t)
    if (dt < MIN_KNOT_SPACING).any():
        i = int(np.argmax(dt < MIN_KNOT_SPACING)) + 1
        raise ReferenceError(
            "t",
            i,
            t[i],
            f"= {t[i]!r} s is not at least {MIN_KNOT_SPACING:g} s after t[{i - 1}] = {t[i - 1]!r} s",
        )
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    if (err > ORTHONORMAL_TOL).any():
        i = int(np.argmax(err > ORTHONORMAL_TOL))
        raise ReferenceError(
            "rotation",
            i,
            R[i],
            f"is not a rotation matrix: max|RᵀR - I| = {err[i]:.3g} > {ORTHONORMAL_TOL:g}",
        )
    det = np.linalg.det(R)
    if (det <= 0).any():
        i = int(np.argmax(det <= 0))
        raise ReferenceError("rotation", i, R[i], f"is not a rotation matrix: det = {det[i]:.6g} <= 0")
    if (R[:, 2, 2] < 0).any():
        i = int(np.argmax(R[:, 2, 2] < 0))
        raise ReferenceError("rotation", i, R[i], f"violates Assumption 2: e3ᵀ Rr e3 = {R[i, 2, 2]:.6g} < 0")
    out = ReferencePoints(t=t, rotation=R, **arrays)
    if envelope is not None:
        _check_envelope(out, envelope, tolerance)
    return out


def _check_envelope(pts: ReferencePoints, env: Envelope, tolerance: float) -> None:
    a = pts.acceleration
    checks = [
        ("acceleration", "horizontal norm {v:.6g}", np.hypot(a[:, 0], a[:, 1]), "K_a12"),
        ("acceleration", "vertical |a3| = {v:.6g}", np.abs(a[:, 2]), "K_a3"),
        ("angular_velocity", "norm {v:.6g}", np.linalg.norm(pts.angular_velocity, axis=1), "K_omega"),
        (
            "angular_acceleration",
            "norm {v:.6g}",
            np.linalg.norm(pts.angular_acceleration, axis=1),
            "K_omega_dot",
        ),
    ]
    if pts.t.size > 1:
        C = _segments(pts)[:, :6]
        h = np.diff(pts.t)
        for name, d, K in (("jerk", 3, "K_j"), ("snap", 4, "K_s")):
            worst = np.zeros(h.size)
            for tau in (np.zeros_like(h), 0.5 * h, h):  # start, middle, end of each segment
                worst = np.maximum(worst, np.linalg.norm(_derivative(C, d, tau), axis=1))
            checks.append((name, "norm {v:.6g} of the interpolant on [t[{i}], t[{j}]]", worst, K))
    for field, what, vals, K in checks:
        bound = getattr(env, K)
        bad = vals > bound * (1.0 + tolerance) + 1e-9
        if bad.any():
            i = int(np.argmax(bad))
            raise ReferenceError(
                field,
                i,
                float(vals[i]),
                what.format(v=vals[i], i=i, j=i + 1)
                + f" exceeds envelope {K} = {bound:.6g} (tolerance {tolerance:g})",
            )


def _derivative(C: np.ndarray, d: int, tau: np.ndarray) -> np.ndarray:
    """d-th derivative at ``tau`` (M,) of the polynomials ``Σ C[:, k] τᵏ`` (M, K, 3)."""
    out = np.zeros((C.shape[0], 3))
    for k in range(d, C.shape[1]):
        out += (math.factorial(k) // math.factorial(k - d)) * C[:, k] * tau[:, None] ** (k - d)
    return out


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (M,3) of rotation matrices (M,3,3), angle in [0, π]."""
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(w, axis=1)  # sin θ
    c = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    th = np.arctan2(s, c)
    axis = w / np.where(s > 0, s, 1.0)[:, None]
    big = c < 0.0  # θ > π/2: axis from the symmetric part
    if big.any():
        Rb, cb = R[big], c[big]
        nn = (0.5 * (Rb + Rb.transpose(0, 2, 1)) - cb[:, None, None] * np.eye(3)) / (1.0 - cb)[:, None, None]
        j = np.argmax(np.einsum("mii->mi", nn), axis=1)
        col = nn[np.arange(j.size), :, j]
        col /= np.linalg.norm(col, axis=1)[:, None]
        sign = np.where(np.einsum("mi,mi->m", col, w[big]) < 0, -1.0, 1.0)
        axis[big] = col * sign[:, None]
    return th[:, None] * axis


def _inv_right_jacobian_apply(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``J_r⁻¹(φ) w = w + ½ φ×w + β φ×(φ×w)`` row-wise (angles in [0, π]), with
    ``β = 1/θ² - cot(θ/2)/(2θ)``; ``ω = J_r(φ) φ̇`` for ``R = R_i exp([φ]×)``."""
    th = np.linalg.norm(phi, axis=1)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    beta = np.where(
        small, 1.0 / 12.0 + th**2 / 720.0, 1.0 / ts**2 - np.cos(0.5 * ts) / (2.0 * ts * np.sin(0.5 * ts))
    )
    pxw = np.cross(phi, w)
    return w + 0.5 * pxw + beta[:, None] * np.cross(phi, pxw)


def _segments(pts: ReferencePoints, lo: int = 0, hi: int | None = None) -> np.ndarray:
    """Coefficients (M,13,3) of segments ``lo..hi-1`` (segment k joins points k, k+1).

    Rows 0–5: position polynomial in ``τ = t - t_k``; rows 6–8: ``φ`` in
    ``τ, τ², τ³``; rows 9–10: ``ω_k`` and its slope; rows 11–12: ``ω̇_k`` and its slope.
    """
    hi = pts.t.size - 1 if hi is None else hi
    i0, i1 = slice(lo, hi), slice(lo + 1, hi + 1)
    h = (pts.t[i1] - pts.t[i0])[:, None]
    p0, p1 = pts.position[i0], pts.position[i1]
    v0, v1 = pts.velocity[i0] * h, pts.velocity[i1] * h
    a0, a1 = pts.acceleration[i0] * h**2, pts.acceleration[i1] * h**2
    dp = p1 - p0
    w0, w1 = pts.angular_velocity[i0], pts.angular_velocity[i1]
    wd0, wd1 = pts.angular_acceleration[i0], pts.angular_acceleration[i1]
    R0, R1 = pts.rotation[i0], pts.rotation[i1]
    phi = _log_so3(np.einsum("mki,mkj->mij", R0, R1))
    s0, s1 = w0 * h, _inv_right_jacobian_apply(phi, w1) * h
    C = np.empty((h.shape[0], 13, 3))
    C[:, 0], C[:, 1], C[:, 2] = p0, pts.velocity[i0], 0.5 * pts.acceleration[i0]
    C[:, 3] = (10 * dp - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1) / h**3
    C[:, 4] = (-15 * dp + 8 * v0 + 7 * v1 + 1.5 * a0 - a1) / h**4
    C[:, 5] = (6 * dp - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1) / h**5
    C[:, 6] = w0
    C[:, 7] = (3 * phi - 2 * s0 - s1) / h**2
    C[:, 8] = (-2 * phi + s0 + s1) / h**3
    C[:, 9], C[:, 10] = w0, (w1 - w0) / h
    C[:, 11], C[:, 12] = wd0, (wd1 - wd0) / h
    return C


def _map(fn) -> ReferencePoints:
    """A ReferencePoints whose every field ``f`` is ``fn(f)``."""
    return ReferencePoints(**{f: fn(f) for f in ReferencePoints.__dataclass_fields__})


class ReferenceBuffer:
    """Time-sorted reference points, sampled as a :class:`Reference` at any time.

    Before the first point the first point's position and rotation are held
    with all derivatives zero; after the last point, the last one likewise
    (the trajectory ended: hover there). A single-point buffer returns the
    point as given (jerk = snap = 0) at every ``t ≥ t0``.
    """

    def __init__(self, max_points: int = 100000):
        if not (isinstance(max_points, int) and max_points >= 1):
            raise ValueError(f"max_points must be an integer >= 1, got {max_points!r}")
        self.max_points = max_points
        self.clear()

    def clear(self) -> None:
        self._pts: ReferencePoints | None = None
        self._t: list[float] = []
        self._C = np.empty((0, 13, 3))

    def __len__(self) -> int:
        return len(self._t)

    def empty(self) -> bool:
        return not self._t

    def span(self) -> tuple[float, float] | None:
        """``(t_first, t_last)`` in s, or None when empty."""
        return (self._t[0], self._t[-1]) if self._t else None

    def known_prefix(self, pts: ReferencePoints) -> int:
        """How many leading points of ``pts`` are stored already, bit for bit (time and every
        field): a moving window repeats most of what the buffer holds, and merging the repeats
        would change nothing. 0 for anything unusual (empty, other shapes, not numeric)."""
        old = self._pts
        if old is None:
            return 0
        try:
            t = np.asarray(pts.t, dtype=float)
            if t.ndim != 1 or t.size == 0:
                return 0
            i = int(np.searchsorted(old.t, t[0]))
            m = min(t.size, old.t.size - i)
            if m <= 0 or old.t[i] != t[0]:
                return 0
            same = old.t[i : i + m] == t[:m]
            for f in (*_VECTOR_FIELDS, "rotation"):
                a = np.asarray(getattr(pts, f), dtype=float)
                mine = getattr(old, f)
                if a.shape[0] != t.size or a.shape[1:] != mine.shape[1:]:
                    return 0
                same &= (mine[i : i + m] == a[:m]).reshape(m, -1).all(axis=1)
        except (TypeError, ValueError):
            return 0
        return m if same.all() else int(np.argmin(same))

    def insert(self, pts: ReferencePoints) -> None:
        """Merge ``pts``: stored points with ``t`` in ``[pts.t[0], pts.t[-1]]`` (widened by
        just under MIN_KNOT_SPACING: a stored knot that close to an end is the same knot) are
        replaced, the others kept; beyond ``max_points`` the oldest are dropped.

        ``pts`` must pass :func:`check_points` (checked here without an envelope).
        Costs O(stored + new) copying; only segments touching ``pts`` are recomputed.
        """
        new = check_points(pts)
        old = self._pts
        if old is None:
            merged, left, right = new, 0, 0
        else:
            left = int(np.searchsorted(old.t, new.t[0] - MIN_KNOT_SPACING, side="right"))
            right = int(np.searchsorted(old.t, new.t[-1] + MIN_KNOT_SPACING, side="left"))
            merged = _map(
                lambda f: np.concatenate((getattr(old, f)[:left], getattr(new, f), getattr(old, f)[right:]))
            )
        n = merged.t.size
        lo, hi = max(left - 1, 0), min(left + new.t.size, n - 1)
        C = np.concatenate((self._C[:lo], _segments(merged, lo, hi), self._C[right:]))
        drop = n - self.max_points
        if drop > 0:
            kept = merged
            merged, C = kept.select(slice(drop, None)), C[drop:]
        self._pts, self._C, self._t = merged, C, merged.t.tolist()

    def prune(self, t_before: float) -> None:
        """Drop points older than ``t_before`` except the one bracketing it (at least
        two points stay), so ``sample(t)`` for ``t ≥ t_before`` is unchanged, bit for bit
        (the kept segments' coefficients are kept, not recomputed).

        Costs O(kept) (a list slice and views); like every change here it rebinds the
        buffer's arrays and list instead of changing them in place (see :meth:`copy`)."""
        n = len(self._t)
        k = min(bisect_right(self._t, t_before) - 1, n - 2)
        if k <= 0 or self._pts is None:
            return
        self._pts = self._pts.select(slice(k, None))
        self._C = self._C[k:]
        self._t = self._t[k:]

    def copy(self) -> ReferenceBuffer:
        """A buffer with the same points, in O(1): it shares the arrays and the time list,
        which no method changes in place (:meth:`insert`, :meth:`prune` and :meth:`clear`
        rebind them). So a copy can be merged into and pruned on one thread while the
        original is sampled on another, and then swapped in with one assignment."""
        out = ReferenceBuffer.__new__(ReferenceBuffer)
        out.max_points, out._pts, out._t, out._C = self.max_points, self._pts, self._t, self._C
        return out

    def merged(
        self, pts: ReferencePoints, envelope: Envelope | None = None, tolerance: float = 0.05
    ) -> ReferenceBuffer:
        """A new buffer: this one with ``pts`` merged in; this one is unchanged (the
        controller node builds it off the control thread and swaps it in; the Supervisor's
        :meth:`on_reference` is this). The leading points held already bit for bit (:meth:`known_prefix`)
        are neither checked nor merged again (one of them is kept, so that the joining
        segment is checked), the rest pass :func:`check_points` with ``envelope``
        (raises :class:`ReferenceError`) and are inserted.
        """
        out = self.copy()
        k = out.known_prefix(pts)
        if k == np.asarray(pts.t).size:
            return out  # nothing new (a moving window's repeat)
        if k > 1:
            pts = pts.select(slice(k - 1, None))
        out.insert(check_points(pts, envelope, tolerance))
        return out

    def sample(self, t: float) -> Reference:
        """The reference at time ``t`` (s); raises LookupError when empty, ValueError for non-finite ``t``."""
        ts = self._t
        if not ts:
            raise LookupError("sample() on an empty ReferenceBuffer")
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"sample() needs a finite time, got {t!r}")
        P = self._pts
        assert P is not None  # points come with every time
        if len(ts) == 1 and t >= ts[0]:
            return Reference(
                P.position[0].copy(),
                P.velocity[0].copy(),
                P.acceleration[0].copy(),
                np.zeros(3),
                np.zeros(3),
                P.rotation[0].copy(),
                P.angular_velocity[0].copy(),
                P.angular_acceleration[0].copy(),
            )
        if t < ts[0] or t > ts[-1]:
            i = 0 if t < ts[0] else -1
            return Reference(
                P.position[i].copy(),
                np.zeros(3),
                np.zeros(3),
                np.zeros(3),
                np.zeros(3),
                P.rotation[i].copy(),
                np.zeros(3),
                np.zeros(3),
            )
        i = min(bisect_right(ts, t) - 1, len(ts) - 2)
        x = t - ts[i]
        x2, x3 = x * x, x * x * x
        B = np.array(
            [
                [1.0, x, x2, x3, x2 * x2, x3 * x2, 0, 0, 0, 0, 0, 0, 0],
                [0, 1.0, 2 * x, 3 * x2, 4 * x3, 5 * x2 * x2, 0, 0, 0, 0, 0, 0, 0],
                [0, 0, 2.0, 6 * x, 12 * x2, 20 * x3, 0, 0, 0, 0, 0, 0, 0],
                [0, 0, 0, 6.0, 24 * x, 60 * x2, 0, 0, 0, 0, 0, 0, 0],
                [0, 0, 0, 0, 24.0, 120 * x, 0, 0, 0, 0, 0, 0, 0],
                [0, 0, 0, 0, 0, 0, x, x2, x3, 0, 0, 0, 0],
                [0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, x, 0, 0],
                [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, x],
            ]
        )
        out = B @ self._C[i]
        return Reference(
            out[0], out[1], out[2], out[3], out[4], P.rotation[i] @ exp_so3(out[5]), out[6], out[7]
        )
