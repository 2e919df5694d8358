"""The full tracking controller: position loop → Rd, ωd, ω̇d → attitude loop.

Public API (users embed the controller in their own loop)::

    cfg = load_config("config/paper_sim.yaml")
    ctrl = TrackingController(cfg)
    traj = make_trajectory(cfg)
    cmd = ctrl.update(t, VehicleState(position=p, velocity=v, rotation=R,
                                      angular_velocity=w), traj.sample(t))

Frames: position and velocity in the world frame (ENU), ``rotation`` the
body (FLU) → world matrix, ``angular_velocity`` in the body frame. The
integral states ``ζ`` (world) and ``ϵ̃`` (body) are advanced by forward
Euler over the interval since the previous update (``ẋ`` of the previous
step held), so the first call integrates nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..reference.trajectory import Reference
from .allocation import Allocation
from .attitude import attitude_floats
from .certifier import thrust_bound
from .desired_attitude import desired_attitude_floats
from .hybrid_mrp import HybridMRP
from .position import position_floats
from .rotation import mtm3
from .saturation import law_saturations, per_axis


class InputError(ValueError):
    """A non-finite or inconsistent input; the controller state is left unchanged.

    ``field`` names the offending input (``state.rotation``,
    ``pose.pose.orientation``, ...) so that callers can count rejections.
    """

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class VehicleState:
    position: np.ndarray  # p, world, m
    velocity: np.ndarray  # v, world, m/s
    rotation: np.ndarray  # R, body → world
    angular_velocity: np.ndarray  # ω, body, rad/s


@dataclass(frozen=True)
class CheckedState(VehicleState):
    """A :class:`VehicleState` known good: float arrays of shapes (3,), (3,), (3, 3), (3,),
    finite, ``rotation`` a rotation. :func:`check_state` returns one and takes one as it is,
    so a state is checked once on its way to the law: by :func:`check_state`, or by the
    shell's conversion of a message, which names the message's fields
    (``ros/convert.odometry_fields_to_state``)."""


@dataclass(frozen=True)
class Actuation:
    """What goes to the actuators: the wrench and the rotor thrusts it allocates to."""

    thrust: float  # T (16), N
    torque: np.ndarray  # τ (47), N m, body
    rotor_thrusts: np.ndarray  # allocation (9), clipped to [0, Ti,max], N
    rotor_saturated: bool  # True when the clip changed a rotor thrust


@dataclass(frozen=True)
class LawTerms:
    """The law's terms behind one command (diagnostics; nothing here is actuated)."""

    sigma_p: np.ndarray  # σp(kp p̃) (13)
    sigma_v: np.ndarray  # σv(kv z2) (14)
    sigma_zeta: np.ndarray  # σζ(kζ ζ) (15)
    sigma_theta: np.ndarray  # σϑ(kϑ ϑ̃) (47)
    sigma_omega: np.ndarray  # σω(kω ω̃) (47)
    sigma_eps: np.ndarray  # σϵ(kϵ ϵ̃) (47)
    p_err: np.ndarray  # p̃, m, world
    v_err: np.ndarray  # ṽ, m/s, world
    theta_err: np.ndarray  # ϑ̃, the hybrid MRP error (45)
    omega_err: np.ndarray  # ω̃, rad/s, body
    mrp_set: int  # m: +1 original, -1 shadow
    jumps: int  # hybrid jumps so far
    R_d: np.ndarray  # Rd, body → world
    omega_d: np.ndarray  # ωd, rad/s, body of Rd
    omega_d_dot: np.ndarray  # ω̇d, rad/s², body of Rd
    u_p: np.ndarray  # up (16), m/s², world
    zeta: np.ndarray  # ζ, world
    eps: np.ndarray  # ϵ̃, body


