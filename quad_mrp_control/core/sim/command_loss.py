"""What the simulated vehicle does when its commands stop: the offboard-loss failsafe.

A flight controller that takes setpoints from a companion computer (PX4's offboard
mode) treats a setpoint stream that stops as lost: after a timeout it holds the
last setpoint a while, then engages its own failsafe. The simulator stands in for
that firmware, so a stalled controller (SIGSTOP, a hung executor, a dead process)
is a fault with a name instead of a vehicle flying the last command for ever.

:class:`CommandWatch` decides, on plain values: the age of the newest command, when
a stall begins and ends, which action acts on the vehicle (``none``, ``hold``,
``hover``, ``cut``), the counters and the log. :class:`LevelHover` is the ``hover``
action's law: what an onboard firmware with its IMU does, levelling the attitude
from the true state while the rotors hold m·g of thrust, within the rotor limits.

Ages. A command is *taken* when it replaces the held one (a newer stamp: see
:mod:`.stepper`); the age is the time since the newest command was taken.

* realtime: on the simulation's clock, ``(k - k_taken) / odom_rate`` s at step k.
  The integration from step k to k+1 flies the held command while the age is at
  most ``command_timeout + command_loss_hold``, then the action. A stall is an
  age beyond ``command_timeout``: it begins at the simulation time of the last
  command taken, lasts until the next command is taken, and its length is the
  sim time without a command.
* lockstep: the simulation does not advance while it waits for a step's answer,
  so the sim clock's age grows only over steps the ``lockstep_timeout`` watchdog
  steps on (with the held command, then the action, by the same sim-clock rule).
  A stall is a wall-clock wait without a command beyond ``command_timeout`` and
  beyond ``lockstep_timeout`` (wall s; the run was told to wait that long for each
  answer, and a wait within it changes nothing that is flown: a loaded machine
  pauses a node a few tenths of a second), or a sim-clock age beyond
  ``command_timeout``; its length is counted in wall seconds. While the simulation
  waits the vehicle is unharmed: the action is ``hold`` (the last command is held
  should the watchdog step on).

A new command ends the stall and the action; each stall is counted once, when it
begins. Stopping the run ends a stall too, with the length it had.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

import numpy as np

from ..config import ConfigError, OneOf, Real, key, keys_of
from ..law.allocation import Allocation

LOSS_ACTIONS = ("hover", "cut")
ACTIONS = ("none", "hold") + LOSS_ACTIONS  # what acts on the vehicle, in order of escalation
LOG_LENGTH = 20  # stalls kept in the log
_EPS = 1e-9  # s: an age equal to a timeout (steps of 1/odom_rate) is not beyond it


# fmt: off
@dataclass(frozen=True)
class CommandLossParams:
    """sim_node's command-loss parameters (undotted ROS parameter names), each with its
    default, unit, range and doc. The default timeout is the controller's own
    ``odom_timeout`` (0.2 s): the held command is rotor thrusts, flown open loop, so
    every step of the hold tilts the vehicle further; a normal run, loaded or not,
    answers every step or misses a few, not 20 steps in a row (0.2 s at 100 Hz)."""

    command_timeout: float = key(0.2, "s", Real(0.0, 60.0), "",
        "a command older than this (realtime: sim s since the newest command; lockstep: also "
        "the wall s waited for one, beyond lockstep_timeout too) is lost: a stall, ERROR on "
        "/diagnostics; 0: never (the last command is held for ever)")
    command_loss_hold: float = key(0.0, "s", Real(0.0, 60.0), "",
        "sim s the last command is still held after command_timeout, before command_loss_action")
    command_loss_action: str = key("hover", "", OneOf(LOSS_ACTIONS), "",
        "the vehicle's own failsafe after command_timeout + command_loss_hold: hover (level the "
        "attitude from the true state, m g of thrust, within the rotor limits) or cut (zero thrust)")
    # fmt: on

    def __post_init__(self):
        for k in LOSS_KEYS:
            v = getattr(self, k.name)
            try:
                k.check(k.coerce(v))
            except ConfigError as e:
                raise ValueError(str(e)) from None


LOSS_KEYS = keys_of(CommandLossParams)
LOSS_FIELDS = tuple(f.name for f in fields(CommandLossParams))


@dataclass
class Stall:
    """One stall: ``t`` (sim s) the time of the last command before it, ``length`` (s: sim
    s in realtime, wall s in lockstep) without a command, ``action`` the furthest reached
    (hold, hover or cut)."""

    t: float
    length: float
    action: str

    def text(self) -> str:
        return f"t={self.t:.2f} s: {self.length:.2f} s, {self.action}"


@dataclass(frozen=True, slots=True)
class StallBegan:
    """A notice: a stall began; ``age`` s without a command (> the timeout)."""

    stall: Stall
    age: float


@dataclass(frozen=True, slots=True)
class ActionEngaged:
    """A notice: the stall's action escalated to ``action`` (hover or cut)."""

    stall: Stall
    action: str


