r"""Per-component bounds on ωd and ω̇d (derivation in docs/per_axis_bounds.md).

Lemma 5 bounds the whole vectors, ``‖ωd‖ ≤ Λω`` and ``‖ω̇d‖ ≤ Λω̇``, and (51)/(60)
charge every body axis with them. This module bounds each component of ωd and ω̇d
(in the body frame of ``Rd``, as :mod:`.desired_attitude` computes them) from the same
ingredients:

- Lemma 5's premises: ``|u̇p,i| ≤ Λu̇ ‖up‖`` and ``|üp,i| ≤ Λü ‖up‖`` per *world*
  component, hence ``‖u̇p‖/‖up‖ ≤ U1 = √3 Λu̇`` and ``‖üp‖/‖up‖ ≤ U2 = √3 Λü``;
- the reference's ``‖ωr‖ ≤ Kω``, ``‖ω̇r‖ ≤ Kω̇``;
- the largest tilt ``θα`` of the thrust direction ``α = up/‖up‖`` from e3 that (19) allows,
  ``tan θα ≤ (√2 (Mv + Mζ) + Ka12)/(g − Ka3 − Mv − Mζ)``, and the largest angle ``θr``
  between ``Rr e3`` and e3 (0 for the package's references ``Rr = Rz(ψd)``), so that the
  angle θ between α and ``Rr e3`` is at most ``θα + θr``; ``t = tan(θ/2)``.

With ``n = ‖up‖``, ``x = Rdᵀu̇p/n``, ``y = Rdᵀüp/n``, ``a = ‖(ωd1, ωd2)‖ = ‖α̇‖``,
``b = |x3|`` (``a² + b² ≤ U1²``):

- (42): ``(ωd1, ωd2) = (−x2, x1)``, so ``|ωd1|, |ωd2| ≤ a ≤ Λ12 = Λu̇ (3 − c²)^½``,
  ``c = max(0, cos θα − √2 sin θα)`` (the box corner least aligned with α);
- (43), corrected: ``(ω̇d1, ω̇d2) = (−y2, y1) + ωd3 (ωd2, −ωd1) − 2 x3 (ωd1, ωd2)``, so
  ``|ω̇d1|, |ω̇d2| ≤ Y12 + max a ((K + t' a)² + 4 b²)^½`` with ``Y12 = Λü (3 − c²)^½``
  and ``|ωd3| ≤ K + t' a``;
- third components, ``yaw_rate: paper``: ``ωd3 = e3ᵀωr``, ``ω̇d3 = e3ᵀω̇r``: ``Kω``, ``Kω̇``;
- ``yaw_rate: exact``: ``ωd3 = ωr3 + [α·(b×ḃ) − b·(α×α̇)]/(1 + cos θ)`` (``b = Rr e3``),
  so ``|ωd3| ≤ Kω + t a`` (pure yaw; ``Kω/cos(θ/2) + t a`` in general), and
  ``|ω̇d3| ≤ Kω̇ + t Y12 + max(2 t a b + t² a²)`` (pure yaw; general: more terms in Kω).

Each returned bound is also capped by Lemma 5's whole-vector Λ (the issue's rule); the
uncapped ``derived_*`` values are returned as well, because the cap rests on Lemma 5's own
claims (its Λω̇ follows the printed (43), which lacks the −2 x3 (ωd1, ωd2) term, and its
Λω takes ωd3 = e3ᵀωr), not on this derivation. Plain math, no ROS.
"""

from __future__ import annotations

import math

from ..reference.trajectory import Envelope
from .saturation import per_axis

_SQRT2 = math.sqrt(2.0)
_SQRT3 = math.sqrt(3.0)


def sq(x: float) -> float:
    """x², inf rather than OverflowError (``**`` raises; ``*`` does not): an extreme but
    finite config (a level of 1e-300 divides to 1e300) must still get an answer, NOT
    CERTIFIED, not a traceback (the controller_node's start and its set_parameters)."""
    return x * x


def iota_bound(c) -> tuple:
    """ι of (60) per body axis: the bound on ``|(T(ϑ̃)ᵀσϑ + σω + σϵ)i|`` with ‖ϑ̃‖ ≤ 1 + δ.

    ``printed`` (``controller.iota``, the default): ``(1 + (1+δ)²) Mϑ,i/4 + Mω,i + Mϵ,i``,
    the paper's. It is not a bound: T(ϑ̃)ᵀ (4) mixes the axes, and ``|(T(ϑ̃)ᵀσϑ)i|`` reaches
    0.915 Mϑ at equal levels against the printed 0.531 Mϑ (docs/per_axis_bounds.md).
    ``sound``: ``(1 + (1+δ)²) ‖Mϑ‖/4 + Mω,i + Mϵ,i``; each column of T(ϑ̃) has the norm
    ``(1 + ‖ϑ̃‖²)/4`` (T is a multiple of a rotation), and ``|σϑ,j| < Mϑ,j``."""
    M_theta, M_omega, M_eps = (per_axis(x) for x in (c.M_theta, c.M_omega, c.M_eps))
    t = (1 + sq(1 + c.delta)) / 4
    if c.iota == "sound":
        s = t * math.sqrt(sum(sq(m) for m in M_theta))
        return tuple(s + w + e for w, e in zip(M_omega, M_eps))
    return tuple(t * m + w + e for m, w, e in zip(M_theta, M_omega, M_eps))


def thrust_tilt_bound(cfg, env: Envelope) -> float:
    """Sup of the angle between ``α = up/‖up‖`` and e3 over every state (rad).

    (19): ``up = −σv(kv z2) − σζ(kζ ζ) + g e3 + p̈d`` with ``|σv| < Mv``, ``|σζ| < Mζ``
    per component: ``‖(up1, up2)‖ ≤ H = √2 (Mv + Mζ) + Ka12`` and
    ``up3 ≥ V = g − Ka3 − Mv − Mζ``; ``tan θα ≤ H/V`` when ``V > 0`` ((22d), vertical
    part), else α may point down and the bound is π.
    """
    c = cfg.controller
    h = _SQRT2 * (c.M_v + c.M_zeta) + env.K_a12
    v = cfg.vehicle.gravity - env.K_a3 - c.M_v - c.M_zeta
    return math.atan2(h, v) if v > 0.0 else math.pi


def _corner_factor(tilt: float) -> float:
    """``max ‖P⊥α w‖ / ‖w‖∞`` over ``w`` in a box and α within ``tilt`` of e3:
    ``(3 − c²)^½``, ``c = max(0, cos θα − √2 sin θα)`` (the quadratic form ``wᵀ(I − ααᵀ)w``
    is convex: its maximum is at a corner ``s ∈ {±1}³``, and ``min |α·s| ≥ α3 − |α1| − |α2|``)."""
    cmin = max(0.0, math.cos(tilt) - _SQRT2 * math.sin(tilt)) if tilt < math.pi / 2 else 0.0
    return math.sqrt(3.0 - cmin * cmin)


def _max_cross(t: float, U: float, a_max: float) -> float:
    """``max (2 t a b + t² a²)`` over ``a² + b² ≤ U²``, ``0 ≤ a ≤ a_max``.

    On ``a = U sin φ``, ``b = U cos φ``: ``U²(t²/2 + t sin 2φ − (t²/2) cos 2φ)``, largest at
    ``2φ* = atan2(t, −t²/2)``; below ``φ*`` it increases, so ``φ = min(φ*, asin(a_max/U))``.
    """
    if U <= 0.0 or t == 0.0:
        return 0.0
    if math.isinf(t):
        return math.inf
    phi = min(0.5 * math.atan2(t, -0.5 * t * t), math.asin(min(1.0, a_max / U)))
    s, co = math.sin(phi), math.cos(phi)
    return U * U * (t * t * s * s + 2.0 * t * s * co)


def _max_rate_product(K: float, t: float, U: float, a_max: float) -> float:
    """``max a ((K + t a)² + 4 b²)^½`` over ``a² + b² ≤ U²``, ``0 ≤ a ≤ a_max`` (the
    ``ωd3 (ωd2, −ωd1) − 2 x3 (ωd1, ωd2)`` part of the corrected (43); the two vectors are
    orthogonal, ``|ωd3| ≤ K + t a``).

    With ``b² = U² − r²``, ``h(r) = r²((K + t r)² + 4(U² − r²))`` has
    ``dh/d(r²) = K² + 4U² + 3 K t r + (2t² − 8) r²``: for ``t < 2`` one positive root ``r*``
    (h rises, then falls), for ``t ≥ 2`` none (h rises); take ``r = min(r*, a_max, U)``.
    """
    if math.isinf(t) or math.isinf(K) or math.isinf(U):
        return math.inf
    r_max = min(a_max, U)
    if t < 2.0:
        q = 8.0 - 2.0 * t * t
        r_star = (3.0 * K * t + math.sqrt(9.0 * K * K * t * t + 4.0 * q * (K * K + 4.0 * U * U))) / (2.0 * q)
        r = min(r_star, r_max)
    else:
        r = r_max
    return math.sqrt(max(0.0, r * r * ((K + t * r) ** 2 + 4.0 * (U * U - r * r))))


