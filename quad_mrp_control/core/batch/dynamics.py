"""The vehicle model (7) of :mod:`..sim.dynamics` over N vehicles at once.

:class:`BatchQuadrotor` is N :class:`~quad_mrp_control.core.sim.dynamics.Quadrotor`
side by side, with a leading batch axis on every state, command, disturbance
and measurement. Frames as in the scalar model: world ENU (z up, gravity
``-g e3``), body FLU (REP-103), ``R`` body→world, ``ω`` in the body frame;
quaternions scalar first, body→world.

``ṗ = v``, ``v̇ = -g e3 + R e3 T/m + dp/m``, ``Ṙ = R[ω]×``,
``J ω̇ = Jω × ω + τ + dϑ``, ``(T, τ) = A [T1..T4]`` (9); each rotor follows
its command, clipped to ``[0, Ti,max]``, through the scalar model's motor model
(``motor_model``): ``Ṫi = (sat(Ti,cmd) - Ti)/τr`` (``"thrust"``, the default) or
``ṡi = (sqrt(sat(Ti,cmd)) - si)/τr``, ``Ti = si²`` (``"rotor_speed"``, a first-order
lag of the rotor speed ``ωi ∝ si``; the integrators carry ``si``, the state shows
thrusts), or instantly with ``τr = 0``. The motor model, the gravity and the rotor
limits are shared by the batch; the plant (mass, inertia, the rotors' wrench ``A``
about the centre of mass, the motor time constant, the drag and the wind of
``sim/plant.py``: one per vehicle or one for all, the lag on for all or off for
all), the initial states, the constant force (world) and torque (body)
disturbances and the noise seeds are per vehicle.

Integrators:

* ``"rk4"`` (the default, the reference): the scalar model's RK4 at
  ``physics_rate`` on the 17 states (p, v, q, ω, rotors), the quaternion
  renormalised after every substep: the operations of the scalar model's step
  function (``sim/dynamics.rk4_step``, the one home of the integration) on rows
  of N, in place and a block of rows per ufunc call where the scalar step repeats
  an expression per component (:class:`_Rk4Many`), so vehicle i of the batch is
  bit-identical to a scalar Quadrotor given the same initial state, disturbances
  and commands. ``scalar_rk4=True`` runs ``rk4_step`` itself on arrays of N
  instead (the same bits, 1.3x slower); a batch with drag always runs it (the
  in-place form has no aerodynamics).
  A coarser ``physics_rate`` (say 4 substeps a control period) is the faster
  option: over 10 s of config/paper_sim.yaml at 400 Hz the position stays within
  0.005 mm of the 1 kHz run in the closed loop, 0.44 mm with the commands replayed
  open loop, at 2-4x the speed (``benchmarks/bench_batch_dynamics.py``).
* ``"exp-rk4"``: the exact rotor-lag solution ``Ti(t) = c + (Ti(0) - c) e^{-t/τr}``
  (rotor_speed: ``si(t)`` of that form, ``Ti = si²``) over each held command and RK4
  on the rigid body (13 states) with ``coarse_substeps`` steps per
  :meth:`BatchQuadrotor.step`, the thrust and torque evaluated at the exact rotor
  thrusts of each RK4 stage time. Fourth
  order, but with a larger error than the coupled RK4 at the same step and cost
  (paper_sim, 10 s, 4 substeps: 0.037 mm closed loop, 3.9 mm open loop): kept for
  comparison; prefer ``"rk4"`` at a coarser ``physics_rate``.

Measurements (:meth:`BatchQuadrotor.measure`) add the scalar model's seeded
Gaussian noise with one ``numpy.random.Generator`` per vehicle, seeded as the
scalar model is (``default_rng(seed)``) and consumed in its order (position,
velocity, attitude, body rate, three draws each, for the non-zero standard
deviations), so vehicle i's measurement sequence is the scalar one with
seed i, whatever the batch it runs in. The draws are taken ``noise_block``
measurements ahead per vehicle (one generator call per vehicle per block,
the same stream: ``Generator.normal(0, s, 3)`` is ``0 + s·standard_normal(3)``
drawn in sequence), so a vehicle's generator is ahead of the scalar one's
between blocks; ``noise_block=1`` keeps them in step. The noisy attitude is
composed as the scalar model composes it, its dot products and norms with
numpy's own dot loop (``np.vecdot``, the kernel of the scalar ``@`` and
``np.linalg.norm``, which may fuse multiply-adds) and its sine and cosine with
``math``, so the measurements are bit-identical too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import MOTOR_MODELS
from ..law.allocation import Allocation
from ..law.rotation import euler_zyx_to_rot, quat_to_rot_many, rot_to_quat
from ..sim.dynamics import _alloc, _alloc_sq, _body_deriv, rk4_step
from ..sim.plant import Plant, has_drag

INTEGRATORS = ("rk4", "exp-rk4")


@dataclass
class BatchState:
    """The batch's state, a copy: p, v (N, 3) world; q (N, 4) scalar-first body→world;
    w (N, 3) body rate; rotors (N, 4) actual rotor thrusts, N."""

    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    w: np.ndarray
    rotors: np.ndarray

    @property
    def R(self) -> np.ndarray:
        """(N, 3, 3) body→world."""
        return quat_to_rot_many(self.q)


def _rows(x, n: int, width: int, name: str) -> np.ndarray:
    """``x`` as an (n, width) float array: one row for all vehicles or one per vehicle."""
    a = np.asarray(x, float)
    if a.shape == (width,):
        return np.tile(a, (n, 1))
    if a.shape != (n, width):
        raise ValueError(f"{name}: shape ({width},) or ({n}, {width}) expected, got {a.shape}")
    return a.copy()


def _vdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a_i @ b_i`` with the kernel of the 1-D ``@`` (BLAS ddot, which may
    fuse multiply-adds): what the scalar model's ``@`` and ``np.linalg.norm`` round to."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    if hasattr(np, "vecdot"):  # numpy >= 2
        return np.vecdot(a, b)
    return np.matmul(a[:, None, :], b[:, :, None])[:, 0, 0]  # the same inner dot loop


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a × b`` as :func:`..law.rotation.cross` rounds it."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def _noisy_quat(q: np.ndarray, rv: np.ndarray) -> np.ndarray:
    """``quat_multiply(q, _exp_quat(rv))`` of :mod:`..sim.dynamics` row by row, rounded alike."""
    a = np.sqrt(_vdot(rv, rv))
    small = a < 1e-12
    half = (a / 2).tolist()
    c = np.fromiter(map(math.cos, half), float, len(half))  # the scalar model's libm, not
    s = np.fromiter(map(math.sin, half), float, len(half))  # numpy's SIMD
    safe = np.where(small, 1.0, a)
    e0 = np.where(small, 1.0, c)
    e1 = np.where(small[:, None], 0.5 * rv, s[:, None] * rv / safe[:, None])
    a0, a1 = q[:, 0], q[:, 1:]
    out = np.empty_like(q)
    out[:, 0] = a0 * e0 - _vdot(a1, e1)
    out[:, 1:] = a0[:, None] * e1 + e0[:, None] * a1 + _cross(a1, e1)
    return out


class BatchQuadrotor:
    """N simulated vehicles; see the module docstring.

    ``n`` vehicles of one motor model and rotor limits (``allocation``); ``mass`` a
    float or (n,), ``inertia`` (3,) or (n, 3), ``rotor_time_constant`` a float or (n,)
    (all > 0 or all 0), ``plant_matrix`` (4, 4) or (n, 4, 4) (default the allocation's
    own), ``parasitic_drag`` (3,) or (n, 3), ``rotor_drag`` a float or (n,) and
    ``winds`` one :class:`~..sim.plant.Wind` (or None) per vehicle: the plant of each
    (``sim/plant.py``); ``force_disturbance`` (world, N) and ``torque_disturbance``
    (body, N m) as (3,) for all or (n, 3) per vehicle; ``seeds`` one integer per
    vehicle (the scalar model's ``seed``). All start at rest, level, at the origin
    with zero rotor thrust (as the scalar model): set the initial states with
    :meth:`reset`.
    """

    def __init__(
        self,
        mass,
        inertia,
        n: int,
        gravity=9.81,
        allocation: Allocation | None = None,
        rotor_time_constant=0.0,
        force_disturbance=(0, 0, 0),
        torque_disturbance=(0, 0, 0),
        physics_rate=1000.0,
        noise_std=(0.0, 0.0, 0.0, 0.0),
        seeds=None,
        integrator: str = "rk4",
        coarse_substeps: int = 4,
        noise_block: int = 64,
        scalar_rk4: bool = False,
        motor_model: str = "thrust",
        plant_matrix=None,
        parasitic_drag=(0.0, 0.0, 0.0),
        rotor_drag=0.0,
        winds=None,
    ):
        if int(n) < 1:
            raise ValueError(f"n must be >= 1, got {n!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if int(coarse_substeps) < 1 or int(noise_block) < 1:
            raise ValueError("coarse_substeps and noise_block must be >= 1")
        if motor_model not in MOTOR_MODELS:
            raise ValueError(f"motor_model must be one of {MOTOR_MODELS}, got {motor_model!r}")
        self.n = int(n)
        self.m = _per_vehicle(mass, self.n, "mass")
        self.J = np.asarray(inertia, float) if np.ndim(inertia) == 1 else _rows(inertia, self.n, 3, "inertia")
        self.g = float(gravity)
        self.alloc = allocation
        self.tau_r = _per_vehicle(rotor_time_constant, self.n, "rotor_time_constant")
        lagged = np.asarray(self.tau_r) > 0
        if lagged.any() and not lagged.all():
            raise ValueError("rotor_time_constant: > 0 for every vehicle or 0 for every vehicle")
        self.lagged = bool(lagged.all())
        self.motor_model = motor_model  # shared; what lags by tau_r: "thrust" or "rotor_speed"
        self.h_max = 1.0 / float(physics_rate)
        self.integrator = integrator
        self.coarse_substeps = int(coarse_substeps)
        self.scalar_rk4 = bool(scalar_rk4)
        self._work: _Rk4Many | None = None
        # position, attitude, velocity, rate; fixed for the run (the draws are buffered)
        self.noise_std = tuple(float(s) for s in noise_std)
        self.dp = force_disturbance
        self.dth = torque_disturbance
        seeds = list(range(self.n)) if seeds is None else [int(s) for s in seeds]
        if len(seeds) != self.n:
            raise ValueError(f"seeds: {self.n} expected, got {len(seeds)}")
        self.seeds = seeds
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.noise_block = int(noise_block)
        self._z: np.ndarray | None = None  # (n, block, draws per measurement)
        self._zi = 0
        A = plant_matrix if plant_matrix is not None else (None if allocation is None else allocation.matrix)
        if A is None:
            self._A = None
        elif np.shape(A) == (4, 4):
            self._A = np.asarray(A, float).ravel().tolist()
        elif np.shape(A) == (self.n, 4, 4):  # one row of n per entry of A
            self._A = [c.copy() for c in np.asarray(A, float).reshape(self.n, 16).T]
        else:
            raise ValueError(f"plant_matrix: shape (4, 4) or ({self.n}, 4, 4) expected, got {np.shape(A)}")
        self.parasitic_drag = _rows(parasitic_drag, self.n, 3, "parasitic_drag")
        self.rotor_drag = np.broadcast_to(np.asarray(rotor_drag, float), (self.n,)).copy()
        self.aero = has_drag(self.parasitic_drag, self.rotor_drag)
        if winds is not None and len(winds) != self.n:
            raise ValueError(f"winds: {self.n} expected, got {len(winds)}")
        self.winds = list(winds) if winds is not None else [None] * self.n
        self._wind = np.zeros((3, self.n))  # the wind over the current step, world, rows
        z3, z4 = np.zeros((self.n, 3)), np.zeros((self.n, 4))
        q = np.zeros((self.n, 4))
        q[:, 0] = 1.0
        self._set(z3, z3, q, z3, z4)
        self.t = 0.0

    @classmethod
    def from_config(cls, cfg, n: int, seeds=None, physics_rate=None, plants=None, **kw) -> BatchQuadrotor:
        """``n`` copies of ``Quadrotor.from_config(cfg)`` (initial state, disturbances,
        lag and noise of ``cfg.simulation``, ``vehicle.motor_model``, the plant of
        ``cfg``); ``plants`` one :class:`~..sim.plant.Plant` per vehicle instead (vehicle
        i then flies as ``Quadrotor.from_config`` of a config with that plant);
        ``seeds`` default to ``simulation.seed + i`` for vehicle i (so vehicle 0 is the
        scalar run); ``physics_rate`` (Hz) defaults to ``simulation.physics_rate``.
        ``kw``: ``integrator``, ``coarse_substeps``, ``noise_block``, ``scalar_rk4``."""
        v, s = cfg.vehicle, cfg.simulation
        alloc = Allocation.of(v)
        if plants is None:
            plants = [Plant.of(cfg)] * int(n)
        if len(plants) != int(n):
            raise ValueError(f"plants: {int(n)} expected, got {len(plants)}")
        one = all(p is plants[0] for p in plants)

        def per(get):
            return get(plants[0]) if one else np.array([get(p) for p in plants], float)

        noise = (
            (s.position_noise, s.attitude_noise, s.velocity_noise, s.angular_velocity_noise)
            if s.noise
            else (0.0, 0.0, 0.0, 0.0)
        )
        if seeds is None:
            seeds = [int(s.seed) + i for i in range(int(n))]
        quad = cls(
            per(lambda p: p.mass),
            per(lambda p: p.inertia),
            n,
            v.gravity,
            alloc,
            per(lambda p: p.rotor_time_constant),
            s.force_disturbance,
            s.torque_disturbance,
            s.physics_rate if physics_rate is None else physics_rate,
            noise,
            seeds,
            motor_model=v.motor_model,
            plant_matrix=per(lambda p: p.matrix),
            parasitic_drag=per(lambda p: p.parasitic_drag),
            rotor_drag=per(lambda p: p.rotor_drag),
            winds=[p.air() for p in plants],
            **kw,
        )
        quad.reset(
            s.initial_position,
            s.initial_velocity,
            euler_zyx_to_rot(*np.radians(s.initial_rpy_deg)),
            s.initial_angular_velocity,
        )
        return quad

    # -- state ------------------------------------------------------------
    def _set(self, p, v, q, w, rotors) -> None:
        # component-major (17, n): each state component a contiguous row of n
        self._x = np.concatenate([p.T, v.T, q.T, w.T, rotors.T]).copy()

    @property
    def state(self) -> BatchState:
        """A copy of the state (see :class:`BatchState`)."""
        x = self._x
        return BatchState(x[0:3].T.copy(), x[3:6].T.copy(), x[6:10].T.copy(), x[10:13].T.copy(),
                          x[13:17].T.copy())  # fmt: skip

    def reset(self, p, v, R=None, w=None, rotors=None, q=None) -> None:
        """Initial states as ``Quadrotor.reset`` sets them, each argument (k,) for all
        vehicles or (n, k) per vehicle: position and velocity (world), attitude as
        ``R`` (3, 3) or (n, 3, 3) body→world (converted as the scalar model does) or
        as ``q`` (scalar first, taken as given), body rate ``w`` (default zero) and
        rotor thrusts (default hover, m g / 4 each). Resets ``t`` to 0."""
        n = self.n
        if (R is None) == (q is None):
            raise ValueError("give exactly one of R and q")
        if q is not None:
            qq = _rows(q, n, 4, "q")
        else:
            Ra = np.asarray(R, float)
            if Ra.shape == (3, 3):
                qq = np.tile(rot_to_quat(Ra), (n, 1))
            elif Ra.shape == (n, 3, 3):
                qq = np.array([rot_to_quat(Ri) for Ri in Ra])
            else:
                raise ValueError(f"R: shape (3, 3) or ({n}, 3, 3) expected, got {Ra.shape}")
        hover = np.asarray(self.m * self.g / 4.0)  # per vehicle, or one for all
        self._set(
            _rows(p, n, 3, "p"),
            _rows(v, n, 3, "v"),
            qq,
            _rows(np.zeros(3) if w is None else w, n, 3, "w"),
            (np.repeat(np.broadcast_to(hover, (n,))[:, None], 4, axis=1) if rotors is None
             else _rows(rotors, n, 4, "rotors")),
        )  # fmt: skip
        self.t = 0.0

    @property
    def dp(self) -> np.ndarray:
        """Constant force disturbance (n, 3), world, N."""
        return self._dp

    @dp.setter
    def dp(self, value) -> None:
        self._dp = _rows(value, self.n, 3, "force_disturbance")

    @property
    def dth(self) -> np.ndarray:
        """Constant torque disturbance (n, 3), body, N m."""
        return self._dth

    @dth.setter
    def dth(self, value) -> None:
        self._dth = _rows(value, self.n, 3, "torque_disturbance")

    def _consts(self) -> tuple:
        """The scalar model's ``_k`` with the disturbance terms as rows of n."""
        m, g = self.m, self.g
        dp, dth = self._dp, self._dth
        J = np.asarray(self.J, float)
        J0, J1, J2 = J.tolist() if J.ndim == 1 else (J[:, 0].copy(), J[:, 1].copy(), J[:, 2].copy())
        if self.motor_model not in MOTOR_MODELS:
            raise ValueError(f"motor_model must be one of {MOTOR_MODELS}, got {self.motor_model!r}")
        al = _alloc_sq if self.motor_model == "rotor_speed" and self.lagged else _alloc
        aero = None
        if self.aero:
            c, w = self.parasitic_drag, self._wind
            aero = (
                c[:, 0].copy(),
                c[:, 1].copy(),
                c[:, 2].copy(),
                self.rotor_drag,
                w[0],
                w[1],
                w[2],
                np.sqrt,
            )
        return (m, J0, J1, J2, dth[:, 0].copy(), dth[:, 1].copy(), dth[:, 2].copy(),
                dp[:, 0] / m, dp[:, 1] / m, -g + dp[:, 2] / m, self.tau_r if self.lagged else None,
                self._A, al, aero)  # fmt: skip

    # -- dynamics -----------------------------------------------------------
    def step(self, dt: float, rotor_cmd=None, wrench=None) -> None:
        """Advance every vehicle by ``dt`` s holding its rotor command ``rotor_cmd``
        (n, 4) or (4,), N, clipped to the rotor limits, or, with ``wrench=(T, τ)``
        (T (n,) or scalar, τ (n, 3) or (3,)), an ideal thrust and body torque."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        n = self.n
        x = self._x
        if self.aero:  # each vehicle's wind over this step, as Quadrotor.step takes it
            for i, air in enumerate(self.winds):
                if air is not None:
                    self._wind[:, i] = air.advance(dt)
        k = self._consts()
        cmd: list | None = None
        wr: tuple | None = None
        if wrench is None:
            if self.alloc is None:
                raise ValueError("rotor_cmd needs an allocation; give wrench=(T, τ)")
            sat = self.alloc.saturate(_rows(rotor_cmd, n, 4, "rotor_cmd"))
            if not self.lagged:
                x[13:17] = sat.T
            cmd = [sat[:, i].copy() for i in range(4)]
        else:
            T = np.broadcast_to(np.asarray(wrench[0], float), (n,)).copy()
            tau = _rows(wrench[1], n, 3, "torque")
            wr = (T, tau[:, 0].copy(), tau[:, 1].copy(), tau[:, 2].copy())
        speed = k[12] is _alloc_sq and cmd is not None
        if speed:  # rotor_speed with the lag: carry s = sqrt(T), as Quadrotor.step
            assert cmd is not None
            cmd = [np.sqrt(c) for c in cmd]
            np.sqrt(np.maximum(x[13:17], 0.0), out=x[13:17])
        if self.integrator == "rk4":
            m = max(1, int(math.ceil(dt / self.h_max - 1e-9)))
            h = dt / m
            if self.scalar_rk4 or self.aero:
                xs = list(self._x)
                for _ in range(m):
                    xs = rk4_step(xs, h, cmd, wr, k, sqrt=np.sqrt)
                self._x = np.array(xs)
            else:
                work = self._rk4_work()
                work.prepare(k, cmd, wr, self._x)
                for _ in range(m):
                    work.step(self._x, h)
        else:
            if self.aero or np.ndim(self.tau_r) > 0:
                raise ValueError(
                    "the exp-rk4 integrator takes one plant without drag for the batch: use integrator='rk4'"
                )
            self._x = np.array(_exp_rk4(list(self._x), dt, self.coarse_substeps, cmd, wr, k))
        if speed:
            r = self._x[13:17]
            np.multiply(r, r, out=r)
        self.t += dt

    def _rk4_work(self) -> _Rk4Many:
        if self._work is None or self._work.n != self.n:
            self._work = _Rk4Many(self.n)
        return self._work

    # -- sensing --------------------------------------------------------------
    def _draws(self) -> np.ndarray:
        """This measurement's standard normal draws, (n, 3 per non-zero deviation)."""
        d = 3 * sum(1 for s in self.noise_std if s > 0)
        if d == 0:
            return np.zeros((self.n, 0))
        if self._z is not None and self._z.shape[2] != d:
            raise ValueError(
                "noise_std changed which deviations are non-zero: the buffered draws no longer fit"
            )
        if self._z is None or self._zi == self.noise_block:
            b = self.noise_block
            self._z = np.stack([r.standard_normal(b * d).reshape(b, d) for r in self.rngs])
            self._zi = 0
        z = self._z[:, self._zi, :]
        self._zi += 1
        return z

    def measure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p (n, 3), v (n, 3), R (n, 3, 3), ω (n, 3)) with the configured noise, vehicle
        i as ``Quadrotor.measure`` with seed ``seeds[i]`` draws and rounds it."""
        sp, sa, sv, sw = self.noise_std
        x = self._x
        p, v, q, w = x[0:3].T, x[3:6].T, x[6:10].T, x[10:13].T  # copied by the noise, or below
        z = self._draws()
        j = 0
        # the scalar model's draw order: position, velocity, attitude, body rate
        if sp > 0:
            p = p + (0.0 + sp * z[:, j : j + 3])
            j += 3
        if sv > 0:
            v = v + (0.0 + sv * z[:, j : j + 3])
            j += 3
        if sa > 0:
            q = _noisy_quat(q, 0.0 + sa * z[:, j : j + 3])
            j += 3
        if sw > 0:
            w = w + (0.0 + sw * z[:, j : j + 3])
        q = q / np.sqrt(_vdot(q, q))[:, None]
        return (
            (p if sp > 0 else p.copy()),
            (v if sv > 0 else v.copy()),
            quat_to_rot_many(q),
            (w if sw > 0 else w.copy()),
        )


def _per_vehicle(x, n: int, name: str):
    """A float for all vehicles, or an (n,) array, one per vehicle."""
    a = np.asarray(x, float)
    if a.ndim == 0:
        return float(a)
    if a.shape != (n,):
        raise ValueError(f"{name}: a number or shape ({n},) expected, got {a.shape}")
    return a.copy()


class _Rk4Many:
    """``sim/dynamics.rk4_step`` on the component-major (17, n) state, in place.

    The same operations on the same operands in the same order as the scalar step (each
    vehicle's numbers are the scalar ones, bit for bit: test/test_batch_dynamics.py), only
    grouped: a ufunc call works on a block of rows where the scalar step repeats one
    expression per component (``x + h/2 k``, ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``, the
    allocation (9) as four column products), into buffers allocated once. ``k`` rows as the
    state: ṗ = v, v̇, q̇, ω̇, Ṫi (rotor_speed: ṡi, with the allocation of the squares ``si²``,
    as ``_alloc_sq``)."""

    # rows of the state: p 0:3, v 3:6, q 6:10, ω 10:13, rotors 13:17

    def __init__(self, n: int):
        self.n = n
        self.k = [np.empty((17, n)) for _ in range(2)]  # the sum, a stage
        self.y = np.empty((17, n))  # the stage state
        self.wrench = np.empty((4, n))  # (T, τ) (9)
        self.t2 = np.empty((2, n))
        self.u2 = np.empty((2, n))
        self.t3 = np.empty((3, n))
        self.t4 = np.empty((4, n))
        self.sq = np.empty((4, n))  # si² (rotor_speed)
        self.s = np.empty(n)

    def prepare(self, k: tuple, cmd, wrench, x: np.ndarray) -> None:
        """The constants of the step: ``k`` as ``BatchQuadrotor._consts``; ``cmd`` the held
        rotor commands (4 rows) or ``wrench`` ``(T, τ1, τ2, τ3)``."""
        m, J0, J1, J2, e0, e1, e2, g0, g1, g2, tau_r, A, al, _ = k
        self.m, self.tau_r = m, tau_r
        self.J3 = np.array([J0, J1, J2], float).reshape(3, -1)  # (3, 1), or (3, n) per vehicle
        self.g = np.array([g0, g1, g2])  # -g e3 + dp/m
        self.dth = np.array([e0, e1, e2])
        self.lag = wrench is None and tau_r is not None
        self.speed = self.lag and al is _alloc_sq  # the rotor rows hold si = sqrt(Ti)
        self.rows = 17 if self.lag else 13  # the rotor rows only move with the lag
        if wrench is not None:
            self.wrench[:] = wrench
        else:
            self.cols = [np.array(A[j::4], float).reshape(4, -1) for j in range(4)]  # A's columns
            self.cmd = np.array(cmd)
            if not self.lag:
                self._alloc(x[13:17])

    def _alloc(self, r: np.ndarray) -> None:
        """(T, τ) = A r (9), each row summed left to right as ``sim/dynamics._alloc``."""
        w, t4, c = self.wrench, self.t4, self.cols
        np.multiply(c[0], r[0], out=w)
        for j in (1, 2, 3):
            np.multiply(c[j], r[j], out=t4)
            w += t4

    def _deriv(self, y: np.ndarray, k: np.ndarray) -> None:
        """``k = f(y)``: model (7), ``sim/dynamics._body_deriv`` on rows (a block where
        the rows share an expression; one row where a block would cost a copy)."""
        mul, add, sub = np.multiply, np.add, np.subtract
        t2, u2, t3, s = self.t2, self.u2, self.t3, self.s
        if self.lag:
            if self.speed:  # (T, τ) = A s² (9), each si² as _alloc_sq rounds it
                self._alloc(mul(y[13:17], y[13:17], out=self.sq))
            else:
                self._alloc(y[13:17])
            sub(self.cmd, y[13:17], out=k[13:17])  # Ṫi = (Ti,cmd - Ti)/τr (ṡi: the same)
            k[13:17] /= self.tau_r
        k[0:3] = y[3:6]  # ṗ = v
        q0, q1, q2, q3, wx, wy, wz = y[6], y[7], y[8], y[9], y[10], y[11], y[12]
        tm = np.divide(self.wrench[0], self.m, out=s)  # T/m
        # v̇ = R e3 T/m - g e3 + dp/m
        mul(y[7:9], q3, out=t2)  # q1 q3, q2 q3
        mul(y[8:6:-1], q0, out=u2)  # q0 q2, q0 q1
        add(t2[0], u2[0], out=t2[0])
        sub(t2[1], u2[1], out=t2[1])
        t2 *= 2
        mul(t2, tm, out=k[3:5])
        mul(y[7:9], y[7:9], out=u2)  # q1², q2²
        a2 = add(u2[0], u2[1], out=k[5])
        a2 *= 2
        sub(1, a2, out=a2)
        a2 *= tm
        k[3:6] += self.g
        # q̇ = ½ q ⊗ (0, ω)
        mul(y[7:10], y[10:13], out=t3)  # q1 ωx, q2 ωy, q3 ωz
        np.negative(t3[0], out=k[6])
        k[6] -= t3[1]
        k[6] -= t3[2]
        mul(y[10:13], q0, out=k[7:10])  # q0 ω
        for i, (qa, wa, qb, wb) in enumerate(((q2, wz, q3, wy), (q3, wx, q1, wz), (q1, wy, q2, wx)), 7):
            k[i] += mul(qa, wa, out=s)
            k[i] -= mul(qb, wb, out=s)
        k[6:10] *= 0.5
        # ω̇ = (Jω × ω + τ + dϑ) / J
        jw = mul(self.J3, y[10:13], out=t3)  # Jx, Jy, Jz
        jx, jy, jz = jw
        for i, (ja, wa, jb, wb) in enumerate(((jy, wz, jz, wy), (jz, wx, jx, wz), (jx, wy, jy, wx)), 10):
            mul(ja, wa, out=k[i])
            k[i] -= mul(jb, wb, out=s)
        k[10:13] += self.wrench[1:4]
        k[10:13] += self.dth
        k[10:13] /= self.J3

    def step(self, x: np.ndarray, h: float) -> None:
        """One RK4 step of length ``h`` of ``x`` (17, n), q renormalised (``rk4_step``).

        ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` is summed left to right as the stages come
        (``acc = k1``, ``acc += 2 k2``, ...), so that two stage buffers serve the four."""
        acc, k = self.k[0], self.k[1]
        y, rows = self.y, self.rows
        self._deriv(x, acc)  # k1
        np.multiply(acc[3:rows], h / 2, out=y[3:rows])  # y = x + h/2 k1
        y[3:rows] += x[3:rows]
        for c in (h / 2, h, None):
            self._deriv(y, k)  # k2, k3, k4
            if c is not None:
                np.multiply(k[3:rows], c, out=y[3:rows])  # y = x + c k
                y[3:rows] += x[3:rows]
                k[:rows] *= 2
            acc[:rows] += k[:rows]
        acc[:rows] *= h / 6
        x[:rows] += acc[:rows]
        q, sq, s = x[6:10], self.t4, self.s
        np.multiply(q, q, out=sq)
        np.add(sq[0], sq[1], out=s)
        s += sq[2]
        s += sq[3]
        np.sqrt(s, out=s)
        q /= s


def _exp_rk4(x: list, dt: float, substeps: int, cmd, wrench, k: tuple) -> list:
    """``substeps`` RK4 steps of the rigid body over ``dt`` with the rotor thrusts on
    their exact first-order path to the held command (the ``"exp-rk4"`` integrator)."""
    p = x[0:3]
    v = x[3:6]
    q = x[6:10]
    w = x[10:13]
    r = x[13:17]  # the rotor state: thrusts, or si = sqrt(Ti) with k[12] = _alloc_sq
    tau_r, A = k[10], k[11]
    alloc: Any = k[12]  # called on unpacked lists below (mypy counts list items as arguments)
    f: Any = _body_deriv
    lag = wrench is None and tau_r is not None
    if wrench is None and not lag:
        wrench = alloc(*r, A)
    h = dt / substeps

    def wrench_at(t):
        if not lag:
            return wrench
        e = math.exp(-t / tau_r)
        return alloc(*(c + (ri - c) * e for c, ri in zip(cmd, r)), A)

    t = 0.0
    for _ in range(substeps):
        w1, w2, w4 = wrench_at(t), wrench_at(t + h / 2), wrench_at(t + h)
        k1 = f(*v, *q, *w, *w1, 0.0, k)  # no drag here: S unread
        y = [a + (h / 2) * b for a, b in zip(v + q + w, k1)]
        k2 = f(*y, *w2, 0.0, k)
        y = [a + (h / 2) * b for a, b in zip(v + q + w, k2)]
        k3 = f(*y, *w2, 0.0, k)
        y = [a + h * b for a, b in zip(v + q + w, k3)]
        k4 = f(*y, *w4, 0.0, k)
        v1 = [vi + (h / 2) * ai for vi, ai in zip(v, k1[0:3])]
        v2 = [vi + (h / 2) * ai for vi, ai in zip(v, k2[0:3])]
        v3 = [vi + h * ai for vi, ai in zip(v, k3[0:3])]
        p = [pi + (h / 6) * (a + 2 * b + 2 * c + d) for pi, a, b, c, d in zip(p, v, v1, v2, v3)]
        new = [
            a + (h / 6) * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(v + q + w, k1, k2, k3, k4)
        ]
        v, q, w = new[0:3], new[3:7], new[7:10]
        nq = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        q = [qi / nq for qi in q]
        t += h
    if lag:
        e = math.exp(-dt / tau_r)
        r = [c + (ri - c) * e for c, ri in zip(cmd, r)]
    return p + v + q + w + list(r)
