r"""Loop margins of the law linearised about hover: gain, phase and delay margin per loop.

The certificate's bounds (40), (60) say nothing about phase: with Table 1's light
attitude damping (kω = Mω = 0.05) a rotor lag of a few tens of ms, a measurement
latency or a slow control rate make the loop oscillate long before any bound is
reached (docs/certifier.md). This module linearises the closed loop about
hover in the saturations' linear region and reports, per loop, the gain margin,
the phase margin, the delay margin and the crossover frequency;
:func:`margin_conditions` turns them into the certifier's ``margin_*`` conditions.

The linear law (derived from the code, checked against finite differences of
:class:`~.controller.TrackingController` in ``test/test_margins.py``)
------------------------------------------------------------------------------
About hover (``pd`` constant, ``Rr = I``: yaw 0, world ENU = body FLU) every σ is
replaced by its slope at 0, ``σ'(0)`` (1 for tanh and algebraic, 1/ARCTAN_STRETCH
for arctan, :mod:`.saturation`); σ''(0) = 0, so the squared terms of (44) vanish.

Attitude (47), per body axis i with ``φ`` the small rotation angle of ``R̃ = Rdᵀ R``
(the MRP is ``ϑ̃ = tan(φ/4) ≈ φ/4``, ``T(0) = I/4``, ``ω̄ = ωd``, ``τf = −J ω̇d``)::

    τ = −a (φ − φd) − b (ω − ωd) − e ϵ̃ + J ω̇d,   a = kϑ σϑ'(0)/16,  b = kω σω'(0),
                                                  e = kϵ σϵ'(0)
    ϵ̃̇ = eω (ω − ωd) + eφ (φ − φd)               (eω, eφ) = kϑ (1, 0)     rate (the paper's)
                                                           kϑ (1, cϵ/4) rate_mrp
                                                           kϑ (0, cϵ/4) mrp

so Table 1's roll loop is ``J1 φ̈ = −(0.75 φ + 0.05 φ̇ + 0.001 ϵ̃)`` with ``ϵ̃ = 12 φ``
(the paper's rate integral is, linearised, 1.6 % more stiffness, not integral action).

Position (13)–(19), (44), per world axis with ``A = kv σv'(0)``, ``B = kζ σζ'(0)``,
``Kp = kp σp'(0)`` (nominal-loop derivatives, as the code computes them)::

    z2 = ṽ + Kp p̃,        up − g e3 = −A z2 − B ζ,      ζ̇ = A z2
    ż2 = (up − g e3) + Kp ṽ,                            u̇p = −A ż2 − B ζ̇
    z̈2 = u̇p + Kp (up − g e3),                           üp = −A z̈2 − B A ż2

and the desired attitude (11), (42), (43) at hover: ``Rd ≈ I + [φd]×`` with
``φd = (−up,y, up,x, 0)/g``, ``ωd = (−u̇p,y, u̇p,x, ·)/g``, ``ω̇d = (−üp,y, üp,x, ·)/g``.
The vehicle (7): ``p̈x = g φy``, ``p̈y = −g φx``, ``p̈z = T/m − g``, ``Ji φ̈i = τi``.
So x pairs with pitch (sign +1) and y with roll (sign −1, which the loop does not
see: φ → −φ maps one onto the other). The thrust is ``T = m ‖up‖ ≈ m up,z``.

Actuators and timing
--------------------
- Motor lag: each rotor's thrust follows its command through ``1/(1 + τm s)``
  (``vehicle.rotor_time_constant``; for ``motor_model: rotor_speed`` the speed lags
  with τm and ``T = kT ω²`` linearises to the same thrust lag about hover), so
  thrust and the three torques (linear in the rotor thrusts, (9)) lag alike.
  The margins count τm whatever ``simulation.rotor_lag`` says: they are the
  vehicle's, not the simulator's.
- The controller runs at ``simulation.control_rate`` (period T), holds its command
  over the period (zero-order hold) and reads a measurement ``simulation.odom_latency``
  old (a whole number n of periods, the config's rule), and advances ζ and ϵ̃ by
  forward Euler from the rates of the previous step (``controller.py``).

The model is the exact discrete loop, not a half-period delay: the plant
(lag + integrators) is discretised with the zero-order hold (``exp`` of the
augmented matrix), the latency is ``z⁻ⁿ`` and the integrals are ``T/(z − 1)``,
which is what the code does at the sample instants; frequency responses are
evaluated at ``z = e^{jωT}``, ``0 < ω < π/T``. Why: it is exact for any rate
(the half-period delay ignores the hold's sinc and the sampler's aliasing), the
latency is represented exactly (``e^{−jωnT}`` on the grid, no Padé error for
0–60 ms or more), and closed-loop stability comes from the eigenvalues of one
matrix instead of counting Nyquist encirclements of a delayed loop. For Table 1's
roll loop the half-period model agrees within 0.05° at 100 Hz (ωc T = 0.26) and
2.5° at 25 Hz (``test/test_margins.py``).

The loops
---------
- ``roll``, ``pitch``, ``yaw``: the attitude loop of one body axis with Rd held
  (position loop open), broken at the torque command.
- ``horizontal``: x (pitch inside) and y (roll inside) with the attitude loop
  closed, broken at the position part of the torque command
  (``L = Lpos/(1 + Latt)``, ``(1 + L)(1 + Latt)`` the whole axis); the worse of the
  two per metric. Its delay margin is an extra delay on the position path alone.
- ``vertical``: the thrust path, ``up,z → T → p̈z`` with the motor lag, broken at
  the thrust command.

Margins, from the loop response ``L(e^{jωT})`` (negative feedback, ``1 + L = 0``):
at each gain crossover ωi (``|L| = 1``) the phase margin ``PMi = ∠L + 180°`` in
(−180°, 180°]; the reported phase margin is the one of least magnitude (python-
control's convention) and ``crossover_rad_s`` its frequency; the delay margin is
``min_i (PMi mod 360°)/ωi`` (the least extra pure delay that puts a crossover on
−1); the gain margin is ``1/|L|`` at the phase crossover (``∠L = −180°``) nearest
to 1 in log (< 1: a gain reduction destabilises, as in the type-3 vertical loop).
A loop whose linearised closed loop is unstable (an eigenvalue with ``|z| ≥ 1``)
has no margin: −inf phase and delay margins, nan gain margin.

The ϵ̃ memory mode. An integral of ω̃ (``rate``, ``rate_mrp``) leaves, with Rd held,
one eigenvalue at exactly z = 1 that the torque does not drive: the memory of the
rotation travelled (docs/certifier.md). With the position loop closed
the mode drifts off z = 1 and, for Table 1, grows at 0.13–0.14 /s until σϵ
saturates (weak point 2; :func:`closed_loop_spectra`). It is the same for every
lag, latency and rate, so it says nothing about phase: the margins set it aside
and report its rate (``drift_rate_per_s``), which is not a condition.

python-control is the tests' reference for all of this (closed forms, its margins and
poles of the same loops, its zoh and Padé); it is not imported here because importing
it (scipy.signal, matplotlib) takes seconds that every certify (every node start and
simulation) would pay.

Frames: world ENU, body FLU; no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import lru_cache

import numpy as np

from .condition import Condition
from .saturation import Saturation, per_axis

#: the loops of :func:`loop_margins`, in the order the certificate lists them
LOOPS = ("roll", "pitch", "yaw", "horizontal", "vertical")
#: the longest latency, in control periods, that the margins evaluate (one state per period
#: in the closed-loop matrix, kept under the size where a threaded BLAS makes its eigenvalues
#: take seconds: 0.8 s at 100 Hz, 80 ms at 1 kHz); a longer one fails every margin
#: condition, saying so
MAX_LATENCY_PERIODS = 80

# the frequency grid: points per decade of the logarithmic grid, its lowest frequency
# (below every crossover of a type-2 loop with sane gains), and the phase step of the
# linear grid that resolves the delay's rotation (rad per point)
_PER_DECADE = 200
_W_LOW = 1e-4
_PHASE_STEP = 0.2
_ROOT_STEPS = 40
# |z − 1| below which an eigenvalue is the rate integral's neutral memory mode, and the
# steps of each leg of the continuation that follows it (closed_loop_spectra)
_UNIT_MODE_TOL = 1e-6
_CONTINUATION_STEPS = 16


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one linearised loop (see the module docstring)."""

    gain_margin: float  # 1/|L| at the phase crossover nearest 1 in log; inf: none; nan: unstable
    phase_margin_deg: float  # deg, at crossover_rad_s; inf: no gain crossover; -inf: unstable
    delay_margin_s: float  # s, least extra delay to instability; -inf: unstable
    crossover_rad_s: float  # rad/s, the gain crossover of phase_margin_deg; nan: none
    stable: bool = True  # the linearised closed loop is stable
    spectral_radius: float = 0.0  # largest |z| of its closed-loop eigenvalues (< 1: stable)
    drift_rate_per_s: float = math.nan  # 1/s, growth rate ln|z|/T of the ϵ̃ memory mode set aside

    def as_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------
