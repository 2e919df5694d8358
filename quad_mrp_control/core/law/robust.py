r"""What the certificate is robust to: the vehicle's declared uncertainty as conditions.

A vehicle file may declare how far the real vehicle may be from its model
(``vehicle.mass_uncertainty``, ``vehicle.inertia_uncertainty`` as fractions) and
the aerodynamics it may meet (``vehicle.parasitic_drag_max``,
``vehicle.rotor_drag_max``, ``vehicle.wind_max``; the plant of ``sim/plant.py``
flies the same forms). The law is built on the model; the rest reaches the
position loop as a force it must absorb with its integral, and the loops as a
gain and an inertia they were not tuned for. :func:`robust_conditions` turns the
declaration into named conditions, ``(name, lhs, rhs, relation, description)``,
which the certifier adds to the certificate (nothing is declared: none):

``robust_zeta``
    The law commands ``T = m̂ ‖up‖`` (``m̂`` the model's mass): a force ``m̂ up`` in
    its units, which the position integral adjusts. A vehicle of mass
    ``m = m̂ (1 + e)``, ``|e| ≤ u``, on the reference needs ``m (g e3 + p̈d)``: the
    integral must add ``e (g e3 + p̈d)``, at most ``u (g + Ka)``
    (``Ka = (Ka12² + Ka3²)^½``). A force ``F`` on the vehicle needs ``F/m̂`` of it:
    the modelled disturbance ``‖dp‖∞`` and the drag at the largest airspeed
    ``V = vtop + wmax`` (the reference's top speed,
    :meth:`~..reference.trajectory.Trajectory.top_speed`, plus the declared wind),
    at most ``max(c_D) V² + k_r (Σ √Ti) V`` with ``Σ √Ti ≤ 2 √T`` (Cauchy-Schwarz) at
    the heaviest vehicle's steady thrust ``T = m̂ (1 + u)(g + Ka)``. Their sum (a bound
    on every world component) must fit in :data:`LEVEL_MARGIN` of ``Mζ``: the
    integral must hold it with room left to move.
``robust_thrust``
    The heaviest vehicle's steady thrust plus the drag, ``m̂ (1 + u)(g + Ka) + F``,
    below the thrust the law can command, (40)'s ``m̂(g + √3(Mv + Mζ) + Ka)``
    (which the certificate holds below ``Tmax`` and the rotors).
``robust_<corner>_phase``, ``robust_<corner>_delay``
    The loop margins (``core/law/margins.py``) of the model's law on the two
    corners of the declared range: ``heavy`` (mass and inertia ``× (1 + u)``, the
    loops slowest) and ``light`` (``× (1 - u)``, the loops fastest); the worst loop
    of each against ``controller.min_phase_margin`` and the required delay margin.
"""

from __future__ import annotations

import math

from ..reference.trajectory import certified_envelope, make_trajectory
from .margins import _TITLES, LOOPS, compared, plant_margins, required_delay_margin
from .readings import reading_of, thrust_of_levels
from .saturation import Saturation

LEVEL_MARGIN = 0.9  # the worst steady disturbance fits in this much of Mζ


def declared(veh) -> bool:
    """True if the vehicle declares any uncertainty or aerodynamics to be certified for."""
    return (
        veh.mass_uncertainty > 0
        or veh.inertia_uncertainty > 0
        or veh.rotor_drag_max > 0
        or veh.wind_max > 0
        or any(c > 0 for c in veh.parasitic_drag_max)
    )


def airspeed_max(cfg) -> float:
    """``V = vtop + wmax``: the reference's top speed and the declared wind, m/s."""
    return make_trajectory(cfg).top_speed() + cfg.vehicle.wind_max


def drag_max(veh, airspeed: float, thrust: float) -> float:
    """A bound on the drag force, N: ``max(c_D) V² + k_r 2 √T V`` (module docstring)."""
    return max(veh.parasitic_drag_max) * airspeed**2 + veh.rotor_drag_max * 2.0 * math.sqrt(thrust) * airspeed