def omega_d_component_bounds(
    cfg,
    env: Envelope,
    lam: dict,
    *,
    yaw_rate: str | None = None,
    reference_tilt: float = 0.0,
    tilt_max: float | None = None,
) -> dict:
    """Per-component bounds ``Λω,i ≥ sup|ωd,i|`` and ``Λω̇,i ≥ sup|ω̇d,i|`` (i = 1, 2, 3).

    ``env`` is ``certified_envelope(cfg)``, ``lam`` is ``lemma5_constants(cfg, env)``.
    ``yaw_rate`` (default ``cfg.controller.yaw_rate``): ``'exact'`` or ``'paper'``.
    ``reference_tilt``: the largest angle between ``Rr e3`` and e3 (0: ``Rr`` a pure yaw,
    as every trajectory of :mod:`..reference.trajectory`; Assumption 2 alone allows π/2).
    ``tilt_max``: a smaller bound on α's tilt from e3 than :func:`thrust_tilt_bound`, for a
    region the caller has certified otherwise (default: the bound over every state).

    Returns ``Lambda_omega_i``, ``Lambda_omega_dot_i`` (3-tuples, each capped by Lemma 5's
    ``Lambda_omega``, ``Lambda_omega_dot``), ``Lambda_omega_12``, ``Lambda_omega_dot_12``
    (bounds on ``‖(ωd1, ωd2)‖``, ``‖(ω̇d1, ω̇d2)‖``), the uncapped ``derived_*`` values,
    ``capped_omega``/``capped_omega_dot`` (where Lemma 5's value is the smaller) and the
    angles used (``tilt_max``, ``theta_max``, ``tan_half_theta``).
    """
    mode = yaw_rate or cfg.controller.yaw_rate
    if mode not in ("exact", "paper"):
        raise ValueError(f"yaw_rate must be 'exact' or 'paper', got {mode!r}")
    lu, lu2 = lam["Lambda_u_dot"], lam["Lambda_u_ddot"]
    whole_w, whole_wd = lam["Lambda_omega"], lam["Lambda_omega_dot"]
    if not lam["D"] > 0.0:  # Lemma 5 gives no bound (its denominator D ≤ 0): neither does this
        lu = lu2 = whole_w = whole_wd = math.inf
    Kw, Kwd = env.K_omega, env.K_omega_dot
    U1, U2 = _SQRT3 * lu, _SQRT3 * lu2  # Lemma 5: ‖u̇p‖/n ≤ √3 Λu̇, ‖üp‖/n ≤ √3 Λü
    tilt = thrust_tilt_bound(cfg, env) if tilt_max is None else float(tilt_max)
    theta = min(math.pi, tilt + float(reference_tilt))  # angle(α, Rr e3) ≤ θα + θr
    t = math.tan(theta / 2.0) if theta < math.pi else math.inf
    pure_yaw = reference_tilt == 0.0  # Rr e3 = e3 throughout ⇒ ωr1 = ωr2 = ω̇r1 = ω̇r2 = 0
    inv_cos = 1.0 if pure_yaw else (1.0 / math.cos(theta / 2.0) if theta < math.pi else math.inf)
    k = _corner_factor(tilt)
    L12 = lu * k  # (42): ‖(ωd1, ωd2)‖ = ‖P⊥α u̇p‖/n
    Y12 = lu2 * k  # ‖(y1, y2)‖ = ‖P⊥α üp‖/n

    if mode == "paper":  # (42), (43) as printed: ωd3 = e3ᵀωr, ω̇d3 = e3ᵀω̇r
        W3, W3d = Kw, Kwd
        K_rate, t_rate = Kw, 0.0
    else:  # exact twist of Rs: ωd3 = ωr3 + [α·(b×ḃ) − b·(α×α̇)]/(1 + cos θ)
        K3 = Kw * inv_cos  # |ωr3| + t‖ωr12‖ ≤ ‖ωr‖/cos(θ/2); = Kω for a pure yaw
        W3 = K3 + t * L12 if math.isfinite(t) else math.inf
        K_rate, t_rate = K3, t
        # ω̇d3 − ω̇r3 = Ṅ/(1 + cos θ) − N (d cos θ/dt)/(1 + cos θ)², term by term
        W3d = Kwd * inv_cos + t * Y12 + _max_cross(t, U1, L12)
        if not pure_yaw and math.isfinite(t):  # the ḃ, b̈ terms of a tilting Rr
            W3d += t * Kw * Kw / 2.0 + L12 * Kw * (inv_cos + 2.0 * t * t) + t * t * Kw * Kw
    # (43) corrected: (ω̇d1, ω̇d2) = (−y2, y1) + ωd3 (ωd2, −ωd1) − 2 x3 (ωd1, ωd2)
    Wd12 = Y12 + _max_rate_product(K_rate, t_rate, U1, L12)

    derived_w = (L12, L12, W3)
    derived_wd = (Wd12, Wd12, W3d)
    return {
        "yaw_rate": mode,
        "Lambda_omega_i": tuple(min(b, whole_w) for b in derived_w),
        "Lambda_omega_dot_i": tuple(min(b, whole_wd) for b in derived_wd),
        "Lambda_omega_12": min(L12, whole_w),
        "Lambda_omega_dot_12": min(Wd12, whole_wd),
        "derived_omega_i": derived_w,
        "derived_omega_dot_i": derived_wd,
        "derived_omega_12": L12,
        "derived_omega_dot_12": Wd12,
        "capped_omega": tuple(b > whole_w for b in derived_w),
        "capped_omega_dot": tuple(b > whole_wd for b in derived_wd),
        "tilt_max": tilt,
        "theta_max": theta,
        "tan_half_theta": t,
        "reference_tilt": float(reference_tilt),
        "U_dot": U1,
        "U_ddot": U2,
    }