# the linear law
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearLaw:
    """The law of ``cfg`` linearised about hover (module docstring): the attitude gains
    of (47) per body axis (roll, pitch, yaw) and the position coefficients of (19), (44)
    over ``(p̃, ṽ, ζ)`` of one world axis."""

    a: tuple  # ∂τi/∂φi = −ai: kϑ,i σϑ,i'(0)/16, N m/rad
    b: tuple  # ∂τi/∂ωi = −bi: kω,i σω,i'(0), N m s
    e: tuple  # ∂τi/∂ϵ̃i = −ei: kϵ,i σϵ,i'(0)
    eps_omega: tuple  # ∂ϵ̃̇i/∂ω̃i
    eps_phi: tuple  # ∂ϵ̃̇i/∂φ̃i (φ̃ = 4 ϑ̃)
    up: tuple  # up − g e3 over (p̃, ṽ, ζ), one world axis
    up_dot: tuple  # u̇p
    up_ddot: tuple  # üp
    zeta_dot: tuple  # ζ̇
    g: float
    mass: float
    inertia: tuple  # J diagonal, body FLU

    def attitude_matrices(self, axis: int):
        """(Dc, Cc, Ec, Fc) of the attitude law of body axis ``axis`` (0 roll, 1 pitch,
        2 yaw): ``u = Dc y + Cc xc``, ``ẋc = Ec y + Fc xc`` with ``y = (φ, ω)``,
        ``xc = (ϵ̃,)``, ``u = τ``."""
        i = axis
        return (
            np.array([[-self.a[i], -self.b[i]]]),
            np.array([[-self.e[i]]]),
            np.array([[self.eps_phi[i], self.eps_omega[i]]]),
            np.zeros((1, 1)),
        )

    def horizontal_matrices(self, sign: float, axis: int, coupling: float = 1.0):
        """(Dc, Cc, Ec, Fc) of one horizontal axis with its attitude axis: ``y = (p̃, ṽ, φ,
        ω)``, ``xc = (ζ, ϵ̃)``, ``u = τ``; ``sign`` +1 for x with pitch (``axis`` 1: φd =
        up,x/g), −1 for y with roll (``axis`` 0: φd = −up,y/g). ``coupling`` scales what ϵ̃̇
        reads of the position loop (through φd, ωd; 1: the law), for the continuation of
        :func:`closed_loop_spectra`."""
        U, Ud, Udd, Z = (np.array(c) for c in (self.up, self.up_dot, self.up_ddot, self.zeta_dot))
        a, b, e, e_w, e_f, J = (
            self.a[axis], self.b[axis], self.e[axis], self.eps_omega[axis], self.eps_phi[axis],
            self.inertia[axis],
        )  # fmt: skip
        k = sign / self.g
        # τ = −a(φ − φd) − b(ω − ωd) − e ϵ̃ + J ω̇d with (φd, ωd, ω̇d) = k (up, u̇p, üp)
        pos = k * (a * U + b * Ud + J * Udd)
        # ϵ̃̇ = eω(ω − ωd) + eφ(φ − φd)
        eps_pos = -coupling * k * (e_w * Ud + e_f * U)
        Dc = np.array([[pos[0], pos[1], -a, -b]])
        Cc = np.array([[pos[2], -e]])
        Ec = np.array([[Z[0], Z[1], 0.0, 0.0], [eps_pos[0], eps_pos[1], e_f, e_w]])
        Fc = np.array([[Z[2], 0.0], [eps_pos[2], 0.0]])
        return Dc, Cc, Ec, Fc

    def vertical_matrices(self):
        """(Dc, Cc, Ec, Fc) of the vertical axis: ``y = (p̃z, ṽz)``, ``xc = (ζz,)``,
        ``u = T/m − g`` (T = m‖up‖ ≈ m up,z)."""
        U, Z = self.up, self.zeta_dot
        return (
            np.array([[U[0], U[1]]]),
            np.array([[U[2]]]),
            np.array([[Z[0], Z[1]]]),
            np.array([[Z[2]]]),
        )


def linear_law(cfg) -> LinearLaw:
    """The :class:`LinearLaw` of ``cfg`` (module docstring)."""
    c, veh = cfg.controller, cfg.vehicle

    def slope(level: float) -> float:  # σ'(0) of the configured family
        return float(Saturation(level, c.saturation).d1(0.0))

    def axes(gain, level) -> np.ndarray:  # k σ'(0) per body axis (per_axis: 1 or 3 values)
        return np.array([k * slope(m) for k, m in zip(per_axis(gain), per_axis(level))])

    k_theta = np.array(per_axis(c.k_theta))
    a = axes(c.k_theta, c.M_theta) / 16.0  # T(0)ᵀ σϑ(kϑ φ/4) = kϑ σϑ'(0) φ/16
    b = axes(c.k_omega, c.M_omega)
    e = axes(c.k_eps, c.M_eps)
    eps_omega = k_theta * (1.0 if c.attitude_integral in ("rate", "rate_mrp") else 0.0)
    eps_phi = k_theta * (c.c_eps / 4.0 if c.attitude_integral in ("rate_mrp", "mrp") else 0.0)
    A, B, Kp = c.k_v * slope(c.M_v), c.k_zeta * slope(c.M_zeta), c.k_p * slope(c.M_p)
    # vectors over (p̃, ṽ, ζ): (13)–(19) and (44) on the nominal loop, σ → σ'(0)
    e_v, e_z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    z2 = np.array([Kp, 1.0, 0.0])  # (17)
    up = -A * z2 - B * e_z  # (19), up − g e3 − p̈d
    zeta_dot = A * z2
    z2_dot = up + Kp * e_v  # ṽ̇ = up − g e3 on the nominal loop
    up_dot = -A * z2_dot - B * zeta_dot  # (44)
    z2_ddot = up_dot + Kp * up  # ṽ̈ = u̇p; kp² σ''p ṽ² = 0
    up_ddot = -A * z2_ddot - B * (A * z2_dot)  # ζ̈ = kv σ'v ż2; σ''v, σ''ζ terms 0

    def t(x) -> tuple:
        return tuple(float(v) for v in x)

    return LinearLaw(
        t(a), t(b), t(e), t(eps_omega), t(eps_phi), t(up), t(up_dot), t(up_ddot), t(zeta_dot),
        float(veh.gravity), float(veh.mass), t(veh.inertia),
    )  # fmt: skip


