"""Vehicle dynamics (7) with rotor lag, saturation, disturbances and noise.

``ṗ = v``, ``v̇ = -g e3 + R e3 T/m + dp/m + R F_aero/m``, ``Ṙ = R[ω]×``,
``J ω̇ = Jω × ω + τ + dϑ`` (world ENU, body FLU, R body→world, ω body).
``(T, τ) = A [T1..T4]`` from the rotor thrusts (9). Mass, inertia, ``A``, the
motor time constant and the drag ``F_aero`` (body, on the airspeed in the wind)
are the plant's (``sim/plant.py``: the model's own unless the config's ``plant``
section says otherwise; no drag by default). Each rotor follows its
command, clipped to ``[0, Ti,max]``, through the motor model
(``vehicle.motor_model``) with time constant ``τr`` (``vehicle.rotor_time_constant``),
or instantly with the lag off:

* ``"thrust"`` (the default): a first-order lag of the thrust,
  ``Ṫi = (sat(Ti,cmd) - Ti)/τr``;
* ``"rotor_speed"`` (as RotorPy): a first-order lag of the rotor speed,
  ``ω̇i = (ωi,cmd - ωi)/τr`` with ``Ti = kT ωi²``. kT cancels in the state
  ``si = sqrt(Ti)`` (√N), which the integrator carries:
  ``ṡi = (sqrt(sat(Ti,cmd)) - si)/τr``, ``Ti = si²``; everything outside the
  step (``RigidBodyState.rotors``, ``reset``) stays thrusts in N. About a
  thrust ``T̄`` the small-signal thrust dynamics are ``δṪ = 2 s̄ δṡ = (δTcmd - δT)/τr``:
  the same time constant ``τr`` as the thrust model, to first order. Large steps
  differ: over a held command ``Tc`` from ``T0``, ``s(t) = sc + (s0 - sc) e^{-t/τr}``
  and ``T_speed(t) - T_thrust(t) = -(s0 - sc)² e^{-t/τr} (1 - e^{-t/τr}) <= 0``: the
  thrust lags more on the way up (spin-up from 0 starts with Ṫ = 0) and falls
  faster on the way down (from T0 to 0, ``T = T0 e^{-2t/τr}``).

Integration: fixed-step RK4 at ``physics_rate`` (default 1 kHz) with the
attitude carried as a unit quaternion, renormalised after every step, so R
stays on SO(3); the rotor commands are held (zero-order hold) over each
call of :meth:`Quadrotor.step`. Measurements add seeded Gaussian noise on
position, attitude (a small body rotation), velocity and body rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import MOTOR_MODELS
from ..law.allocation import Allocation
from ..law.rotation import euler_zyx_to_rot, quat_multiply, quat_to_rot, rot_to_quat
from .plant import Plant, Wind, has_drag


@dataclass
class RigidBodyState:
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray  # scalar-first unit quaternion, body → world
    w: np.ndarray  # body rate
    rotors: np.ndarray  # actual rotor thrusts, N

    @property
    def R(self) -> np.ndarray:
        return quat_to_rot(self.q)


def _exp_quat(rv) -> np.ndarray:
    a = float(np.linalg.norm(rv))
    if a < 1e-12:
        return np.concatenate(([1.0], 0.5 * np.asarray(rv)))
    return np.concatenate(([math.cos(a / 2)], math.sin(a / 2) * np.asarray(rv) / a))


def _alloc(r0, r1, r2, r3, A):
    """(T, τ1, τ2, τ3) = A [r0..r3] with A the row-major allocation matrix as 16 floats."""
    return (
        A[0] * r0 + A[1] * r1 + A[2] * r2 + A[3] * r3,
        A[4] * r0 + A[5] * r1 + A[6] * r2 + A[7] * r3,
        A[8] * r0 + A[9] * r1 + A[10] * r2 + A[11] * r3,
        A[12] * r0 + A[13] * r1 + A[14] * r2 + A[15] * r3,
    )


def _alloc_sq(s0, s1, s2, s3, A):
    """``_alloc`` of the thrusts ``si²`` (the rotor_speed model's state ``si = sqrt(Ti)``),
    rounded as ``_alloc(s0 * s0, ..., A)``."""
    r0 = s0 * s0
    r1 = s1 * s1
    r2 = s2 * s2
    r3 = s3 * s3
    return (
        A[0] * r0 + A[1] * r1 + A[2] * r2 + A[3] * r3,
        A[4] * r0 + A[5] * r1 + A[6] * r2 + A[7] * r3,
        A[8] * r0 + A[9] * r1 + A[10] * r2 + A[11] * r3,
        A[12] * r0 + A[13] * r1 + A[14] * r2 + A[15] * r3,
    )


def _body_deriv(vx, vy, vz, q0, q1, q2, q3, wx, wy, wz, T, t0, t1, t2, S, k):
    """(v̇, q̇, ω̇) of (7) on floats; ``k`` is ``Quadrotor._k`` (m, J, dϑ, -g e3 + dp/m, ...).
    ``S = Σ √Ti`` of the stage's rotor thrusts, read only with the plant's drag
    (``k[13]``: c_D (3), k_r, the wind (3), sqrt; see ``sim/plant.py``)."""
    m, J0, J1, J2, e0, e1, e2, g0, g1, g2, _, _, _, aero = k
    Tm = T / m
    Jx = J0 * wx
    Jy = J1 * wy
    Jz = J2 * wz
    ax = 2 * (q1 * q3 + q0 * q2) * Tm + g0  # R e3 T/m - g e3 + dp/m
    ay = 2 * (q2 * q3 - q0 * q1) * Tm + g1
    az = (1 - 2 * (q1 * q1 + q2 * q2)) * Tm + g2
    if aero is not None:
        ax, ay, az = _drag(ax, ay, az, vx, vy, vz, q0, q1, q2, q3, S, m, aero)
    return (
        ax,
        ay,
        az,
        0.5 * (-q1 * wx - q2 * wy - q3 * wz),  # ½ q ⊗ (0, ω)
        0.5 * (q0 * wx + q2 * wz - q3 * wy),
        0.5 * (q0 * wy + q3 * wx - q1 * wz),
        0.5 * (q0 * wz + q1 * wy - q2 * wx),
        (Jy * wz - Jz * wy + t0 + e0) / J0,  # (Jω × ω + τ + dϑ) / J
        (Jz * wx - Jx * wz + t1 + e1) / J1,
        (Jx * wy - Jy * wx + t2 + e2) / J2,
    )


def _drag(ax, ay, az, vx, vy, vz, q0, q1, q2, q3, S, m, aero):
    """The accelerations plus the plant's drag over m (``sim/plant.py``): the body airspeed
    ``va = Rᵀ(v - w)``, ``F = -c_D ⊙ ‖va‖ va - k_r S (va_x, va_y, 0)``, ``R F / m``."""
    cx, cy, cz, kr, w0, w1, w2, sqrt = aero
    ux, uy, uz = vx - w0, vy - w1, vz - w2
    r00 = 1 - 2 * (q2 * q2 + q3 * q3)
    r01 = 2 * (q1 * q2 - q0 * q3)
    r02 = 2 * (q1 * q3 + q0 * q2)
    r10 = 2 * (q1 * q2 + q0 * q3)
    r11 = 1 - 2 * (q1 * q1 + q3 * q3)
    r12 = 2 * (q2 * q3 - q0 * q1)
    r20 = 2 * (q1 * q3 - q0 * q2)
    r21 = 2 * (q2 * q3 + q0 * q1)
    r22 = 1 - 2 * (q1 * q1 + q2 * q2)
    bx = r00 * ux + r10 * uy + r20 * uz  # Rᵀ (v - w)
    by = r01 * ux + r11 * uy + r21 * uz
    bz = r02 * ux + r12 * uy + r22 * uz
    sp = sqrt(bx * bx + by * by + bz * bz)
    rd = kr * S
    fx = -(cx * sp + rd) * bx / m
    fy = -(cy * sp + rd) * by / m
    fz = -(cz * sp) * bz / m
    return (
        ax + r00 * fx + r01 * fy + r02 * fz,
        ay + r10 * fx + r11 * fy + r12 * fz,
        az + r20 * fx + r21 * fy + r22 * fz,
    )


def _rotor_sum(r0, r1, r2, r3, al, sqrt):
    """``Σ √Ti`` of the rotor state: the state itself in the rotor_speed model with the lag
    (``al`` is ``_alloc_sq``: ``si = √Ti``), else of the thrusts."""
    if al is _alloc_sq:
        return r0 + r1 + r2 + r3
    return sqrt(abs(r0)) + sqrt(abs(r1)) + sqrt(abs(r2)) + sqrt(abs(r3))


def rk4_step(x, h: float, rotor_cmd, wrench, k: tuple, sqrt=math.sqrt) -> list:
    """One RK4 step of length ``h`` of model (7) from the flat state ``x = (p, v, q, ω,
    rotors)`` (17 entries), q renormalised; returns the 17 entries. ``k`` the constants of
    :meth:`Quadrotor._refresh` (``k[10]`` the motor time constant, None without the lag;
    ``k[13]`` the drag, None without); ``rotor_cmd`` the 4 held rotor commands, or
    ``wrench`` ``(T, τ1, τ2, τ3)`` an ideal wrench.

    The rotor entries of ``x`` and ``rotor_cmd`` are the state of the motor model, which
    ``k[12]`` (the allocation of that state) names: the thrusts (N) with ``_alloc`` (the
    thrust model, and any model with the lag off), their square roots ``si = sqrt(Ti)``
    (√N) with ``_alloc_sq`` (the rotor_speed model with the lag on: ``ṡi = (si,cmd - si)/τr``,
    the same linear lag on ``s``, the thrusts ``si²``). :meth:`Quadrotor.step` converts.

    The one home of the integration: :class:`Quadrotor` calls it on Python floats, the
    batch plant (``core/batch/dynamics.py``) on arrays of N vehicles with ``sqrt=np.sqrt``
    (every other operation is arithmetic, so each vehicle's numbers are the scalar ones).

    Scalar-unrolled on Python floats (numpy's per-call overhead dominates
    on 17 elements), with the operations of the vectorised form
    ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` in the same order; only the sums
    inside ``A r`` and ``‖q‖`` may round differently from BLAS (an ulp).
    With the rotor lag off or an ideal ``wrench`` the rotor thrusts, hence
    (T, τ), are constant over the step and are evaluated once."""
    px, py, pz, vx, vy, vz, q0, q1, q2, q3, wx, wy, wz, r0, r1, r2, r3 = x
    tau_r, A, al, aero = k[10], k[11], k[12], k[13]
    f = _body_deriv
    hh = h / 2
    lag = False
    S = 0.0  # Σ √Ti, for the rotor drag (read only with aero)
    if wrench is None:
        T, t0, t1, t2 = al(r0, r1, r2, r3, A)
        if aero is not None:
            S = _rotor_sum(r0, r1, r2, r3, al, sqrt)
        if tau_r is not None:
            lag = True
            c0, c1, c2, c3 = rotor_cmd
    else:
        T, t0, t1, t2 = wrench
        if aero is not None:  # the rotors as they stand (hover from a reset)
            S = _rotor_sum(r0, r1, r2, r3, al, sqrt)

    # k1 at x
    if lag:
        d01 = (c0 - r0) / tau_r
        d11 = (c1 - r1) / tau_r
        d21 = (c2 - r2) / tau_r
        d31 = (c3 - r3) / tau_r
    ax1, ay1, az1, e01, e11, e21, e31, bx1, by1, bz1 = f(
        vx, vy, vz, q0, q1, q2, q3, wx, wy, wz, T, t0, t1, t2, S, k
    )

    # k2 at x + h/2 k1
    vx2 = vx + hh * ax1
    vy2 = vy + hh * ay1
    vz2 = vz + hh * az1
    if lag:
        s0 = r0 + hh * d01
        s1 = r1 + hh * d11
        s2 = r2 + hh * d21
        s3 = r3 + hh * d31
        T, t0, t1, t2 = al(s0, s1, s2, s3, A)
        if aero is not None:
            S = _rotor_sum(s0, s1, s2, s3, al, sqrt)
        d02 = (c0 - s0) / tau_r
        d12 = (c1 - s1) / tau_r
        d22 = (c2 - s2) / tau_r
        d32 = (c3 - s3) / tau_r
    ax2, ay2, az2, e02, e12, e22, e32, bx2, by2, bz2 = f(
        vx2,
        vy2,
        vz2,
        q0 + hh * e01,
        q1 + hh * e11,
        q2 + hh * e21,
        q3 + hh * e31,
        wx + hh * bx1,
        wy + hh * by1,
        wz + hh * bz1,
        T,
        t0,
        t1,
        t2,
        S,
        k,
    )

    # k3 at x + h/2 k2
    vx3 = vx + hh * ax2
    vy3 = vy + hh * ay2
    vz3 = vz + hh * az2
    if lag:
        s0 = r0 + hh * d02
        s1 = r1 + hh * d12
        s2 = r2 + hh * d22
        s3 = r3 + hh * d32
        T, t0, t1, t2 = al(s0, s1, s2, s3, A)
        if aero is not None:
            S = _rotor_sum(s0, s1, s2, s3, al, sqrt)
        d03 = (c0 - s0) / tau_r
        d13 = (c1 - s1) / tau_r
        d23 = (c2 - s2) / tau_r
        d33 = (c3 - s3) / tau_r
    ax3, ay3, az3, e03, e13, e23, e33, bx3, by3, bz3 = f(
        vx3,
        vy3,
        vz3,
        q0 + hh * e02,
        q1 + hh * e12,
        q2 + hh * e22,
        q3 + hh * e32,
        wx + hh * bx2,
        wy + hh * by2,
        wz + hh * bz2,
        T,
        t0,
        t1,
        t2,
        S,
        k,
    )

    # k4 at x + h k3
    vx4 = vx + h * ax3
    vy4 = vy + h * ay3
    vz4 = vz + h * az3
    if lag:
        s0 = r0 + h * d03
        s1 = r1 + h * d13
        s2 = r2 + h * d23
        s3 = r3 + h * d33
        T, t0, t1, t2 = al(s0, s1, s2, s3, A)
        if aero is not None:
            S = _rotor_sum(s0, s1, s2, s3, al, sqrt)
        d04 = (c0 - s0) / tau_r
        d14 = (c1 - s1) / tau_r
        d24 = (c2 - s2) / tau_r
        d34 = (c3 - s3) / tau_r
    ax4, ay4, az4, e04, e14, e24, e34, bx4, by4, bz4 = f(
        vx4,
        vy4,
        vz4,
        q0 + h * e03,
        q1 + h * e13,
        q2 + h * e23,
        q3 + h * e33,
        wx + h * bx3,
        wy + h * by3,
        wz + h * bz3,
        T,
        t0,
        t1,
        t2,
        S,
        k,
    )

    # x + h/6 (k1 + 2 k2 + 2 k3 + k4), evaluated left to right as numpy did
    h6 = h / 6
    q0 = q0 + h6 * (e01 + 2 * e02 + 2 * e03 + e04)
    q1 = q1 + h6 * (e11 + 2 * e12 + 2 * e13 + e14)
    q2 = q2 + h6 * (e21 + 2 * e22 + 2 * e23 + e24)
    q3 = q3 + h6 * (e31 + 2 * e32 + 2 * e33 + e34)
    nq = sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if lag:
        r0 = r0 + h6 * (d01 + 2 * d02 + 2 * d03 + d04)
        r1 = r1 + h6 * (d11 + 2 * d12 + 2 * d13 + d14)
        r2 = r2 + h6 * (d21 + 2 * d22 + 2 * d23 + d24)
        r3 = r3 + h6 * (d31 + 2 * d32 + 2 * d33 + d34)
    return [
        px + h6 * (vx + 2 * vx2 + 2 * vx3 + vx4),
        py + h6 * (vy + 2 * vy2 + 2 * vy3 + vy4),
        pz + h6 * (vz + 2 * vz2 + 2 * vz3 + vz4),
        vx + h6 * (ax1 + 2 * ax2 + 2 * ax3 + ax4),
        vy + h6 * (ay1 + 2 * ay2 + 2 * ay3 + ay4),
        vz + h6 * (az1 + 2 * az2 + 2 * az3 + az4),
        q0 / nq,
        q1 / nq,
        q2 / nq,
        q3 / nq,
        wx + h6 * (bx1 + 2 * bx2 + 2 * bx3 + bx4),
        wy + h6 * (by1 + 2 * by2 + 2 * by3 + by4),
        wz + h6 * (bz1 + 2 * bz2 + 2 * bz3 + bz4),
        r0,
        r1,
        r2,
        r3,
    ]


class Quadrotor:
    """The simulated vehicle; see the module docstring."""

    def __init__(
        self,
        mass,
        inertia,
        gravity=9.81,
        allocation: Allocation | None = None,
        rotor_time_constant=0.0,
        force_disturbance=(0, 0, 0),
        torque_disturbance=(0, 0, 0),
        physics_rate=1000.0,
        noise_std=(0.0, 0.0, 0.0, 0.0),
        seed=0,
        motor_model: str = "thrust",
        plant_matrix=None,
        parasitic_drag=(0.0, 0.0, 0.0),
        rotor_drag=0.0,
        wind: Wind | None = None,
    ):
        self.m = float(mass)
        self.J = np.asarray(inertia, float)
        self.g = float(gravity)
        self.alloc = allocation
        self.tau_r = float(rotor_time_constant)
        self.motor_model = motor_model  # what lags by tau_r: "thrust" or "rotor_speed"
        self.dp = np.asarray(force_disturbance, float)
        self.dth = np.asarray(torque_disturbance, float)
        self.h_max = 1.0 / float(physics_rate)
        self.noise_std = tuple(float(s) for s in noise_std)  # position, attitude, velocity, rate
        self.rng = np.random.default_rng(seed)
        self.state = RigidBodyState(
            np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(4)
        )
        self.t = 0.0
        # the rotors' wrench about the centre of mass: the plant's (sim/plant.py) or the model's
        self._A = (
            plant_matrix
            if plant_matrix is not None
            else (allocation.matrix if allocation is not None else None)
        )
        self.parasitic_drag = tuple(float(c) for c in parasitic_drag)
        self.rotor_drag = float(rotor_drag)
        self.air = wind  # the wind process (with drag), or None: still air
        self.wind = (0.0, 0.0, 0.0)  # the wind over the current step, world
        self._refresh()

    @classmethod
    def from_config(cls, cfg) -> Quadrotor:
        """The plant of ``cfg`` (:class:`~.plant.Plant`: its vehicle as its ``plant``
        section changes it; the model itself by default), in the initial state of
        ``cfg.simulation``; rotor commands saturate at ``vehicle.rotor_thrust_max``."""
        v, s = cfg.vehicle, cfg.simulation
        plant = Plant.of(cfg)
        noise = (
            (s.position_noise, s.attitude_noise, s.velocity_noise, s.angular_velocity_noise)
            if s.noise
            else (0.0, 0.0, 0.0, 0.0)
        )
        quad = cls(
            plant.mass,
            plant.inertia,
            v.gravity,
            Allocation.of(v),
            plant.rotor_time_constant,
            s.force_disturbance,
            s.torque_disturbance,
            s.physics_rate,
            noise,
            s.seed,
            v.motor_model,
            plant_matrix=plant.matrix,
            parasitic_drag=plant.parasitic_drag,
            rotor_drag=plant.rotor_drag,
            wind=plant.air(),
        )
        quad.reset(
            s.initial_position,
            s.initial_velocity,
            euler_zyx_to_rot(*np.radians(s.initial_rpy_deg)),
            s.initial_angular_velocity,
        )
        return quad

    def reset(self, p, v, R, w, rotors=None) -> None:
        hover = self.m * self.g / 4.0
        self.state = RigidBodyState(
            np.asarray(p, float).copy(),
            np.asarray(v, float).copy(),
            rot_to_quat(R),
            np.asarray(w, float).copy(),
            np.full(4, hover) if rotors is None else np.asarray(rotors, float),
        )
        self.t = 0.0

    # -- dynamics -------------------------------------------------------
    def wrench(self, rotors):
        """(T, τ) produced by the rotor thrusts ``rotors`` (N), by (9) (the plant's)."""
        w = np.asarray(self._A, float) @ np.asarray(rotors, float)
        return float(w[0]), w[1:]

    def _refresh(self) -> None:
        """Cache the model constants as Python floats for the scalar RK4.

        Called by ``__init__`` and at the start of every :meth:`step`, so
        parameters changed between steps (``m``, ``J``, ``dp``, ``dth``,
        ``tau_r``, ``motor_model``, ...) take effect at the next step, as before.
        The last constant is the allocation of the rotor state (:func:`rk4_step`)."""
        if self.motor_model not in MOTOR_MODELS:
            raise ValueError(f"motor_model must be one of {MOTOR_MODELS}, got {self.motor_model!r}")
        m, g = float(self.m), float(self.g)
        dp0, dp1, dp2 = np.asarray(self.dp, float).tolist()
        A = self._A
        # -g e3 + dp/m, exactly as the vector expression rounds it (-0.0 + x == x)
        self._k = (
            m,
            *np.asarray(self.J, float).tolist(),
            *np.asarray(self.dth, float).tolist(),
            dp0 / m,
            dp1 / m,
            -g + dp2 / m,
            float(self.tau_r) if self.tau_r > 0 else None,  # None: no lag
            None if A is None else np.asarray(A, float).ravel().tolist(),
            _alloc_sq if self.motor_model == "rotor_speed" and self.tau_r > 0 else _alloc,
            self._aero(),
        )

    def _aero(self):
        """``k[13]``: the drag and the wind of the step with ``math.sqrt``, or None (no drag)."""
        if not has_drag(self.parasitic_drag, self.rotor_drag):
            return None
        return (*self.parasitic_drag, self.rotor_drag, *self.wind, math.sqrt)

    def step(self, dt: float, rotor_cmd=None, wrench=None) -> None:
        """Advance by ``dt`` s holding the rotor command (N, clipped to the
        rotor limits) or, with ``wrench=(T, τ)``, an ideal thrust and torque.
        With the rotor_speed model and the lag on, the substeps carry ``sqrt`` of the
        rotor thrusts and of the command (a thrust below 0 counts as 0), squared back
        at the end (``sqrt(s * s) == s`` in binary floating point: no drift)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if wrench is None:
            if self.alloc is None:
                raise ValueError("rotor_cmd needs a Quadrotor with an allocation; give wrench=(T, τ)")
            sat = self.alloc.saturate(rotor_cmd)
            if self.tau_r <= 0.0:
                self.state.rotors = sat.copy()
            cmd: tuple | None = tuple(sat.tolist())
        else:
            cmd = None
            wrench = (float(wrench[0]), *np.asarray(wrench[1], float).tolist())
        n = max(1, int(math.ceil(dt / self.h_max - 1e-9)))
        h = dt / n
        if self.air is not None:
            self.wind = self.air.advance(dt)
        st = self.state
        x = st.p.tolist() + st.v.tolist() + st.q.tolist() + st.w.tolist() + st.rotors.tolist()
        self._refresh()
        k = self._k
        if k[12] is _alloc_sq and cmd is not None:  # rotor_speed with the lag: carry s = sqrt(T)
            sqrt = math.sqrt
            x[13:17] = [sqrt(max(r, 0.0)) for r in x[13:17]]
            cmd = tuple([sqrt(c) for c in cmd])
            for _ in range(n):
                x = rk4_step(x, h, cmd, wrench, k)
            x[13:17] = [s * s for s in x[13:17]]
        else:
            for _ in range(n):
                x = rk4_step(x, h, cmd, wrench, k)
        self.state = RigidBodyState(
            np.array(x[0:3], float),
            np.array(x[3:6], float),
            np.array(x[6:10], float),
            np.array(x[10:13], float),
            np.array(x[13:17], float),
        )
        self.t += dt

    # -- sensing ----------------------------------------------------------
    def measure(self):
        """(p, v, R, ω) with the configured Gaussian noise."""
        sp, sa, sv, sw = self.noise_std
        x = self.state
        rng = self.rng
        p = x.p + (rng.normal(0.0, sp, 3) if sp > 0 else 0.0)
        v = x.v + (rng.normal(0.0, sv, 3) if sv > 0 else 0.0)
        q = quat_multiply(x.q, _exp_quat(rng.normal(0.0, sa, 3))) if sa > 0 else x.q
        w = x.w + (rng.normal(0.0, sw, 3) if sw > 0 else 0.0)
        return p, v, quat_to_rot(q / np.linalg.norm(q)), w