@dataclass(frozen=True)
class Command:
    """Control output at time ``t`` (s): ``actuation`` for the vehicle, ``terms`` for the
    diagnostics; ``cmd.thrust``, ``cmd.torque`` and ``cmd.rotor_thrusts`` read the first."""

    t: float
    mode: str  # 'tracking', 'attitude' (the law); the Supervisor's modes
    actuation: Actuation
    terms: LawTerms

    @property
    def thrust(self) -> float:
        return self.actuation.thrust

    @property
    def torque(self) -> np.ndarray:
        return self.actuation.torque

    @property
    def rotor_thrusts(self) -> np.ndarray:
        return self.actuation.rotor_thrusts

    @property
    def rotor_saturated(self) -> bool:
        return self.actuation.rotor_saturated


def _check(name: str, x, shape) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {a.shape}", field=name)
    if not np.isfinite(a).all():
        raise InputError(f"{name} must be finite, got {a.tolist()}", field=name)
    return a


def _check_many(fields) -> tuple[list[np.ndarray], list[list]]:
    """:func:`_check` of each ``(name, value, shape)``, with one finiteness test for all
    (per field only to name the culprit): the law runs these on every update. Returns the
    arrays and their ``tolist()`` (what the law computes with)."""
    arrs, lists = [], []
    total = 0.0
    for name, x, shape in fields:
        a = np.asarray(x, dtype=float)
        if a.shape != shape:
            raise InputError(f"{name} must have shape {shape}, got {a.shape}", field=name)
        x = a.tolist()
        total += x[0] + x[1] + x[2] if len(shape) == 1 else sum(x[0]) + sum(x[1]) + sum(x[2])
        arrs.append(a)
        lists.append(x)
    if not math.isfinite(total):  # a NaN or an infinity (or an overflow of the sum alone)
        for (name, _, shape), a in zip(fields, arrs):
            _check(name, a, shape)
    return arrs, lists


def _rotation_defect(R) -> tuple[float, float]:
    """(‖RᵀR - I‖max, det R) of a 3x3 matrix given as 3 rows of floats."""
    (a, b, c), (d, e, f), (g, h, i) = R
    err = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
    )
    return err, a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def check_state(state: VehicleState) -> CheckedState:
    """``state`` as a :class:`CheckedState`; :class:`InputError` naming ``state.<field>``."""
    if isinstance(state, CheckedState):
        return state
    return CheckedState(*_checked_state(state)[0])


def _checked_state(state: VehicleState) -> tuple[list[np.ndarray], list[list]]:
    """The fields of ``state`` (p, v, R, ω) checked as :func:`check_state` does (a
    :class:`CheckedState` as it is): as arrays and as their ``tolist()``."""
    if isinstance(state, CheckedState):
        arrs = [state.position, state.velocity, state.rotation, state.angular_velocity]
        return arrs, [a.tolist() for a in arrs]
    arrs, lists = _check_many(
        (
            ("state.position", state.position, (3,)),
            ("state.velocity", state.velocity, (3,)),
            ("state.rotation", state.rotation, (3, 3)),
            ("state.angular_velocity", state.angular_velocity, (3,)),
        )
    )
    err, det = _rotation_defect(lists[2])
    if err > 1e-6 or det < 0.0:
        raise InputError(
            f"state.rotation is not a rotation matrix (‖RᵀR - I‖max = {err:.3g})", field="state.rotation"
        )
    return arrs, lists


_REFERENCE_VECTORS = (
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "snap",
    "angular_velocity",
    "angular_acceleration",
)


_REFERENCE_FIELDS = tuple((f"reference.{f}", (3,)) for f in _REFERENCE_VECTORS) + (
    ("reference.rotation", (3, 3)),
)


def check_reference(ref: Reference) -> Reference:
    arrs, _ = _checked_reference(ref)
    *vecs, R = arrs
    return Reference(rotation=R, **dict(zip(_REFERENCE_VECTORS, vecs)))