# ---------------------------------------------------------------------------
# the discrete loops
# ---------------------------------------------------------------------------
def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small square matrix: scaling and squaring of the Taylor
    series (numpy only; the plants here have at most five states)."""
    M = np.asarray(M, float)
    norm = float(np.max(np.sum(np.abs(M), axis=1))) if M.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0)
    X = M / 2.0**s
    E = np.eye(len(M))
    term = np.eye(len(M))
    for k in range(1, 20):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of ``ẋ = A x + B u`` with u held over each period T (zero-order hold)."""
    d, m = B.shape
    M = np.zeros((d + m, d + m))
    M[:d, :d], M[:d, d:] = A, B
    E = expm(M * T)
    return E[:d, :d], E[:d, d:]


@dataclass(frozen=True)
class DiscreteLoop:
    """A plant held by a zero-order hold, a measurement ``n`` periods late and the linear
    controller: ``x⁺ = Ad x + Bd u(k − n)``, ``y = C x``, ``u = Dc y + Cc xc``,
    ``xc⁺ = xc + T (Ec y + Fc xc)`` (forward Euler, as the controller integrates)."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    Dc: np.ndarray
    Cc: np.ndarray
    Ec: np.ndarray
    Fc: np.ndarray
    T: float
    n: int

    def closed_loop_matrix(self) -> np.ndarray:
        """The state matrix of the closed loop over (plant, delay line, controller)."""
        d, nc, n = len(self.Ad), len(self.Fc), self.n
        N = d + n + nc
        K_y = self.Dc @ self.C  # u = K_y x + Cc xc
        A = np.zeros((N, N))
        ic = d + n
        A[:d, :d] = self.Ad
        if n == 0:
            A[:d, :d] += self.Bd @ K_y
            A[:d, ic:] = self.Bd @ self.Cc
        else:
            A[:d, d + n - 1] = self.Bd[:, 0]
            A[d, :d], A[d, ic:] = K_y[0], self.Cc[0]
            for j in range(1, n):
                A[d + j, d + j - 1] = 1.0
        A[ic:, :d] = self.T * self.Ec @ self.C
        A[ic:, ic:] = np.eye(nc) + self.T * self.Fc
        return A

    def plant_response(self, w: np.ndarray) -> np.ndarray:
        """``C (zI − Ad)⁻¹ Bd`` at ``z = e^{jωT}``: (len(w), outputs)."""
        z = np.exp(1j * np.asarray(w, float) * self.T)
        M = z[:, None, None] * np.eye(len(self.Ad)) - self.Ad
        X = np.linalg.solve(M, np.broadcast_to(self.Bd.astype(complex), (len(z),) + self.Bd.shape))
        return (self.C @ X)[:, :, 0]

    def controller_response(self, w: np.ndarray) -> np.ndarray:
        """``Dc + Cc (zI − I − T Fc)⁻¹ T Ec`` at ``z = e^{jωT}``: (len(w), inputs)."""
        z = np.exp(1j * np.asarray(w, float) * self.T)
        nc = len(self.Fc)
        M = z[:, None, None] * np.eye(nc) - (np.eye(nc) + self.T * self.Fc)
        Bc = (self.T * self.Ec).astype(complex)
        X = np.linalg.solve(M, np.broadcast_to(Bc, (len(z),) + Bc.shape))
        return self.Dc[0] + (self.Cc @ X)[:, 0, :]

    def terms(self, w: np.ndarray) -> np.ndarray:
        """``−z⁻ⁿ Kj(z) Gj(z)`` per measured signal j: the loop response broken at the
        command is their sum; (len(w), outputs)."""
        z_n = np.exp(-1j * np.asarray(w, float) * self.T * self.n)
        return -z_n[:, None] * self.controller_response(w) * self.plant_response(w)


def _plant(kind: str, J: float, g: float, tau_m: float, sign: float = 1.0, gain: float = 1.0):
    """(A, B, C) of the continuous plant of a loop: ``attitude`` (φ, ω, torque),
    ``horizontal`` (p, v, φ, ω, torque; v̇ = sign g φ), ``vertical`` (p, v, thrust/m);
    ``gain`` scales the actuator (the model's mass over the plant's, for the thrust)."""
    lag = -1.0 / tau_m
    if kind == "attitude":
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / J], [0.0, 0.0, lag]])
    elif kind == "horizontal":
        A = np.zeros((5, 5))
        A[0, 1], A[1, 2], A[2, 3], A[3, 4], A[4, 4] = 1.0, sign * g, 1.0, 1.0 / J, lag
    else:
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, lag]])
    d = len(A)
    B = np.zeros((d, 1))
    B[-1, 0] = -lag * gain
    C = np.eye(d)[: d - 1]  # every state but the lagged actuator
    return A, B, C


def _plants(
    cfg, inertia_factor: float = 1.0, mass_factor: float = 1.0
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(Ad, Bd, C) of the zero-order-hold plant of each loop of :func:`discrete_loops`: the
    model's, or a vehicle with ``inertia_factor`` times its inertia and ``mass_factor`` times
    its mass (the law keeps the model's: the thrust reaches ``p̈z`` scaled by ``1/mass_factor``)."""
    veh, T = cfg.vehicle, 1.0 / cfg.simulation.control_rate
    g, tau_m = float(veh.gravity), float(veh.rotor_time_constant)
    J1, J2, J3 = (float(j) * inertia_factor for j in veh.inertia)

    def held(kind, J, sign=1.0):
        A, B, C = _plant(kind, J, g, tau_m, sign, 1.0 / mass_factor if kind == "vertical" else 1.0)
        return (*zoh(A, B, T), C)

    return {
        "roll": held("attitude", J1),
        "pitch": held("attitude", J2),
        "yaw": held("attitude", J3),
        "horizontal_x": held("horizontal", J2, 1.0),
        "horizontal_y": held("horizontal", J1, -1.0),
        "vertical": held("vertical", 1.0),
    }


def discrete_loops(
    cfg, law: LinearLaw | None = None, coupling: float = 1.0, plants=None, n: int | None = None
) -> dict[str, DiscreteLoop]:
    """The linearised loops of ``cfg``: ``roll``, ``pitch``, ``yaw`` (attitude, Rd held),
    ``horizontal_x`` (pitch inside), ``horizontal_y`` (roll inside), ``vertical``; ``law``
    (default :func:`linear_law`) and ``coupling`` (:meth:`LinearLaw.horizontal_matrices`)
    for the continuation of :func:`closed_loop_spectra`; ``n`` the latency in periods
    (default: ``simulation.odom_latency``'s)."""
    law = linear_law(cfg) if law is None else law
    plants = _plants(cfg) if plants is None else plants
    s = cfg.simulation
    T = 1.0 / s.control_rate
    n = latency_periods(cfg) if n is None else n
    matrices = {
        "roll": law.attitude_matrices(0),
        "pitch": law.attitude_matrices(1),
        "yaw": law.attitude_matrices(2),
        "horizontal_x": law.horizontal_matrices(1.0, 1, coupling),
        "horizontal_y": law.horizontal_matrices(-1.0, 0, coupling),
        "vertical": law.vertical_matrices(),
    }
    out = {}
    for name, (Dc, Cc, Ec, Fc) in matrices.items():
        Ad, Bd, C = plants[name]
        out[name] = DiscreteLoop(Ad, Bd, C, Dc, Cc, Ec, Fc, T=T, n=n)
    return out


def loop_response(name: str, loop: DiscreteLoop) -> Callable[[np.ndarray], np.ndarray]:
    """ω ↦ L(e^{jωT}) of a loop of :func:`discrete_loops`: broken at the command, or for
    ``horizontal_*`` at the position part of it (``Lpos/(1 + Latt)``)."""

    def at_command(w):
        return loop.terms(np.atleast_1d(w)).sum(axis=1)

    def at_position(w):
        t = loop.terms(np.atleast_1d(w))
        return t[:, :2].sum(axis=1) / (1.0 + t[:, 2:].sum(axis=1))

    return at_position if name.startswith("horizontal") else at_command