def robust_conditions(cfg, env, thrust_bound: float) -> list[tuple]:
    """The ``robust_*`` conditions of the module docstring for ``cfg``'s declared
    uncertainty, with the certified envelope ``env`` and (40)'s bound ``thrust_bound``
    (N); ``[]`` when nothing is declared."""
    veh, c = cfg.vehicle, cfg.controller
    if not declared(veh):
        return []
    m, g, u = veh.mass, veh.gravity, veh.mass_uncertainty
    Ka = math.hypot(env.K_a12, env.K_a3)
    V = airspeed_max(cfg)
    T_heavy = m * (1 + u) * (g + Ka)
    F = drag_max(veh, V, T_heavy)
    dp = max(abs(x) for x in cfg.simulation.force_disturbance)
    d = u * (g + Ka) + (dp + F) / m
    out = [
        (
            "robust_zeta",
            d,
            LEVEL_MARGIN * c.M_zeta,
            "<",
            f"u(g + Ka) + (‖dp‖∞ + drag)/m < {LEVEL_MARGIN:g} Mζ (mass ±{100 * u:g} %, "
            f"drag at {V:.3g} m/s: {F:.3g} N; the position integral absorbs the declared vehicle)",
        ),
        (
            "robust_thrust",
            T_heavy + F,
            thrust_bound,
            "<",
            "m(1+u)(g + Ka) + drag < (40)'s thrust bound (the heaviest declared vehicle can be held up)",
        ),
    ]
    pm_min, dm_min = float(c.min_phase_margin), float(required_delay_margin(cfg))
    uj = veh.inertia_uncertainty
    for corner, sign in (("heavy", 1.0), ("light", -1.0)):
        fm, fj = 1 + sign * u, 1 + sign * uj
        margins = plant_margins(cfg, fj, fm)
        where = f"mass × {fm:g}, inertia × {fj:g}"
        worst_pm = min(LOOPS, key=lambda n: compared(margins[n])[0])
        worst_dm = min(LOOPS, key=lambda n: compared(margins[n])[1])
        out.append(
            (
                f"robust_{corner}_phase",
                pm_min,
                compared(margins[worst_pm])[0],
                "<=",
                f"min_phase_margin <= phase margin, deg, of the {_TITLES[worst_pm]} (the worst) on {where}",
            )
        )
        out.append(
            (
                f"robust_{corner}_delay",
                dm_min,
                compared(margins[worst_dm])[1],
                "<=",
                f"required <= delay margin, s, of the {_TITLES[worst_dm]} (the worst) on {where}",
            )
        )
    return out


def mass_headroom(cfg) -> float:
    """The largest mass uncertainty ``u`` the vehicle's thrust margin allows under the
    certificate, whatever the gains: ``robust_zeta`` sets the least ``Mζ`` for ``u`` (with the
    declared drag and wind), (22b) the least ``Mv`` (``σv(Mv) > 2(bMp + Mζ)``), and the
    thrust the law can then command (``thrust_box``, (22d)) must stay below ``Tmax`` and
    ``Σ Ti,max`` with no torque at all (the allocation needs more). A bound from above:
    the gains, the margins and the torques only take from it (``robust_thrust`` holds with
    ``robust_zeta`` up to the envelope's shape). Bisection, to 1e-4."""

    veh, c = cfg.vehicle, cfg.controller
    env = certified_envelope(cfg)
    m, g = veh.mass, veh.gravity
    Ka = math.hypot(env.K_a12, env.K_a3)
    V = airspeed_max(cfg)
    dp = max(abs(x) for x in cfg.simulation.force_disturbance)
    ratio = Saturation(1.0, c.saturation).ratio  # M/σ(M) of the family
    cap = min(veh.thrust_max, sum(veh.rotor_thrust_max))

    def fits(u: float) -> bool:
        F = drag_max(veh, V, m * (1 + u) * (g + Ka))
        M_zeta = max((u * (g + Ka) + (dp + F) / m) / LEVEL_MARGIN, 1e-9)
        M_v = 2 * (c.b_Mp + M_zeta) * ratio
        T = thrust_of_levels(veh, env, M_v + M_zeta, reading_of(c))
        return M_v + M_zeta < g - env.K_a3 and T < cap

    lo, hi = 0.0, 0.5
    if not fits(lo):
        return 0.0
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo
