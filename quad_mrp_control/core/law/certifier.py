r"""Bounds certifier: the conditions of Sections 3–5 and the bounds they guarantee.

Given the gains, levels, saturation family, δ, the vehicle, the actuator
limits and the trajectory envelope (Ka12, Ka3, Kj, Ks, Kω, Kω̇), it
evaluates every inequality by name with both sides:

- (10a)–(10e) trajectory feasibility; (22a)–(22d) ISS of the position loop;
  the capacity of the integrals (``‖dp/m‖∞ < Mζ``, ``Mϵ > dMϑ``);
  Lemma 5's denominator; (40) thrust (the paper's reading) or ``thrust_box``
  (the sound one) and (51a)–(51c) torque against the actuator limits; rotor
  sufficiency; under the sound reading the joint allocation of the wrench
  (``allocation_*``); the ``robust_*`` conditions of the vehicle's declared
  uncertainty (``core/law/robust.py``).
- the bounds the law guarantees: ``thrust_max`` of (40) and ``torque_max``
  of (60), and Lemma 5's ``Λu̇, Λü, Λω, Λω̇``.

Reconstructions of garbled formulas
-----------------------------------
Lemma 5, ``Λü``. The proof bounds ``‖üp‖/‖up‖`` term by term in (44)'s
derivative with ``σv, σζ`` unsaturated (where the ratio is largest) over the
smallest ``‖up‖ ≥ D = g - Ka3 - σv(Mv) - σζ(Mζ)``. With
``c = σv(Mv)/2 + kp αp`` (the bound of ``|ż2|/kv``-type terms) the printed
four-term numerator reads

    T1 = kv² (βv + 2 φv c + c²/Mv)               from kv² σ''v ż2²
    T2 = kp² (Mv max(2φp, 1) + kv max(αp, βp)) + kp Mv²/(2 kv Mp)
    T3 = (kv² + kv kζ)(αv + c) + kζ kv αv        from kv σ'v z̈2 and ζ̈
    T4 = kζ² σv(Mv)²/Mζ + kζ kv (αζ - Mζ) + Ks   from kζ² σ''ζ ζ̇² and pd⁽⁴⁾

``Λü = (T1 + T2 + T3 + T4)/D``. In T2 the text shows ``Mv²`` in the first
product; ``Mv`` is read (dimensionally consistent, and it reproduces the
paper's ``τψ = 0.73``; ``Mv²`` would give 0.743). This printed bound omits
the cross term ``kv kp σ'v ⊙ σ'p ⊙ ṽ̇`` of ``üp`` (at most
``kv kp (αv + σv(Mv)/2)``); ``lambda_ddot='complete'`` adds it and is the
bound that really holds; ``'printed'`` (default) reproduces the paper's
Table 1 figures. Every report says which one it used.

(10), ``Λ*u̇`` and ``Λ*ü``. These pre-allocate actuation margins from the
infimum of the admissible levels (σv(Mv) → 2 bMp, unit gains), with the
family constant ``ρ = M/σ(M)``. The legible fragments of the print give

    Λ*u̇ = (2 ρ² bMp + bMp + Kj) / (g - Ka3 - 2 bMp)
    Λ*ü = (2 ρ² bMp (2 ρ³ + 2 + 4 ρ) + Ks) / (g - Ka3 - 2 bMp)

which is the literal reading of the fragments (the print is dimensionally
loose: unit gains are implicit). (10c)–(10e) are necessary conditions only;
the certificate of the torque bound is (51), which uses Lemma 5's constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..reference.trajectory import Envelope, certified_envelope, make_trajectory
from .allocation import Allocation
from .axis_bounds import iota_bound, omega_d_component_bounds
from .axis_bounds import sq as _sq
from .condition import Condition
from .margins import loop_margins, margin_conditions
from .readings import reading_of, thrust_of_levels
from .readings import sound as _sound
from .robust import robust_conditions
from .saturation import Saturation, per_axis


@dataclass(frozen=True)
class Certificate:
    """A config's conditions and bounds. ``conditions``, the bounds and ``lambdas`` are
    those of the file's own reading (what the law flies with); ``certified`` is whether the
    sound readings hold, which alone is a proof; ``holds`` whether the file's own reading
    holds (for a sound file the same). A file read as the paper's (``reading == "paper"``)
    that holds reproduces the paper's figures; ``sound_failing`` names what the sound
    reading refuses."""

    certified: bool  # the sound readings hold, the allocation of the wrench included
    thrust_max: float  # the thrust bound, N: thrust_box (sound reading) or (40) (the paper's)
    torque_max: tuple  # (60), N m per body axis
    lambdas: dict  # Λu̇, Λü, Λω, Λω̇ and the (10) constants
    envelope: Envelope
    conditions: list = field(default_factory=list)
    lambda_ddot: str = "printed"
    iota: str = "printed"  # the reading of ι (controller.iota)
    margins: dict = field(default_factory=dict)  # loop -> LoopMargins (core/law/margins.py)
    reading: str = "sound"  # the file's: sound or paper (reading_of)
    holds: bool = False  # every condition of the file's own reading holds
    sound_failing: tuple = ()  # reading paper: the Conditions the sound reading refuses
    thrust_min: float = 0.0  # the least thrust the law commands, N (allocation_lower)

    @property
    def failing(self) -> list:
        return [c for c in self.conditions if not c.holds]

    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def verdict(self) -> str:
        """One line: CERTIFIED, or the paper's reading beside the sound one, or what fails."""
        if self.certified and self.reading == "sound":
            return "CERTIFIED"
        if self.reading == "paper":
            sound = (
                "holds" if self.certified else "refused by " + ", ".join(c.name for c in self.sound_failing)
            )
            own = "holds" if self.holds else "fails " + ", ".join(c.name for c in self.failing)
            head = "PAPER'S READING HOLDS" if self.holds else "NOT CERTIFIED"
            return (
                f"{head}: paper's reading: {own}; sound reading: {sound} (only the sound reading is a proof)"
            )
        return "NOT CERTIFIED: fails " + ", ".join(c.name for c in self.failing)

    def as_dict(self) -> dict:
        return {
            "certified": self.certified,
            "reading": self.reading,
            "holds": self.holds,
            "sound_failing": [c.as_dict() for c in self.sound_failing],
            "verdict": self.verdict,
            "thrust_max": self.thrust_max,
            "thrust_min": self.thrust_min,
            "torque_max": list(self.torque_max),
            "lambda_ddot": self.lambda_ddot,
            "iota": self.iota,
            "lambdas": self.lambdas,
            "envelope": self.envelope.as_dict(),
            "conditions": [c.as_dict() for c in self.conditions],
            "margins": {k: m.as_dict() for k, m in self.margins.items()},
        }


def thrust_bound(cfg, env: Envelope | None = None, reading: str | None = None) -> float:
    """The thrust the law can command at most, N, for the certified envelope (``env``, default
    the config's): (40) under the paper's reading, the box's exact maximum (``thrust_box``)
    under the sound one (``readings.thrust_of_levels``); ``reading``: the config's when not
    given (:func:`reading_of`)."""
    c = cfg.controller
    env = certified_envelope(cfg) if env is None else env
    return thrust_of_levels(cfg.vehicle, env, c.M_v + c.M_zeta, reading or reading_of(c))


def torque_bounds(cfg, lam: dict) -> list:
    """(60): ``|τi| ≤ Ji Λω̇ + ½|Jk − Jj| Λω² + ιi`` per body axis, N m, with Lemma 5's
    constants ``lam`` (:func:`lemma5_constants`) and ι of the config's reading."""
    J = np.asarray(cfg.vehicle.inertia, float)
    iota = iota_bound(cfg.controller)
    out = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        # ½|Jk − Jj| Λω²: nothing for equal inertias, even with no bound on ωd (0 · inf)
        gyro = 0.5 * abs(J[k] - J[j]) * _sq(lam["Lambda_omega"]) if J[k] != J[j] else 0.0
        out.append(float(J[i] * lam["Lambda_omega_dot"] + gyro + iota[i]))
    return out


def least_thrust(cfg) -> float:
    """The least thrust at which every torque the law can command under the sound readings,
    (60), allocates with every rotor ≥ 0, N: the ``controller.thrust_min`` the allocation
    condition needs (``Allocation.least_thrust_for``)."""
    snd = _sound(cfg)
    lam = lemma5_constants(snd, certified_envelope(snd))
    return Allocation.of(cfg.vehicle).least_thrust_for(torque_bounds(snd, lam))


