"""The tracking law of ``core/law/controller.py`` over N vehicles at once.

Every array has a leading vehicle axis: positions (N, 3), rotations (N, 3, 3), thrusts (N,).
One config (the same gains, saturations and vehicle) and one time ``t`` serve all N vehicles;
each vehicle keeps its own integrals ζ, ϵ̃, their rates, the time of its last update and its
hybrid MRP state. Frames as in the scalar core: world ENU, body FLU, ``R`` body → world.

The scalar core is the reference: vehicle ``i`` of :meth:`BatchController.update` equals
``TrackingController.update`` of a scalar controller in vehicle ``i``'s state, to rounding
(test/test_batch_law.py). What the scalar core computes elementwise is reused as is
(``Saturation`` and ``Allocation.saturate`` take arrays of any shape); the rest is written
here once more in batch form, each function naming the equations and the scalar function it
mirrors: those unpack 3-vectors into Python floats, which a batch cannot go through, and
which the 500 Hz scalar path needs for its speed.

Unlike the scalar update, the inputs are not checked (finite, rotations): the caller owns
them. A reference outside the envelope (``up`` without an upward component, or a thrust
direction opposite to ``Rr e3``) raises :class:`InputError` naming the vehicles, and leaves
every vehicle's state unchanged. The attitude-only update (flips) has no batch form yet.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..law.allocation import Allocation
from ..law.attitude import ATTITUDE_INTEGRALS, attitude_integral_rate
from ..law.controller import ControllerState, InputError
from ..law.rotation import E3, mrp_kinematics_many, rot_to_quat_many
from ..law.saturation import ArraySaturation, AxisSaturation, law_saturations, per_axis
from ..reference.trajectory import Reference

_REFERENCE_FIELDS = (
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "snap",
    "rotation",
    "angular_velocity",
    "angular_acceleration",
)


@dataclass(frozen=True)
class BatchReference:
    """N samples r(t) of the reference, one per vehicle (fields as :class:`Reference`, with a
    leading N axis: (N, 3) vectors, (N, 3, 3) rotations)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray


def reference_batch(refs: Sequence[Reference]) -> BatchReference:
    """The scalar references ``refs`` (one per vehicle) stacked into a :class:`BatchReference`."""
    return BatchReference(
        *(np.stack([np.asarray(getattr(r, f), float) for r in refs]) for f in _REFERENCE_FIELDS)
    )


@dataclass(frozen=True)
class BatchCommand:
    """A scalar ``Command`` of N vehicles, flat: the actuation and the law's terms
    (``LawTerms``), each with a leading N axis."""

    t: float
    thrust: np.ndarray  # T (16), N, (N,)
    torque: np.ndarray  # τ (47), N m, body, (N, 3)
    rotor_thrusts: np.ndarray  # allocation (9), clipped to [0, Ti,max], N, (N, 4)
    rotor_saturated: np.ndarray  # True where the clip changed a rotor thrust, (N,) bool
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
    mrp_set: np.ndarray  # m: +1 original, -1 shadow, (N,) int
    jumps: np.ndarray  # hybrid jumps so far, (N,) int
    R_d: np.ndarray  # Rd, body → world, (N, 3, 3)
    omega_d: np.ndarray  # ωd, rad/s, body of Rd
    omega_d_dot: np.ndarray  # ω̇d, rad/s², body of Rd
    u_p: np.ndarray  # up (16), m/s², world
    zeta: np.ndarray  # ζ, world
    eps: np.ndarray  # ϵ̃, body


def _mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Aᵀ x row by row: (N, 3, 3), (N, 3) → (N, 3)."""
    return np.einsum("nji,nj->ni", A, x)  # (einsum: 2x matmul's speed on stacks of 3x3)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a · b row by row: (N, k), (N, k) → (N,) (column by column: 5x np.sum(a * b, axis=1))."""
    out = a[:, 0] * b[:, 0]
    for j in range(1, a.shape[1]):
        out += a[:, j] * b[:, j]
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b row by row, (N, 3) or (1, 3) each → (N, 3): ``cross_many`` without its stack."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    np.subtract(a1 * b2, a2 * b1, out=out[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=out[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=out[:, 2])
    return out


def _rows_times(x: np.ndarray, M: np.ndarray) -> np.ndarray:
    """xᵢᵀ Mᵢ row by row: (N, 3) and (N, 3, k), or one (3, k) for all rows (a single matrix
    product: what a reference shared by the batch costs) → (N, k)."""
    return x @ M if M.ndim == 2 else np.einsum("ni,nij->nj", x, M)


def _skew_t_and(b: np.ndarray) -> np.ndarray:
    """``[[b]×ᵀ | b]`` row by row, (k, 3) → (k, 3, 4): ``x @`` it is ``(b × x, b · x)``."""
    M = np.zeros((b.shape[0], 3, 4))
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    M[:, 1, 0], M[:, 2, 0] = -b2, b1  # [b]×ᵀ: column j is row j of [b]×
    M[:, 0, 1], M[:, 2, 1] = b2, -b0
    M[:, 0, 2], M[:, 1, 2] = -b1, b0
    M[:, :, 3] = b
    return M


@dataclass(frozen=True)
class _Position:
    p_err: np.ndarray
    v_err: np.ndarray
    sigma_p: np.ndarray
    sigma_v: np.ndarray
    sigma_zeta: np.ndarray
    zeta_dot: np.ndarray
    u_p: np.ndarray
    u_p_dot: np.ndarray
    u_p_ddot: np.ndarray
    thrust: np.ndarray


def position_law_many(p, v, zeta, ref: BatchReference, k_p, k_v, k_zeta, sat_p, sat_v, sat_zeta, mass, g):
    """(13)–(19) and (44) of N vehicles: ``law.position.position_law`` row by row (the
    same elementwise expressions; only the norm of (16) is taken per row)."""
    p_err = p - ref.position  # (13)
    v_err = v - ref.velocity  # (13)
    s_p, dp1, dp2 = sat_p.with_derivatives(k_p * p_err)
    z2 = v_err + s_p  # (17)
    s_v, dv1, dv2 = sat_v.with_derivatives(k_v * z2)
    s_z, dz1, dz2 = sat_zeta.with_derivatives(k_zeta * zeta)
    u_p = -s_v - s_z + g * E3 + ref.acceleration  # (19)
    zeta_dot = s_v  # (19) integral state
    thrust = mass * np.sqrt(_dot(u_p, u_p))  # (16)

    # (44) along the nominal loop, as in position_law
    v_err_dot = -s_v - s_z
    z2_dot = v_err_dot + k_p * dp1 * v_err
    v_err_ddot = -k_v * dv1 * z2_dot - k_zeta * dz1 * zeta_dot
    z2_ddot = v_err_ddot + k_p**2 * dp2 * v_err * v_err + k_p * dp1 * v_err_dot
    zeta_ddot = k_v * dv1 * z2_dot
    u_p_dot = -k_v * dv1 * z2_dot - k_zeta * dz1 * zeta_dot + ref.jerk
    u_p_ddot = (
        -(k_v**2) * dv2 * z2_dot * z2_dot
        - k_v * dv1 * z2_ddot
        - k_zeta**2 * dz2 * zeta_dot * zeta_dot
        - k_zeta * dz1 * zeta_ddot
        + ref.snap
    )
    return _Position(p_err, v_err, s_p, s_v, s_z, zeta_dot, u_p, u_p_dot, u_p_ddot, thrust)


def desired_attitude_many(u_p, u_p_dot, u_p_ddot, R_r, omega_r, omega_r_dot, exact_yaw_rate: bool = True):
    """``(Rd, ωd, ω̇d)`` (11)–(12), (42)–(43) of N vehicles, and the rows where the thrust
    direction is opposite to ``Rr e3`` (Assumption 2; NaN there): the batch form of
    ``law.desired_attitude.desired_attitude`` (see its docstring for the derivation).
    A reference shared by every row (``R_r``, ``omega_r``, ``omega_r_dot`` broadcast, as
    the closed loop gives it) is turned into its terms once."""
    # _unit_derivatives: α = up/‖up‖ and its derivatives, with ρ = 1/‖up‖:
    # α̇ = (u̇p - α ṅ) ρ, α̈ = (üp - 2 α̇ ṅ - α n̈) ρ
    n = np.sqrt(_dot(u_p, u_p))
    rho = (1.0 / n)[:, None]
    a = u_p * rho
    n_dot = _dot(a, u_p_dot)
    a_dot = (u_p_dot - a * n_dot[:, None]) * rho
    n_ddot = _dot(a_dot, u_p_dot) + _dot(a, u_p_ddot)
    a_ddot = (u_p_ddot - 2.0 * n_dot[:, None] * a_dot - n_ddot[:, None] * a) * rho

    # the reference's terms, once when every row has the same reference
    shared = all(x.strides[0] == 0 for x in (R_r, omega_r, omega_r_dot))
    Rr, wr, wr_dot = (R_r[:1], omega_r[:1], omega_r_dot[:1]) if shared else (R_r, omega_r, omega_r_dot)
    w1, w2, w3 = wr[:, 0:1], wr[:, 1:2], wr[:, 2:3]
    b = Rr[:, :, 2]  # Rr e3
    b_dot = Rr[:, :, 0] * w2 - Rr[:, :, 1] * w1  # Rr (ωr × e3)
    b_ddot = (
        Rr[:, :, 0] * (w1 * w3 + wr_dot[:, 1:2])
        + Rr[:, :, 1] * (w2 * w3 - wr_dot[:, 0:1])
        - Rr[:, :, 2] * (w1 * w1 + w2 * w2)
    )
    M0, M1, M2 = (_skew_t_and(x) for x in (b, b_dot, b_ddot))
    if shared:
        M0, M1, M2, Rr = M0[0], M1[0], M2[0], Rr[0]
    # (β, c) = (b × α, b · α) (12) and their derivatives, four columns at a time
    bc = _rows_times(a, M0)
    bc_dot = _rows_times(a, M1) + _rows_times(a_dot, M0)
    bc_ddot = _rows_times(a, M2) + 2.0 * _rows_times(a_dot, M1) + _rows_times(a_ddot, M0)
    beta, beta_dot, beta_ddot = bc[:, :3], bc_dot[:, :3], bc_ddot[:, :3]
    c, c_dot, c_ddot = bc[:, 3], bc_dot[:, 3], bc_ddot[:, 3]
    opposite = 1.0 + c < 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        # (12) Rodrigues: Rs = I + [β]× + [β]×²/(1 + c), [β]×² = ββᵀ - ‖β‖² I; Rd = Rs Rr
        k = 1.0 / (1.0 + c)
        R_s = beta[:, :, None] * (beta * k[:, None])[:, None, :]
        d = 1.0 - _dot(beta, beta) * k
        b0, b1, b2 = beta[:, 0], beta[:, 1], beta[:, 2]
        R_s[:, 0, 0] += d
        R_s[:, 1, 1] += d
        R_s[:, 2, 2] += d
        R_s[:, 0, 1] -= b2
        R_s[:, 0, 2] += b1
        R_s[:, 1, 0] += b2
        R_s[:, 1, 2] -= b0
        R_s[:, 2, 0] -= b1
        R_s[:, 2, 1] += b0
        R_d = (R_s.reshape(-1, 3) @ Rr).reshape(-1, 3, 3) if shared else np.matmul(R_s, Rr)

        # exact rates of Rs from its unit quaternion (s, β/(2s)), as in desired_attitude
        sq = np.sqrt(0.5 * (1.0 + c))
        s_dot = c_dot / (4.0 * sq)
        s_ddot = c_ddot / (4.0 * sq) - c_dot * c_dot / (16.0 * sq**3)
        h = (0.5 / sq)[:, None]  # 1/(2s)
        qv = beta * h
        qv_dot = (beta_dot - beta * (s_dot / sq)[:, None]) * h
        qv_ddot = (beta_ddot - beta_dot * (2.0 * s_dot / sq)[:, None]
                   - beta * (s_ddot / sq - 2.0 * s_dot * s_dot / (sq * sq))[:, None]) * h  # fmt: skip
    Om_s = 2.0 * (sq[:, None] * qv_dot - s_dot[:, None] * qv - _cross(qv, qv_dot))
    Om_s_dot = 2.0 * (sq[:, None] * qv_ddot - s_ddot[:, None] * qv - _cross(qv, qv_ddot))
    omega_d = np.empty_like(u_p)
    omega_d_dot = np.empty_like(u_p)
    if exact_yaw_rate:  # ωd = RrᵀΩs + ωr: its e3 component, and that of its rate
        omega_tw = Om_s @ Rr if shared else _mtv(R_r, Om_s)
        tw_dot3 = omega_tw[:, 0] * omega_r[:, 1] - omega_tw[:, 1] * omega_r[:, 0] + _dot(b, Om_s_dot)
        omega_d[:, 2] = omega_r[:, 2] + omega_tw[:, 2]
        omega_d_dot[:, 2] = omega_r_dot[:, 2] + tw_dot3
    else:  # the printed e3ᵀωr, e3ᵀω̇r
        omega_d[:, 2], omega_d_dot[:, 2] = omega_r[:, 2], omega_r_dot[:, 2]

    # x = Rdᵀ u̇p/‖up‖, y = Rdᵀ üp/‖up‖: their first two components
    x0, x1 = _dot(R_d[:, :, 0], u_p_dot) * rho[:, 0], _dot(R_d[:, :, 1], u_p_dot) * rho[:, 0]
    y0, y1 = _dot(R_d[:, :, 0], u_p_ddot) * rho[:, 0], _dot(R_d[:, :, 1], u_p_ddot) * rho[:, 0]
    od1, od2, od3 = -x1, x0, omega_d[:, 2]
    omega_d[:, 0], omega_d[:, 1] = od1, od2  # (42)
    r = n_dot * rho[:, 0]
    # w = y - [ωd]×² e3 (its first two components); (43), corrected
    omega_d_dot[:, 0] = -(y1 - od2 * od3) - 2.0 * r * od1
    omega_d_dot[:, 1] = (y0 - od1 * od3) - 2.0 * r * od2
    return R_d, omega_d, omega_d_dot, opposite


def hybrid_mrp_many(R_tilde, q_hat, m, jumps, delta: float, alpha_l: float):
    """One step of ``law.hybrid_mrp.HybridMRP.update`` for N vehicles (Appendix, jumps
    Dl and Dm (49)): ``(ϑ̃, q̂, m, jumps)`` after the step, the inputs untouched. A row of
    ``q_hat`` all NaN is the scalar ``q̂ = None`` (a fresh extractor)."""
    q = rot_to_quat_many(R_tilde)  # q0 ≥ 0
    fresh = np.isnan(q_hat[:, 0])
    # a fresh extractor starts on the shortest rotation (the sign with q0 ≥ 0), m = +1
    q_hat = np.where(fresh[:, None], q, q_hat)
    m = np.where(fresh, 1, m)
    q = np.where((_dot(q_hat, q) < 0.0)[:, None], -q, q)  # lift Φ(q̂, ·)
    q_hat = np.where((1.0 - _dot(q_hat, q) >= alpha_l)[:, None], q, q_hat)  # jump Dl
    limit = 1.0 + delta
    mq = m[:, None] * q
    jump = (mq[:, 0] <= -1.0 + 1e-12) | (np.sqrt(_dot(mq[:, 1:], mq[:, 1:])) >= limit * (1.0 + mq[:, 0]))
    m = np.where(jump, -m, m)  # jump Dm, (49c)
    jumps = jumps + jump
    mq = np.where(jump[:, None], -mq, mq)
    theta = mq[:, 1:] / (1.0 + mq[:, :1])  # ϕ (2a)
    return theta, q_hat, m, jumps


@dataclass(frozen=True)
class _Attitude:
    torque: np.ndarray
    sigma_theta: np.ndarray
    sigma_omega: np.ndarray
    sigma_eps: np.ndarray
    omega_err: np.ndarray
    eps_dot: np.ndarray