def closed_loop_spectra(
    cfg, law: LinearLaw | None = None, plants=None
) -> dict[str, tuple[np.ndarray, complex | None]]:
    """Per loop of :func:`discrete_loops`: the closed-loop eigenvalues, less the ϵ̃ memory
    mode, and that mode (None without one).

    With an integral of ω̃ (``rate``, ``rate_mrp``) ϵ̃ remembers the rotation travelled: with
    ϵ̃̇ = kϑ ω̃ alone and Rd held, the closed loop has an eigenvalue at exactly z = 1 that the
    torque does not drive (neutral; weak point 1). With the position loop closed, ϵ̃ also
    integrates ωd, which (nominal loop, (44)) exceeds the rate of Rd by kv σv'(0)(φ − φd):
    an integral of the attitude error of the wrong sign, so the mode drifts off z = 1
    (weak point 2; the σϵ saturation bounds it at Mϵ). It is found by continuation from
    z = 1: ϵ̃'s reading of the position loop scaled from 0 to 1, then ``rate_mrp``'s cϵ term
    from 0 to cϵ, following the eigenvalue nearest the last one, without latency (small
    matrices; the latency moves this slow mode by far less than its distance to the
    next one); the eigenvalue of the latent loop nearest it is set aside."""
    law = linear_law(cfg) if law is None else law
    plants = _plants(cfg) if plants is None else plants
    final = {
        name: np.linalg.eigvals(lp.closed_loop_matrix())
        for name, lp in discrete_loops(cfg, law, plants=plants).items()
    }
    if cfg.controller.attitude_integral not in ("rate", "rate_mrp"):
        return {name: (lam, None) for name, lam in final.items()}
    ramp = np.linspace(0.0, 1.0, _CONTINUATION_STEPS + 1)
    path = [(c, 0.0) for c in ramp] + ([(1.0, f) for f in ramp[1:]] if any(law.eps_phi) else [])
    mode: dict[str, complex | None] = {}
    for coupling, f in path:
        variant = replace(law, eps_phi=tuple(x * f for x in law.eps_phi))
        loops = discrete_loops(cfg, variant, coupling, plants, n=0)  # the mode barely moves with n
        for name, lp in loops.items():
            if name == "vertical" or (name in mode and mode[name] is None):
                continue
            if not name.startswith("horizontal") and coupling != 1.0:
                continue  # the attitude loops do not read the position loop
            lam = np.linalg.eigvals(lp.closed_loop_matrix())
            ref = mode.get(name, 1.0)
            i = int(np.argmin(np.abs(lam - ref)))
            if name not in mode and abs(lam[i] - 1.0) > _UNIT_MODE_TOL:
                mode[name] = None  # no neutral mode to start from
                continue
            mode[name] = complex(lam[i])
    out: dict[str, tuple[np.ndarray, complex | None]] = {}
    for name, lam in final.items():
        z = mode.get(name)
        if z is None:
            out[name] = (lam, None)
            continue
        i = int(np.argmin(np.abs(lam - z)))
        out[name] = (np.delete(lam, i), complex(lam[i]))
    return out