@dataclass(frozen=True, slots=True)
class StallEnded:
    """A notice: a stall ended, by a new command (``by_command``) or the run's end."""

    stall: Stall
    by_command: bool


class CommandWatch:
    """The command-loss decisions of one simulated vehicle; see the module docstring.

    ``dt``: the simulation step, s; ``lockstep``: the stepper's mode; ``wait``: the
    stepper's ``lockstep_timeout`` (wall s, 0 or inf: none), the wait a lockstep run is
    told to allow each answer, never a stall. Call :meth:`start`
    when the run starts, :meth:`taken` when a command replaces the held one,
    :meth:`check` at each integration (its answer is what acts over the step) and, in
    lockstep, at each watchdog tick; :meth:`end` when the run stops. Read-only:
    ``action`` (engaged now: none, hold, hover or cut), ``current`` (the stall going on,
    or None), ``stalls`` (counted), ``log`` (the last :data:`LOG_LENGTH`, oldest first),
    :meth:`take_notices` (what began, escalated or ended since the last call).
    """

    def __init__(self, params: CommandLossParams, dt: float, lockstep: bool, wait: float = 0.0):
        self.params = params
        self.dt = float(dt)
        self.lockstep = lockstep
        self.timeout = params.command_timeout if params.command_timeout > 0 else math.inf
        # lockstep: a wall-clock wait within the run's own wait for an answer is no stall
        self.wall_timeout = max(self.timeout, wait) if math.isfinite(wait) and wait > 0 else self.timeout
        self.act_after = self.timeout + params.command_loss_hold  # sim s of age: the action
        self.k_taken: int | None = None  # step at which the newest command was taken
        self.wall_taken = 0.0
        self.action = "none"
        self.current: Stall | None = None
        self.stalls = 0
        self.max_s = 0.0
        self._done_s = 0.0  # total length of the stalls that ended
        self.log: deque[Stall] = deque(maxlen=LOG_LENGTH)
        self._notices: list = []

    # -- events ---------------------------------------------------------------------
    def start(self, k: int, wall: float) -> None:
        """The run started at step ``k`` (its first command, or none awaited): the age
        counts from here."""
        self.k_taken, self.wall_taken = k, wall

    def taken(self, k: int, wall: float) -> None:
        """A command replaced the held one during step ``k``, at ``wall``: it ends a stall."""
        if self.k_taken is None:
            return  # before the start: start() sets the origin
        if self.current is not None:
            self.current.length = self._length(k, wall)
            self._finish(by_command=True)
        self.k_taken, self.wall_taken = k, wall

    def check(self, k: int, wall: float) -> str:
        """What acts on the vehicle from step ``k`` on: ``none`` or ``hold`` (the held
        command), ``hover`` or ``cut``; begins, updates or escalates the stall."""
        if self.k_taken is None:
            return "none"
        age = self.age(k)
        if age > self.act_after + _EPS:
            action = self.params.command_loss_action
        elif age > self.timeout + _EPS:
            action = "hold"
        else:
            action = "none"
        wall_age = wall - self.wall_taken
        if self.lockstep and action == "none" and wall_age > self.wall_timeout:
            action = "hold"  # the simulation waits: the vehicle is unharmed
        if action == "none":
            return action
        length = self._length(k, wall)
        if self.current is None:
            self.current = Stall(self.k_taken * self.dt, length, "hold")
            self.stalls += 1
            self.log.append(self.current)
            self._notices.append(StallBegan(self.current, length))
        self.current.length = max(self.current.length, length)
        self.max_s = max(self.max_s, self.current.length)
        if ACTIONS.index(action) > ACTIONS.index(self.current.action):
            self.current.action = action
            self._notices.append(ActionEngaged(self.current, action))
        self.action = action
        return action

    def end(self) -> None:
        """The run stopped: a stall going on ends with the length it had."""
        if self.current is not None:
            self._finish(by_command=False)
        self.k_taken = None  # nothing is due any more

    # -- state ----------------------------------------------------------------------
    def age(self, k: int) -> float:
        """Sim s since the newest command was taken, at step ``k`` (0 before the start)."""
        return 0.0 if self.k_taken is None else (k - self.k_taken) * self.dt

    @property
    def total_s(self) -> float:
        """The stalls' total length so far (the one going on included), s."""
        return self._done_s + (self.current.length if self.current is not None else 0.0)

    def log_text(self) -> str:
        """The last :data:`LOG_LENGTH` stalls, ``t=12.30 s: 2.04 s, hover; ...``."""
        return "; ".join(s.text() for s in self.log)

    def take_notices(self) -> list:
        """The :class:`StallBegan`, :class:`ActionEngaged` and :class:`StallEnded` since
        the last call, in order."""
        out, self._notices = self._notices, []
        return out

    def _length(self, k: int, wall: float) -> float:
        return max(0.0, wall - self.wall_taken) if self.lockstep else self.age(k)

    def _finish(self, by_command: bool) -> None:
        stall = self.current
        assert stall is not None
        self.max_s = max(self.max_s, stall.length)
        self._done_s += stall.length
        self.current = None
        self.action = "none"
        self._notices.append(StallEnded(stall, by_command))