def attitude_law_many(
    theta,
    R_tilde,
    omega,
    omega_d,
    omega_d_dot,
    eps,
    J,
    k_theta,
    k_omega,
    k_eps,
    sat_theta: AxisSaturation | ArraySaturation,
    sat_omega: AxisSaturation | ArraySaturation,
    sat_eps: AxisSaturation | ArraySaturation,
    attitude_integral: str = "rate",
    c_eps=0.0,
) -> _Attitude:
    """(46)–(48) and ϵ̃̇ of N vehicles: ``law.attitude.attitude_law`` row by row
    (``J`` the (3,) diagonal of the inertia)."""
    omega_bar = _mtv(R_tilde, omega_d)  # (46)
    omega_err = omega - omega_bar  # (46)
    tau_f = _cross(J * omega_bar, omega_bar) - J * _mtv(R_tilde, omega_d_dot)  # (48)
    s_th = sat_theta(k_theta * theta)
    s_om = sat_omega(k_omega * omega_err)
    s_ep = sat_eps(k_eps * eps)
    torque = -_mtv(mrp_kinematics_many(theta), s_th) - s_om - s_ep - tau_f  # (47)
    eps_dot = attitude_integral_rate(attitude_integral, k_theta, c_eps, omega_err, theta)
    return _Attitude(torque, s_th, s_om, s_ep, omega_err, eps_dot)


# the keys of the controller section that may differ between the vehicles of one batch
PER_VEHICLE_KEYS = ("k_p", "k_v", "k_zeta", "M_p", "M_v", "M_zeta", "k_theta", "k_omega", "k_eps",
                    "M_theta", "M_omega", "M_eps", "c_eps", "thrust_min")  # fmt: skip