def lemma5_constants(cfg, env: Envelope, lambda_ddot: str | None = None) -> dict:
    """Λu̇, Λü, Λω, Λω̇ of Lemma 5 (see the module docstring)."""
    c = cfg.controller
    fam = c.saturation
    sp, sv, sz = Saturation(c.M_p, fam), Saturation(c.M_v, fam), Saturation(c.M_zeta, fam)
    g = cfg.vehicle.gravity
    kp, kv, kz = c.k_p, c.k_v, c.k_zeta
    D = g - env.K_a3 - sv.sigma_M - sz.sigma_M
    lu = (kv * (sv.alpha + sv.sigma_M / 2 + kp * sp.alpha) + kz * sv.sigma_M + env.K_j) / D
    cc = sv.sigma_M / 2 + kp * sp.alpha
    T1 = _sq(kv) * (sv.beta + 2 * sv.phi * cc + _sq(cc) / c.M_v)
    T2 = _sq(kp) * (c.M_v * max(2 * sp.phi, 1.0) + kv * max(sp.alpha, sp.beta)) + kp * _sq(c.M_v) / (
        2 * kv * c.M_p
    )
    T3 = (_sq(kv) + kv * kz) * (sv.alpha + cc) + kz * kv * sv.alpha
    T4 = _sq(kz) * _sq(sv.sigma_M) / c.M_zeta + kz * kv * (sz.alpha - c.M_zeta) + env.K_s
    mode = lambda_ddot or c.lambda_ddot
    extra = kv * kp * (sv.alpha + sv.sigma_M / 2) if mode == "complete" else 0.0
    lu2 = (T1 + T2 + T3 + T4 + extra) / D
    lw = math.sqrt(3 * _sq(lu) + _sq(env.K_omega))
    lwd = math.sqrt(3 * _sq(lu2 + lu * env.K_omega) + _sq(env.K_omega_dot))
    out = {"D": D, "Lambda_u_dot": lu, "Lambda_u_ddot": lu2, "Lambda_omega": lw, "Lambda_omega_dot": lwd}
    if mode == "complete":
        # Λω, Λω̇ as printed are not bounds: the exact ωd3 carries the twist of Rs and the
        # corrected (43) a −2 x3 (ωd1, ωd2) term they omit; the complete reading bounds ‖ωd‖,
        # ‖ω̇d‖ by the components' derived bounds (docs/per_axis_bounds.md, core/law/axis_bounds.py)
        comp = omega_d_component_bounds(cfg, env, out)
        out["Lambda_omega"] = math.hypot(comp["derived_omega_12"], comp["derived_omega_i"][2])
        out["Lambda_omega_dot"] = math.hypot(comp["derived_omega_dot_12"], comp["derived_omega_dot_i"][2])
        out["printed_Lambda_omega"], out["printed_Lambda_omega_dot"] = lw, lwd
    return out


def certify(cfg, lambda_ddot: str | None = None) -> Certificate:
    """Evaluate every condition for ``cfg`` under its own reading (``lambda_ddot`` in place of
    the config's when given), and under the sound readings when that is not them; see the
    module docstring and :class:`Certificate`."""
    reading = reading_of(cfg.controller, lambda_ddot)
    own = _certify(cfg, lambda_ddot, reading)
    if reading == "sound":
        return own
    sound = _certify(_sound(cfg), None, "sound")
    return replace(
        own,
        certified=sound.certified,
        reading="paper",
        sound_failing=tuple(sound.failing),
    )


def allocation_conditions(cfg, thrust_hi: float, torque_bound, D_up: float) -> list[tuple]:
    """The wrench the law can command, allocated (9): every rotor in ``[0, Ti,max]`` for every
    thrust in ``[T_lo, T_hi]`` and torque ``|τi| ≤ (60)i`` together (``Allocation.wrench_extremes``:
    exact over that box). ``T_hi`` is :func:`thrust_bound` (or ``Tmin`` above it); ``T_lo`` the
    thrust the law can least command: ``max(Tmin, m D_up)`` with the paper's thrust
    (``D_up = g − Ka3 − Mv − Mζ``, a lower bound on ``up3``),
    ``Tmin`` with the projected one (0 when inverted). ``(name, lhs, rhs, relation, description)``."""
    c, veh = cfg.controller, cfg.vehicle
    alloc = Allocation.of(veh)
    t_min = float(c.thrust_min)
    # ‖up‖ ≥ up3 > g − Ka3 − Mv − Mζ (each |σ| below its level; Lemma 5's D has σ(M), a reading)
    t_lo = t_min if c.thrust == "projected" else max(t_min, veh.mass * D_up)
    t_hi = max(thrust_hi, t_min)
    lo, hi = alloc.wrench_extremes(t_lo, t_hi, torque_bound)
    cap = np.asarray(veh.rotor_thrust_max, float)
    up = int(np.argmax(hi - cap))
    down = int(np.argmin(lo))
    need = alloc.least_thrust_for(torque_bound)
    return [
        (
            "allocation_upper",
            hi[up],
            cap[up],
            "<=",
            f"rotor {up + 1} of A⁻¹[T; τ] <= T{up + 1},max for every T <= {t_hi:.4g} N (thrust_box) and "
            f"|τ| <= (60) together",
        ),
        (
            "allocation_lower",
            0.0,
            lo[down],
            "<=",
            f"0 <= rotor {down + 1} of A⁻¹[T; τ] for every T >= {t_lo:.4g} N and |τ| <= (60) together "
            f"(the torques need T >= {need:.4g} N: controller.thrust_min"
            + (", thrust: projected commands 0 when inverted)" if c.thrust == "projected" else ")"),
        ),
        (
            "thrust_min_below_tracking",
            t_min,
            veh.mass * D_up,
            "<",
            "controller.thrust_min < m(g - Ka3 - Mv - Mζ), the least thrust (16) commands: the floor acts "
            "only where the projection takes the thrust away (tilted, inverted), never on the paper's law",
        ),
    ]