def _mix(v_par: float, v_perp: float, angle: float) -> float:
    """``max |u·v|`` over unit ``u`` within ``angle`` of an axis ``e`` and ``v`` with
    ``|e·v| ≤ v_par``, ``‖v − (e·v)e‖ ≤ v_perp``: ``v_par cos φ + v_perp sin φ`` at
    ``φ = min(angle, atan2(v_perp, v_par))`` (its peak is ``(v_par² + v_perp²)^½``)."""
    phi = min(angle, math.atan2(v_perp, v_par))
    return v_par * math.cos(phi) + v_perp * math.sin(phi)


def per_axis_torque_bounds(
    cfg, comp: dict, lam: dict, attitude_error: float = 0.0, iota: tuple | None = None
) -> tuple:
    """(60) per axis with the per-component bounds, for ``R̃ = Rdᵀ R`` within
    ``attitude_error`` (rad) of I.

    The feed-forward (48) acts on ``ω̄ = R̃ᵀωd`` and ``R̃ᵀω̇d``: ``(R̃ᵀv)i = (R̃ei)·v``, and
    ``R̃ei`` is within the error angle of ``ei``, so component i sees at most
    :func:`_mix` of ``v``'s bound along ``ei`` and across it; the gyroscopic term is
    ``|Jk − Jj| |ω̄j ω̄k|`` with ``|ω̄j ω̄k| ≤ min(|ω̄j||ω̄k|, ½‖(ω̄j, ω̄k)‖², ½Λω²)``. For the
    yaw axis only the thrust-axis error (angle between ``R e3`` and ``Rd e3``) enters. At
    an error of π (any attitude: the global statement) this is Lemma 5's (60) again.
    ``iota``: ι of (60) per axis (default: the certifier's ``iota_bound``).
    Returns the three left sides ``Ji·|R̃ᵀω̇d|i + |Jk − Jj| |ω̄j ω̄k| + ιi`` (N m).
    """
    if iota is None:
        iota = iota_bound(cfg.controller)
    J = [float(x) for x in cfg.vehicle.inertia]
    w, wd = comp["Lambda_omega_i"], comp["Lambda_omega_dot_i"]
    w12, wd12 = comp["Lambda_omega_12"], comp["Lambda_omega_dot_12"]
    whole_w, whole_wd = lam["Lambda_omega"], lam["Lambda_omega_dot"]
    perp_w = (math.hypot(w12, w[2]), math.hypot(w12, w[2]), w12)  # bound on ‖v‖ across ei
    perp_wd = (math.hypot(wd12, wd[2]), math.hypot(wd12, wd[2]), wd12)
    phi = float(attitude_error)
    out = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        acc = min(_mix(wd[i], perp_wd[i], phi), whole_wd)  # |(R̃ᵀω̇d)i|
        wj, wk = min(_mix(w[j], perp_w[j], phi), whole_w), min(_mix(w[k], perp_w[k], phi), whole_w)
        pair = min(_mix(w12 if i == 2 else math.hypot(w[j], w[k]), w[i], phi), whole_w)  # ‖(ω̄j, ω̄k)‖
        prod = min(wj * wk, 0.5 * pair * pair, 0.5 * whole_w * whole_w)
        out.append(J[i] * acc + abs(J[k] - J[j]) * prod + float(iota[i]))
    return tuple(out)