class BatchController:
    """N ``TrackingController`` of one config, stepped together.

    State, one row per vehicle: ``zeta``, ``eps`` (N, 3), their rates ``zeta_dot``,
    ``eps_dot`` (N, 3), ``t_last`` (N,) (NaN: never updated, the scalar ``None``), and the
    hybrid state ``q_hat`` (N, 4) (rows of NaN: none yet), ``m`` (N,) ±1, ``jumps`` (N,).
    """

    def __init__(self, cfg, n: int, controllers: Sequence | None = None):
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n!r}")
        self.cfg, self.n = cfg, int(n)
        c, v = cfg.controller, cfg.vehicle
        if controllers is None:
            sats = law_saturations(c)  # σp, σv, σζ, σϑ, σω, σϵ
            self.sat_p, self.sat_v, self.sat_zeta, self.sat_theta, self.sat_omega, self.sat_eps = sats
            self._k_p, self._k_v, self._k_zeta = c.k_p, c.k_v, c.k_zeta
            self._c_eps = c.c_eps
            self._thrust_min = np.full(self.n, float(c.thrust_min))
            # the attitude gains per body axis, (3,) rows that broadcast over the (N, 3) terms
            self._k_theta, self._k_omega, self._k_eps = (
                np.array(per_axis(k)) for k in (c.k_theta, c.k_omega, c.k_eps)
            )
        else:
            self._per_vehicle(c, controllers)
        if c.attitude_integral not in ATTITUDE_INTEGRALS:
            raise ValueError(f"unknown attitude_integral {c.attitude_integral!r}")
        if not c.delta > 0.0 or not 0.0 < c.alpha_l < 1.0:
            raise ValueError(f"need delta > 0 and 0 < alpha_l < 1, got {c.delta!r}, {c.alpha_l!r}")
        self.J = np.asarray(v.inertia, float)
        self.allocation = Allocation.of(v)
        self.zeta, self.eps = np.zeros((n, 3)), np.zeros((n, 3))
        self.zeta_dot, self.eps_dot = np.zeros((n, 3)), np.zeros((n, 3))
        self.t_last = np.full(n, np.nan)
        self.q_hat = np.full((n, 4), np.nan)
        self.m = np.ones(n, dtype=int)
        self.jumps = np.zeros(n, dtype=int)

    def _per_vehicle(self, c, controllers: Sequence) -> None:
        """Gains and levels per vehicle: vehicle ``i`` flies ``controllers[i]`` (a
        ``controller`` section that differs from ``c`` in :data:`PER_VEHICLE_KEYS` alone),
        as (N, 1) and (N, 3) rows (a gain search flies its candidates in one batch)."""
        if len(controllers) != self.n:
            raise ValueError(f"need {self.n} controller sections, got {len(controllers)}")
        for i, ci in enumerate(controllers):
            other = [f for f in type(c).__dataclass_fields__ if f not in PER_VEHICLE_KEYS
                     and getattr(ci, f) != getattr(c, f)]  # fmt: skip
            if other:
                raise ValueError(f"controller {i} differs from the config's in {other}: only "
                                 f"{list(PER_VEHICLE_KEYS)} may differ between vehicles")  # fmt: skip

        def col(key):
            return np.array([[float(getattr(ci, key))] for ci in controllers])

        def axes(key):
            return np.array([per_axis(getattr(ci, key)) for ci in controllers])

        fam = c.saturation
        self.sat_p, self.sat_v, self.sat_zeta = (
            ArraySaturation(col(k), fam) for k in ("M_p", "M_v", "M_zeta")
        )
        self.sat_theta, self.sat_omega, self.sat_eps = (
            ArraySaturation(axes(k), fam) for k in ("M_theta", "M_omega", "M_eps")
        )
        self._k_p, self._k_v, self._k_zeta = col("k_p"), col("k_v"), col("k_zeta")
        self._c_eps = col("c_eps")
        self._thrust_min = col("thrust_min")[:, 0]
        self._k_theta, self._k_omega, self._k_eps = axes("k_theta"), axes("k_omega"), axes("k_eps")

    @classmethod
    def from_states(cls, cfg, states: Sequence[ControllerState]) -> BatchController:
        """A batch of ``len(states)`` vehicles, vehicle ``i`` in ``states[i]`` (a
        ``TrackingController.snapshot``)."""
        out = cls(cfg, len(states))
        out.restore(states)
        return out

    def reset(self, mask=None) -> None:
        """Clear ζ, ϵ̃ and the hybrid state of the vehicles selected by ``mask`` (a boolean
        (N,) array or indices; all when None), as ``TrackingController.reset``."""
        sel = slice(None) if mask is None else np.asarray(mask)
        self.zeta[sel] = 0.0
        self.eps[sel] = 0.0
        self.zeta_dot[sel] = 0.0
        self.eps_dot[sel] = 0.0
        self.t_last[sel] = np.nan
        self.q_hat[sel] = np.nan
        self.m[sel] = 1
        self.jumps[sel] = 0

    def restore(self, states: Sequence[ControllerState]) -> None:
        """Vehicle ``i`` continues from ``states[i]`` (one per vehicle)."""
        if len(states) != self.n:
            raise ValueError(f"need {self.n} states, got {len(states)}")
        for i, s in enumerate(states):
            self.zeta[i], self.eps[i] = s.zeta, s.eps
            self.zeta_dot[i], self.eps_dot[i] = s.zeta_dot, s.eps_dot
            self.t_last[i] = np.nan if s.t_last is None else s.t_last
            q_hat, m, jumps = s.hybrid
            self.q_hat[i] = np.nan if q_hat is None else q_hat
            self.m[i], self.jumps[i] = m, jumps

    def snapshot(self, i: int) -> ControllerState:
        """Vehicle ``i``'s state as a scalar controller's snapshot (for its ``restore``)."""
        t = float(self.t_last[i])
        q_hat = None if np.isnan(self.q_hat[i, 0]) else self.q_hat[i].copy()
        return ControllerState(
            self.zeta[i].copy(),
            self.eps[i].copy(),
            self.zeta_dot[i].copy(),
            self.eps_dot[i].copy(),
            None if np.isnan(t) else t,
            (q_hat, int(self.m[i]), int(self.jumps[i])),
        )

    def snapshots(self) -> list[ControllerState]:
        return [self.snapshot(i) for i in range(self.n)]

    def _shape(self, name: str, x, shape) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n, *shape):
            raise InputError(f"{name} must have shape {(self.n, *shape)}, got {a.shape}", field=name)
        return a

    def update(self, t: float, p, v, R, w, ref: BatchReference) -> BatchCommand:
        """The tracking law at time ``t`` (s) for every vehicle: ``p``, ``v`` (N, 3) world,
        ``R`` (N, 3, 3) body → world, ``w`` (N, 3) body; ``ref`` one reference per vehicle."""
        t = float(t)
        p = self._shape("position", p, (3,))
        v = self._shape("velocity", v, (3,))
        w = self._shape("angular_velocity", w, (3,))
        R = self._shape("rotation", R, (3, 3))
        ref = BatchReference(
            *(
                self._shape(f"reference.{f}", getattr(ref, f), (3, 3) if f == "rotation" else (3,))
                for f in _REFERENCE_FIELDS
            )
        )
        c, veh = self.cfg.controller, self.cfg.vehicle
        # forward Euler of ζ, ϵ̃ over the interval since each vehicle's last update (_advance)
        if not np.isfinite(t):
            raise InputError(f"t must be finite, got {t!r}")
        started = ~np.isnan(self.t_last)
        dt = t - self.t_last
        if np.any(started & ~(dt > 0.0)):
            raise InputError(f"t must increase: got t = {t!r} after t = {np.nanmax(self.t_last)!r}")
        zeta = np.where(started[:, None], self.zeta + dt[:, None] * self.zeta_dot, self.zeta)
        eps = np.where(started[:, None], self.eps + dt[:, None] * self.eps_dot, self.eps)

        pos = position_law_many(
            p,
            v,
            zeta,
            ref,
            self._k_p,
            self._k_v,
            self._k_zeta,
            self.sat_p,
            self.sat_v,
            self.sat_zeta,
            veh.mass,
            veh.gravity,
        )
        down = np.flatnonzero(~(pos.u_p[:, 2] > 0.0))
        if down.size:
            raise InputError(
                f"up has no upward component for vehicles {down.tolist()}: reference outside "
                "the feasible envelope (10a)/(22d)",
                field="u_p",
            )
        R_d, omega_d, omega_d_dot, opposite = desired_attitude_many(
            pos.u_p,
            pos.u_p_dot,
            pos.u_p_ddot,
            ref.rotation,
            ref.angular_velocity,
            ref.angular_acceleration,
            exact_yaw_rate=(c.yaw_rate == "exact"),
        )
        if opposite.any():
            raise InputError(
                f"thrust direction opposite to Rr e3 for vehicles {np.flatnonzero(opposite).tolist()}",
                field="R_d",
            )
        R_tilde = np.matmul(R_d.transpose(0, 2, 1), R)  # (45)
        theta, q_hat, m, jumps = hybrid_mrp_many(R_tilde, self.q_hat, self.m, self.jumps, c.delta, c.alpha_l)
        att = attitude_law_many(
            theta,
            R_tilde,
            w,
            omega_d,
            omega_d_dot,
            eps,
            self.J,
            self._k_theta,
            self._k_omega,
            self._k_eps,
            self.sat_theta,
            self.sat_omega,
            self.sat_eps,
            c.attitude_integral,
            self._c_eps,
        )
        # allocation (9), as TrackingController._actuation
        thrust = pos.thrust
        if c.thrust == "projected":  # as TrackingController.update: T = m‖up‖ max(0, e3ᵀ R̃ e3)
            thrust = thrust * np.maximum(R_tilde[:, 2, 2], 0.0)
        thrust = np.maximum(thrust, self._thrust_min)  # as TrackingController.update: T = max(Tmin, ·)
        rot, rotor_saturated = self.allocation.allocate_many(thrust, att.torque)
        cmd = BatchCommand(
            t=t,
            thrust=thrust,
            torque=att.torque,
            rotor_thrusts=rot,
            rotor_saturated=rotor_saturated,
            sigma_p=pos.sigma_p,
            sigma_v=pos.sigma_v,
            sigma_zeta=pos.sigma_zeta,
            sigma_theta=att.sigma_theta,
            sigma_omega=att.sigma_omega,
            sigma_eps=att.sigma_eps,
            p_err=pos.p_err,
            v_err=pos.v_err,
            theta_err=theta,
            omega_err=att.omega_err,
            mrp_set=m,
            jumps=jumps,
            R_d=R_d,
            omega_d=omega_d,
            omega_d_dot=omega_d_dot,
            u_p=pos.u_p,
            zeta=zeta,
            eps=eps,
        )
        # _commit (copies: the command's arrays stay as returned when reset() edits the state)
        self.t_last = np.full(self.n, t)
        self.zeta, self.eps = zeta.copy(), eps.copy()
        self.zeta_dot, self.eps_dot = pos.zeta_dot.copy(), att.eps_dot.copy()
        self.q_hat, self.m, self.jumps = q_hat, m.copy(), jumps.copy()
        return cmd