# -- the hover action's law -------------------------------------------------------------
OMEGA_MAX = 8.0  # rad/s: the levelling loop's natural frequency at most
ZETA = 0.8  # its damping
LAG_BANDWIDTH = 0.3  # ωn ≤ this / max(rotor lag, step): well inside the actuators' and the hold's
INTEGRAL_RATIO = 0.25  # the integral's pole at this × ωn (a constant torque disturbance)
INTEGRAL_MAX = 0.5  # rad s: anti-windup bound of the tilt integral


class LevelHover:
    """The ``hover`` loss action: what an onboard firmware with its IMU does without
    setpoints. From the true attitude ``R`` (body FLU → world ENU) and body rate ``ω``
    (rad/s) it commands the torque that rotates the body z axis onto the world's up (a
    PID on the tilt, with the pole placement ``(s + a)(s² + 2ζωn s + ωn²)`` per unit
    inertia, ``a = INTEGRAL_RATIO ωn``), damps the yaw rate (the heading is free) and
    holds a collective thrust of m·g. The rotor thrusts are ``A⁻¹[m g; τ]`` with the
    torque scaled down (its direction kept) until every rotor is within ``[0, Ti,max]``
    (the thrust first, then the levelling). ``ωn = min(OMEGA_MAX, LAG_BANDWIDTH /
    max(τr, dt))`` for the rotor time constant ``τr`` (s) and the step ``dt`` (s), so that
    a slow rotor (a Crazyflie's 72 ms) keeps it stable.
    """

    def __init__(
        self, mass: float, gravity: float, inertia, allocation: Allocation, rotor_time_constant: float, dt: float
    ):
        self.thrust = float(mass) * float(gravity)  # N
        self.J = np.asarray(inertia, float)
        self.alloc = allocation
        self.dt = float(dt)
        wn = min(OMEGA_MAX, LAG_BANDWIDTH / max(float(rotor_time_constant), self.dt))
        a = INTEGRAL_RATIO * wn
        self.kd = 2.0 * ZETA * wn + a  # 1/s
        self.kp = wn * wn + 2.0 * ZETA * wn * a  # 1/s²
        self.ki = a * wn * wn  # 1/s³
        self.integral = np.zeros(3)  # rad s, body frame (x, y)

    @classmethod
    def of(cls, quad, dt: float) -> LevelHover:
        """The law for a :class:`~.dynamics.Quadrotor` stepped every ``dt`` s."""
        return cls(quad.m, quad.g, quad.J, quad.alloc, quad.tau_r, dt)

    def reset(self) -> None:
        self.integral[:] = 0.0

    @staticmethod
    def tilt_error(R) -> tuple[float, np.ndarray]:
        """(θ, e): the tilt angle θ (rad) between the body z axis and the world's up, and
        ``e = θ â`` (body frame, z = 0), â the body axis that rotates body z onto up."""
        b = np.asarray(R, float)[2, :]  # the world's up in the body frame: Rᵀ e3
        axis = np.array([-b[1], b[0], 0.0])  # e3 × b
        s = float(np.hypot(axis[0], axis[1]))
        theta = math.atan2(s, float(b[2]))
        if s < 1e-12:
            if b[2] > 0:
                return 0.0, np.zeros(3)
            return math.pi, np.array([math.pi, 0.0, 0.0])  # upside down: roll about body x
        return theta, axis * (theta / s)

    def torque(self, R, w) -> np.ndarray:
        """The levelling torque (N m, body FLU) for one step of ``dt``, before the limits."""
        w = np.asarray(w, float)
        _, e = self.tilt_error(R)
        self.integral = np.clip(self.integral + e * self.dt, -INTEGRAL_MAX, INTEGRAL_MAX)
        alpha = self.kp * e + self.ki * self.integral - self.kd * w  # rad/s², yaw: rate damping only
        return self.J * alpha + np.cross(w, self.J * w)

    def rotors(self, R, w) -> np.ndarray:
        """Rotor thrusts (N, 4) within their limits: m g of thrust and the levelling torque,
        scaled down as needed (see the class docstring)."""
        tau = self.torque(R, w)
        t_max = np.asarray(self.alloc.rotor_thrust_max, float)
        base = self.alloc.rotors_from_wrench(min(self.thrust, float(t_max.sum())), np.zeros(3))
        d = self.alloc.rotors_from_wrench(0.0, tau)
        scale = 1.0
        for b0, di, hi in zip(base, d, t_max):
            if di > 1e-15:
                scale = min(scale, max(0.0, (hi - b0) / di))
            elif di < -1e-15:
                scale = min(scale, max(0.0, b0 / -di))
        return self.alloc.saturate(base + scale * d)