def _checked_reference(ref: Reference) -> tuple[list[np.ndarray], list[list]]:
    """The fields of ``ref`` checked, in the order :data:`_REFERENCE_VECTORS`, rotation:
    as arrays and as their ``tolist()``."""
    values = (
        ref.position,
        ref.velocity,
        ref.acceleration,
        ref.jerk,
        ref.snap,
        ref.angular_velocity,
        ref.angular_acceleration,
        ref.rotation,
    )
    arrs, lists = _check_many([(name, x, shape) for (name, shape), x in zip(_REFERENCE_FIELDS, values)])
    R = lists[-1]
    if _rotation_defect(R)[0] > 1e-6:
        raise InputError("reference.rotation is not a rotation matrix", field="reference.rotation")
    if R[2][2] < 0.0:
        raise InputError(
            f"reference.rotation violates Assumption 2: e3ᵀ Rr e3 = {R[2][2]:.3g} < 0",
            field="reference.rotation",
        )
    return arrs, lists


@dataclass(frozen=True)
class ControllerState:
    """What :meth:`TrackingController.snapshot` keeps: ζ and ϵ̃ with the rates they are
    integrated at (m/s², N m/s), the time of the last update (s), the hybrid state."""

    zeta: np.ndarray
    eps: np.ndarray
    zeta_dot: np.ndarray
    eps_dot: np.ndarray
    t_last: float | None
    hybrid: tuple