# ---------------------------------------------------------------------------
# margins of a frequency response
# ---------------------------------------------------------------------------
def _bracketed_roots(f, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Roots of the real function ``f`` of ω in brackets ``[lo, hi]`` with a sign change,
    vectorised over the brackets: the Illinois variant of regula falsi in log ω (it keeps
    the bracket and converges superlinearly on these smooth functions)."""
    a, b = np.log(lo), np.log(hi)
    fa, fb = f(lo), f(hi)
    c = 0.5 * (a + b)
    side = np.zeros(len(a))
    for _ in range(_ROOT_STEPS):
        d = fb - fa
        c_last = c
        c = np.where(d != 0, (a * fb - b * fa) / np.where(d != 0, d, 1.0), 0.5 * (a + b))
        c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
        if np.all(np.abs(c - c_last) < 1e-13):
            break
        fc = f(np.exp(c))
        like_b = np.sign(fc) == np.sign(fb)  # the root is in [a, c]: c replaces b
        like_a = ~like_b & (np.sign(fc) == np.sign(fa))  # in [c, b]: c replaces a
        fa = np.where(like_b & (side < 0), fa / 2, fa)  # Illinois: the end kept twice is halved
        fb = np.where(like_a & (side > 0), fb / 2, fb)
        b, fb = np.where(like_b, c, b), np.where(like_b, fc, fb)
        a, fa = np.where(like_a, c, a), np.where(like_a, fc, fa)
        side = np.where(like_b, -1.0, np.where(like_a, 1.0, side))
    return np.exp(c)


def frequency_margins(
    L: Callable[[np.ndarray], np.ndarray],
    w_max: float,
    delay: float = 0.0,
    real_at_w_max: bool = False,
    w_min: float = _W_LOW,
) -> LoopMargins:
    """Gain, phase and delay margins and the crossover of the loop response ``L`` (a
    function of ω in rad/s, vectorised) over ``w_min < ω < w_max`` (module docstring).
    ``delay`` (s), an upper estimate of the loop's pure delay, sets the density of the
    grid that finds the phase crossovers (the delay turns the phase by ω·delay);
    ``real_at_w_max``: L is real at ``w_max`` (a discrete loop at the Nyquist frequency),
    where a negative value is a phase crossover too. Stability is not checked here."""
    top = w_max * (1.0 - 1e-9)
    decades = math.log10(top / w_min)
    w_log = np.logspace(math.log10(w_min), math.log10(top), max(int(decades * _PER_DECADE), 2))
    step = _PHASE_STEP / max(delay, 1e-9)
    w_lin = np.arange(step, top, step) if top / step < 2e5 else np.empty(0)
    w = np.unique(np.concatenate((w_log, w_lin)))
    Lw = L(w)

    # gain crossovers |L| = 1 (the delay does not change |L|)
    def log_mag(x):
        return np.log(np.abs(L(x)))

    lm = np.log(np.abs(Lw))
    i = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]
    wc = _bracketed_roots(log_mag, w[i], w[i + 1]) if len(i) else np.empty(0)
    pm = np.remainder(np.angle(L(wc)) + 2.0 * math.pi, 2.0 * math.pi) - math.pi if len(wc) else wc
    pm = np.where(pm <= -math.pi, pm + 2.0 * math.pi, pm)  # PMi = ∠L + 180° in (−180°, 180°]

    # phase crossovers ∠L = −180°: Im L changes sign where Re L < 0
    def imag(x):
        return np.imag(L(x))

    im, re = np.imag(Lw), np.real(Lw)
    j = np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (re[:-1] < 0) & (re[1:] < 0))[0]
    w180 = _bracketed_roots(imag, w[j], w[j + 1]) if len(j) else np.empty(0)
    gms = list(1.0 / np.abs(L(w180))) if len(w180) else []
    if real_at_w_max:
        end = complex(L(np.array([w_max]))[0])
        if end.real < 0:
            gms.append(1.0 / abs(end))
    gms = [g for g in gms if g > 0.0 and math.isfinite(g)]
    gm = min(gms, key=lambda g: abs(math.log(g))) if gms else math.inf

    if not len(wc):
        return LoopMargins(gm, math.inf, math.inf, math.nan)
    k = int(np.argmin(np.abs(pm)))
    dm = float(np.min(np.remainder(pm, 2.0 * math.pi) / wc))
    return LoopMargins(float(gm), math.degrees(float(pm[k])), dm, float(wc[k]))


def _margins_of(name: str, loop: DiscreteLoop, spectrum: tuple[np.ndarray, complex | None]) -> LoopMargins:
    lam, memory = spectrum
    rho = float(np.max(np.abs(lam))) if len(lam) else 0.0
    drift = math.log(abs(memory)) / loop.T if memory is not None else math.nan
    if not rho < 1.0:
        return LoopMargins(math.nan, -math.inf, -math.inf, math.nan, False, rho, drift)
    m = frequency_margins(
        loop_response(name, loop),
        math.pi / loop.T,
        delay=(loop.n + 1) * loop.T,
        real_at_w_max=True,
    )
    return LoopMargins(
        m.gain_margin, m.phase_margin_deg, m.delay_margin_s, m.crossover_rad_s, True, rho, drift
    )


def _worse(a: LoopMargins, b: LoopMargins) -> LoopMargins:
    """Per metric the worse of two loops (the horizontal x and y)."""
    if not (a.stable and b.stable):
        return a if not a.stable else b
    drifts = [d for d in (a.drift_rate_per_s, b.drift_rate_per_s) if not math.isnan(d)]
    first = a if a.phase_margin_deg <= b.phase_margin_deg else b
    gm = min(
        (a.gain_margin, b.gain_margin),
        key=lambda g: abs(math.log(g)) if g > 0 and math.isfinite(g) else math.inf,
    )
    return LoopMargins(
        gm,
        first.phase_margin_deg,
        min(a.delay_margin_s, b.delay_margin_s),
        first.crossover_rad_s,
        True,
        max(a.spectral_radius, b.spectral_radius),
        max(drifts) if drifts else math.nan,
    )


def loop_margins(cfg) -> dict[str, LoopMargins]:
    """The :class:`LoopMargins` of each loop of :data:`LOOPS` for ``cfg`` (module
    docstring); ``horizontal`` is per metric the worse of x (pitch inside) and y (roll
    inside). Kept for the last configs (a config is frozen; the nodes and the tests certify
    the same one again and again)."""
    try:
        return dict(_cached_margins(cfg))
    except TypeError:  # a config that does not hash (not a Config): computed each time
        return _loop_margins(cfg)


@lru_cache(maxsize=32)
def _cached_margins(cfg) -> dict[str, LoopMargins]:
    return _loop_margins(cfg)


def latency_periods(cfg) -> int:
    """``simulation.odom_latency`` in control periods (a whole number: the config's rule)."""
    s = cfg.simulation
    return int(round(s.odom_latency * s.control_rate))


def plant_margins(cfg, inertia_factor: float, mass_factor: float) -> dict[str, LoopMargins]:
    """:func:`loop_margins` of the model's law on a vehicle with ``inertia_factor`` times the
    model's inertia and ``mass_factor`` times its mass (the certifier's robust corners)."""
    return _loop_margins(cfg, _plants(cfg, inertia_factor, mass_factor))


def _loop_margins(cfg, plants=None) -> dict[str, LoopMargins]:
    if latency_periods(cfg) > MAX_LATENCY_PERIODS:  # the delay line would make the eigenproblem huge
        none = LoopMargins(math.nan, -math.inf, -math.inf, math.nan, False, math.nan)
        return dict.fromkeys(LOOPS, none)
    law = linear_law(cfg)
    plants = _plants(cfg) if plants is None else plants
    spectra = closed_loop_spectra(cfg, law, plants)
    m = {
        name: _margins_of(name, lp, spectra[name])
        for name, lp in discrete_loops(cfg, law, plants=plants).items()
    }
    return {
        "roll": m["roll"],
        "pitch": m["pitch"],
        "yaw": m["yaw"],
        "horizontal": _worse(m["horizontal_x"], m["horizontal_y"]),
        "vertical": m["vertical"],
    }


_TITLES = {
    "roll": "roll attitude loop",
    "pitch": "pitch attitude loop",
    "yaw": "yaw attitude loop",
    "horizontal": "horizontal position loop (attitude inside)",
    "vertical": "vertical position loop (thrust path)",
}


_BIG = float(np.finfo(float).max)  # an infinite margin (no crossover) holds: a finite rhs


def compared(m: LoopMargins) -> tuple[float, float]:
    """(phase margin deg, delay margin s) of one loop as the conditions compare them: an
    infinite margin as the largest float, an unstable loop's as -inf."""
    if not m.stable:
        return -math.inf, -math.inf
    return min(m.phase_margin_deg, _BIG), min(m.delay_margin_s, _BIG)


def required_delay_margin(cfg) -> float:
    """``controller.min_delay_margin``, or when unset ``simulation.odom_latency`` plus one
    control period (s)."""
    c, s = cfg.controller, cfg.simulation
    return c.min_delay_margin if c.min_delay_margin is not None else s.odom_latency + 1.0 / s.control_rate


def margin_conditions(cfg, margins: dict[str, LoopMargins] | None = None) -> list[Condition]:
    """``margin_<loop>_phase`` (PM ≥ ``controller.min_phase_margin``) and
    ``margin_<loop>_delay`` (DM ≥ :func:`required_delay_margin`) for each loop, as the
    certifier's conditions ``min <= margin``; ``margins`` from :func:`loop_margins` (computed
    when None). An unstable loop fails both, saying so."""
    margins = loop_margins(cfg) if margins is None else margins
    s, veh = cfg.simulation, cfg.vehicle
    where = (
        f"about hover, τm {veh.rotor_time_constant * 1e3:g} ms, latency {s.odom_latency * 1e3:g} ms, "
        f"{s.control_rate:g} Hz"
    )
    pm_min, dm_min = float(cfg.controller.min_phase_margin), float(required_delay_margin(cfg))
    dm_src = "min_delay_margin" if cfg.controller.min_delay_margin is not None else "latency + one period"
    out = []
    for name in LOOPS:
        m, title = margins[name], _TITLES[name]
        if not m.stable:
            if math.isnan(m.spectral_radius):
                why = (
                    f"{title}: latency of {latency_periods(cfg)} control periods, more than the "
                    f"{MAX_LATENCY_PERIODS} the margins evaluate ({where})"
                )
            else:
                why = f"{title}: UNSTABLE in closed loop (largest |z| = {m.spectral_radius:.5g}), no margin ({where})"
            out.append(Condition(f"margin_{name}_phase", pm_min, -math.inf, "<=", why))
            out.append(Condition(f"margin_{name}_delay", dm_min, -math.inf, "<=", why))
            continue
        pm, dm = compared(m)
        out.append(
            Condition(
                f"margin_{name}_phase",
                pm_min,
                pm,
                "<=",
                f"{title}: min_phase_margin <= phase margin, deg (ωc {m.crossover_rad_s:.3g} rad/s; {where})",
            )
        )
        out.append(
            Condition(
                f"margin_{name}_delay", dm_min, dm, "<=", f"{title}: {dm_src} <= delay margin, s ({where})"
            )
        )
    return out