def _certify(cfg, lambda_ddot: str | None, reading: str) -> Certificate:
    """:func:`certify` under one reading; the sound one adds the allocation of the wrench."""
    c, veh = cfg.controller, cfg.vehicle
    fam = c.saturation
    sp, sv = Saturation(c.M_p, fam), Saturation(c.M_v, fam)
    g, m = veh.gravity, veh.mass
    J = np.asarray(veh.inertia, float)
    env = certified_envelope(cfg)
    own = make_trajectory(cfg).envelope()
    rho = sv.ratio
    bMp = c.b_Mp
    Ka = math.hypot(env.K_a12, env.K_a3)
    conds: list[Condition] = []

    def add(name, lhs, rhs, rel, desc):
        conds.append(Condition(name, float(lhs), float(rhs), rel, desc))

    outside = env.covers(own)
    add(
        "envelope",
        float(len(outside)),
        0.0,
        "<=",
        "the configured trajectory lies inside the certified envelope"
        + (f" (exceeds: {', '.join(outside)})" if outside else ""),
    )

    # (10) trajectory feasibility, with the reconstructed Λ*u̇, Λ*ü
    Ds = g - env.K_a3 - 2 * bMp
    lus = (2 * _sq(rho) * bMp + bMp + env.K_j) / Ds
    lu2s = (2 * _sq(rho) * bMp * (2 * rho * _sq(rho) + 2 + 4 * rho) + env.K_s) / Ds
    nu_w = (3 * _sq(lus) + _sq(env.K_omega)) / 2
    nu_wd = math.sqrt(3 * _sq(lu2s + lus * env.K_omega) + _sq(env.K_omega_dot))
    add("10a", 2 * bMp * rho, g - env.K_a3, "<", "2 bMp M/σ(M) < g - Ka3")
    add(
        "10b",
        m * (g + Ka + 2 * math.sqrt(3) * bMp * rho),
        veh.thrust_max,
        "<",
        "m(g + (Ka12²+Ka3²)^½ + 2√3 bMp M/σ(M)) < Tmax (actuator)",
    )
    axes = ("phi", "theta", "psi")
    for i, (lbl, ax) in enumerate(zip(("10c", "10d", "10e"), axes)):
        j, k = [a for a in range(3) if a != i]
        add(
            lbl,
            J[i] * nu_wd + abs(J[k] - J[j]) * nu_w + per_axis(c.d_Mtheta)[i],
            veh.torque_max[i],
            "<",
            f"J{i + 1} ν*ω̇ + |J{k + 1} - J{j + 1}| ν*ω + dMϑ < τ{ax},max (actuator)",
        )

    # (22) ISS of the position loop
    add("22a", c.M_p, c.M_v, "<", "Mp < Mv")
    add(
        "22b",
        2 * max(bMp + c.M_zeta, c.k_p * (c.M_v / c.k_v + c.M_p)),
        sv.sigma_M,
        "<",
        "2 max(bMp + Mζ, kp(Mv/kv + Mp)) < σv(Mv)",
    )
    add(
        "22c",
        max(4 * c.k_p * _sq(c.M_p) / sp.sigma_M, c.M_v) / sp.sigma_M,
        c.k_v,
        "<",
        "max(4 kp Mp²/σp(Mp), Mv)/σp(Mp) < kv",
    )
    add(
        "22d_vertical",
        c.M_v + c.M_zeta,
        g - env.K_a3,
        "<",
        "Mv + Mζ < ρa1 = g - Ka3 (positive vertical thrust)",
    )
    rho_a2 = veh.thrust_max - m * (g + Ka)
    if reading == "paper":  # the sound reading checks the thrust the law can command: thrust_box
        add(
            "22d_thrust",
            c.M_v + c.M_zeta,
            rho_a2 / (math.sqrt(3) * m),
            "<",
            "Mv + Mζ < ρa2/(√3 m), ρa2 = Tmax - m(g + (Ka12²+Ka3²)^½)",
        )

    # integral capacities
    dp = np.asarray(cfg.simulation.force_disturbance, float)
    dth = np.asarray(cfg.simulation.torque_disturbance, float)
    add(
        "zeta_capacity",
        float(np.max(np.abs(dp))) / m,
        c.M_zeta,
        "<",
        "‖dp/m‖∞ < Mζ (the position integral absorbs the modelled force disturbance)",
    )
    d_th = np.asarray(per_axis(c.d_Mtheta))
    tight = int(np.argmax(d_th / np.asarray(per_axis(c.M_eps))))  # the axis with the least room
    add(
        "eps_capacity",
        d_th[tight],
        per_axis(c.M_eps)[tight],
        "<",
        f"dMϑ,i < Mϵ,i (on every axis; worst {axes[tight]})",
    )
    cover = int(np.argmax(np.abs(dth) - d_th))
    add(
        "d_Mtheta_covers_model",
        float(abs(dth[cover])),
        float(d_th[cover]),
        "<=",
        f"|dϑ,i| of the modelled torque disturbance <= dMϑ,i (worst {axes[cover]})",
    )

    # Lemma 5 and the bounds (40), (60)
    lam = lemma5_constants(cfg, env, lambda_ddot)
    add("lemma5_denominator", 0.0, lam["D"], "<", "0 < D = g - Ka3 - σv(Mv) - σζ(Mζ)")
    T_bound = thrust_bound(cfg, env, reading)  # (40), or its box form
    if reading == "paper":
        add(
            "40_thrust", T_bound, veh.thrust_max, "<", "m(g + √3(Mv + Mζ) + (Ka12²+Ka3²)^½) < Tmax (actuator)"
        )
    else:
        add(
            "thrust_box",
            T_bound,
            veh.thrust_max,
            "<",
            "m((Ka12 + √2(Mv + Mζ))² + (g + Ka3 + Mv + Mζ)²)^½ < Tmax (actuator): the most the law "
            "can command, (40) and (22d)'s ρa2 without the √3 of a box's norm",
        )
    iota = iota_bound(c)
    torque_bound = torque_bounds(cfg, lam)  # (60)
    for i, (lbl, ax, b) in enumerate(zip(("51a", "51b", "51c"), axes, torque_bound)):
        j, k = [a for a in range(3) if a != i]
        add(
            lbl,
            b,
            veh.torque_max[i],
            "<",
            f"J{i + 1} Λω̇ + ½|J{k + 1} - J{j + 1}| Λω² + ι < τ{ax},max (actuator)",
        )

    margins = loop_margins(cfg)  # the loops linearised about hover: phase and delay margins
    conds += margin_conditions(cfg, margins)

    alloc = Allocation.of(veh)
    for name, lhs, rhs in alloc.sufficiency(veh.thrust_max, veh.torque_max):
        add(name.split(":")[0], lhs, rhs, "<=", name.split(": ", 1)[1])

    # the vehicle's declared uncertainty and aerodynamics (core/law/robust.py); none declared: none
    for name, lhs, rhs, rel, desc in robust_conditions(cfg, env, T_bound):
        add(name, lhs, rhs, rel, desc)
    if reading == "sound":  # the paper checks each axis alone (rotor_*), never the wrench
        D_up = g - env.K_a3 - c.M_v - c.M_zeta
        for name, lhs, rhs, rel, desc in allocation_conditions(cfg, T_bound, torque_bound, D_up):
            add(name, lhs, rhs, rel, desc)

    lam.update(
        {
            "iota": iota,
            "Lambda_u_dot_star": lus,
            "Lambda_u_ddot_star": lu2s,
            "nu_omega_star": nu_w,
            "nu_omega_dot_star": nu_wd,
        }
    )
    holds = all(cd.holds for cd in conds)
    return Certificate(
        holds and reading == "sound",
        T_bound,
        tuple(torque_bound),
        lam,
        env,
        conds,
        lambda_ddot or c.lambda_ddot,
        c.iota,
        margins,
        reading,
        holds,
        (),
        float(c.thrust_min),
    )