class TrackingController:
    """Saturated MRP-based hybrid tracking controller of the paper.

    The law runs on Python floats (``*_floats`` of the law modules): on 3-vectors numpy's
    fixed cost per call is many times the arithmetic. Arrays are built once, for the
    :class:`Command`."""

    def __init__(self, cfg):
        self.cfg = cfg
        c, v = cfg.controller, cfg.vehicle
        sats = law_saturations(c)  # σp, σv, σζ, σϑ, σω, σϵ
        self.sat_p, self.sat_v, self.sat_zeta, self.sat_theta, self.sat_omega, self.sat_eps = sats
        self.J = np.asarray(v.inertia, float)
        self.allocation = Allocation.of(v)
        self.hybrid = HybridMRP(c.delta, c.alpha_l)
        self.thrust_bound = thrust_bound(cfg)  # (40), N
        # the config's numbers the law reads on every update, as Python floats
        self._J = tuple(self.J.tolist())
        self._position_gains = (
            float(c.k_p),
            float(c.k_v),
            float(c.k_zeta),
            self.sat_p,
            self.sat_v,
            self.sat_zeta,
            float(v.mass),
            float(v.gravity),
        )
        self._attitude_gains = (
            per_axis(c.k_theta),
            per_axis(c.k_omega),
            per_axis(c.k_eps),
            self.sat_theta,
            self.sat_omega,
            self.sat_eps,
            c.attitude_integral,
            float(c.c_eps),
        )
        self._exact_yaw_rate = c.yaw_rate == "exact"
        self._projected = c.thrust == "projected"
        self._thrust_min = float(c.thrust_min)
        self.reset()

    def reset(self) -> None:
        """Clear the integral states ζ, ϵ̃ and the hybrid state."""
        self.zeta = np.zeros(3)
        self.eps = np.zeros(3)
        self._zeta_dot: tuple = (0.0, 0.0, 0.0)
        self._eps_dot: tuple = (0.0, 0.0, 0.0)
        self.t_last: float | None = None
        self.hybrid.reset()

    def snapshot(self) -> ControllerState:
        """The controller's state (integrals, their rates, the time of the last update, the
        hybrid state), for :meth:`restore` on this or another controller (a re-configured
        one keeps flying where the old one was), as PX4's PositionControl exposes its integral."""
        return ControllerState(
            self.zeta.copy(),
            self.eps.copy(),
            np.array(self._zeta_dot),
            np.array(self._eps_dot),
            self.t_last,
            self.hybrid.copy_state(),
        )

    def restore(self, state: ControllerState) -> None:
        """Continue from ``state`` (a :meth:`snapshot`): the next update is the one the
        controller that took it would have made, given the same config."""
        self.zeta, self.eps = state.zeta.copy(), state.eps.copy()
        self._zeta_dot = tuple(np.asarray(state.zeta_dot, float).tolist())
        self._eps_dot = tuple(np.asarray(state.eps_dot, float).tolist())
        self.t_last = state.t_last
        self.hybrid.restore_state(state.hybrid)

    # -- internals ---------------------------------------------------------
    def _advance(self, t: float) -> tuple[list, list]:
        """ζ and ϵ̃ at ``t`` (forward Euler from the last update), as floats."""
        if not math.isfinite(t):
            raise InputError(f"t must be finite, got {t!r}")
        zeta, eps = self.zeta.tolist(), self.eps.tolist()
        if self.t_last is None:
            return zeta, eps
        dt = t - self.t_last
        if not dt > 0.0:
            raise InputError(f"t must increase: got t = {t!r} after t = {self.t_last!r}")
        return (
            [z + dt * zd for z, zd in zip(zeta, self._zeta_dot)],
            [e + dt * ed for e, ed in zip(eps, self._eps_dot)],
        )

    def _attitude(self, R, omega, R_d, omega_d, omega_d_dot, eps):
        """ϑ̃ and the attitude law (floats; ``R``, ``R_d`` rows); the hybrid state is left
        as it was when the law raises."""
        R_tilde = mtm3(R_d, R)  # (45)
        saved = self.hybrid.copy_state()
        try:
            theta = self.hybrid.update_floats(R_tilde)
            att = attitude_floats(
                theta, R_tilde, omega, omega_d, omega_d_dot, eps, self._J, *self._attitude_gains
            )
        except Exception:
            self.hybrid.restore_state(saved)
            raise
        return theta, att

    def _actuation(self, thrust: float, torque) -> Actuation:
        raw = self.allocation.rotors_from_wrench_floats(thrust, torque)  # (9)
        rot = self.allocation.saturate_floats(raw)
        saturated = any([abs(r - a) > 1e-12 for r, a in zip(rot, raw)])
        return Actuation(thrust, np.array(torque), np.array(rot), saturated)

    def _terms(self, pos_terms, theta, att, R_d, omega_d, omega_d_dot, u_p, zeta, eps) -> LawTerms:
        """The :class:`LawTerms` of one command; ``pos_terms`` (σp, σv, σζ, p̃, ṽ) and the
        other vectors as floats or arrays, ``R_d`` as given."""
        # the vectors as the rows of one array (one conversion instead of thirteen)
        sigma_p, sigma_v, sigma_zeta, p_err, v_err = pos_terms
        rows = np.array(
            (
                sigma_p,
                sigma_v,
                sigma_zeta,
                att.sigma_theta,
                att.sigma_omega,
                att.sigma_eps,
                p_err,
                v_err,
                theta,
                att.omega_err,
                omega_d,
                omega_d_dot,
                u_p,
            ),
            dtype=float,
        )
        return LawTerms(
            sigma_p=rows[0],
            sigma_v=rows[1],
            sigma_zeta=rows[2],
            sigma_theta=rows[3],
            sigma_omega=rows[4],
            sigma_eps=rows[5],
            p_err=rows[6],
            v_err=rows[7],
            theta_err=rows[8],
            omega_err=rows[9],
            mrp_set=self.hybrid.m,
            jumps=self.hybrid.jumps,
            R_d=np.array(R_d, dtype=float),
            omega_d=rows[10],
            omega_d_dot=rows[11],
            u_p=rows[12],
            zeta=zeta,
            eps=eps,
        )

    # -- public ------------------------------------------------------------
    def update(self, t: float, state: VehicleState, ref: Reference) -> Command:
        """Full tracking law at time ``t`` (s): returns thrust, torque, rotors and diagnostics."""
        _, (p, v, R, w) = _checked_state(state)
        _, (pd, pd_dot, pd_ddot, pd_dddot, pd_ddddot, w_r, w_r_dot, R_r) = _checked_reference(ref)
        zeta, eps = self._advance(float(t))
        pos = position_floats(p, v, zeta, pd, pd_dot, pd_ddot, pd_dddot, pd_ddddot, *self._position_gains)
        if pos.u_p[2] <= 0.0:
            raise InputError(
                f"up has no upward component ({list(pos.u_p)}): reference outside "
                "the feasible envelope (10a)/(22d)",
                field="u_p",
            )
        try:
            R_d, omega_d, omega_d_dot = desired_attitude_floats(
                pos.u_p, pos.u_p_dot, pos.u_p_ddot, R_r, w_r, w_r_dot, exact_yaw_rate=self._exact_yaw_rate
            )
        except ValueError as e:
            raise InputError(str(e), field="R_d") from None
        theta, att = self._attitude(R, w, R_d, omega_d, omega_d_dot, eps)
        zeta_a, eps_a = np.array(zeta), np.array(eps)
        terms = self._terms(
            (pos.sigma_p, pos.sigma_v, pos.sigma_zeta, pos.p_err, pos.v_err),
            theta,
            att,
            R_d,
            omega_d,
            omega_d_dot,
            pos.u_p,
            zeta_a,
            eps_a,
        )
        thrust = pos.thrust
        if self._projected:  # controller.thrust: projected, T = m‖up‖ max(0, e3ᵀ R̃ e3)
            c = R_d[0][2] * R[0][2] + R_d[1][2] * R[1][2] + R_d[2][2] * R[2][2]  # (Rd e3)·(R e3)
            thrust = thrust * c if c > 0.0 else 0.0
        if thrust < self._thrust_min:  # controller.thrust_min: the torques stay realisable
            thrust = self._thrust_min
        cmd = Command(float(t), "tracking", self._actuation(thrust, att.torque), terms)
        self._commit(t, zeta_a, eps_a, pos.zeta_dot, att.eps_dot)
        return cmd

    def update_attitude(
        self,
        t: float,
        state: VehicleState,
        R_d,
        omega_d,
        omega_d_dot,
        thrust: float,
        ref: Reference | None = None,
    ) -> Command:
        """Attitude loop only (the position loop bypassed, ζ frozen), as in the flips.

        ``R_d`` body→world, ``omega_d`` and ``omega_d_dot`` in the body frame of
        ``R_d`` and exact (``Ṙd = Rd[ωd]×``); ``thrust`` in N is clipped to
        ``[Tmin, m(g + √3(Mv + Mζ) + Ka)]`` (``controller.thrust_min``, the bound (40)). ``ref``, when given,
        only fills the position-error diagnostics.
        """
        (p_a, v_a, _, _), (p, v, R, w) = _checked_state(state)
        R_d = _check("R_d", R_d, (3, 3))
        omega_d = _check("omega_d", omega_d, (3,))
        omega_d_dot = _check("omega_d_dot", omega_d_dot, (3,))
        if not math.isfinite(thrust):
            raise InputError(f"thrust must be finite, got {thrust!r}")
        zeta, eps = self._advance(float(t))
        R_d_rows = R_d.tolist()
        theta, att = self._attitude(R, w, R_d_rows, omega_d.tolist(), omega_d_dot.tolist(), eps)
        thrust = float(min(max(thrust, self._thrust_min), max(self.thrust_bound, self._thrust_min)))
        p_err = p_a - ref.position if ref is not None else np.zeros(3)
        v_err = v_a - ref.velocity if ref is not None else np.zeros(3)
        sigma_zeta = [self.sat_zeta.scalar(self.cfg.controller.k_zeta * z) for z in zeta]
        m = self.cfg.vehicle.mass
        u_p = [row[2] * thrust / m for row in R_d_rows]  # Rd e3 T/m
        zeta_a, eps_a = np.array(zeta), np.array(eps)
        terms = self._terms(
            ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sigma_zeta, p_err, v_err),
            theta,
            att,
            R_d,
            omega_d,
            omega_d_dot,
            u_p,
            zeta_a,
            eps_a,
        )
        cmd = Command(float(t), "attitude", self._actuation(thrust, att.torque), terms)
        self._commit(t, zeta_a, eps_a, (0.0, 0.0, 0.0), att.eps_dot)
        return cmd

    def _commit(self, t, zeta, eps, zeta_dot, eps_dot):
        self.t_last = float(t)
        self.zeta, self.eps = zeta, eps
        self._zeta_dot, self._eps_dot = tuple(zeta_dot), tuple(eps_dot)
