"""Reference trajectories with exact derivatives up to snap, and ωr, ω̇r.

Positions in the world frame (ENU); the attitude reference is a pure yaw
``Rr = Rz(ψd(t))`` (Assumption 2: ``e3ᵀRr e3 = 1 ≥ 0``), so ``ωr`` and
``ω̇r`` are ``(0, 0, ψ̇d)`` and ``(0, 0, ψ̈d)`` in the body frame of ``Rr``.

Each trajectory reports its envelope (Assumption 2) in closed form:
``‖(p̈d1, p̈d2)‖ ≤ Ka12``, ``|p̈d3| ≤ Ka3``, ``‖pd⁽³⁾‖ ≤ Kj``,
``‖pd⁽⁴⁾‖ ≤ Ks``, ``‖ωr‖ ≤ Kω``, ``‖ω̇r‖ ≤ Kω̇``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..law.rotation import rot_z


@dataclass(frozen=True)
class Reference:
    """One sample r(t) of the reference (world frame; ωr, ω̇r in Rr's body frame)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray

    @property
    def yaw(self) -> float:
        return math.atan2(self.rotation[1, 0], self.rotation[0, 0])


@dataclass(frozen=True)
class Envelope:
    """Bounds of Assumption 2 on a reference (SI units)."""

    K_a12: float
    K_a3: float
    K_j: float
    K_s: float
    K_omega: float
    K_omega_dot: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def covers(self, other: Envelope) -> list[str]:
        """Names of the bounds of ``other`` that exceed this envelope."""
        return [k for k, v in other.__dict__.items() if v > getattr(self, k) * (1 + 1e-9) + 1e-12]


class Yaw:
    """ψd(t): 'constant', 'rate' (ψ0 + rate·t) or 'tanh_turn' (the paper's
    ``ψ0 - π(1 + tanh(k (t - t0)))``, one full turn around t0)."""

    def __init__(
        self,
        profile: str,
        yaw0: float = 0.0,
        rate: float = 0.0,
        t0: float = 30.0,
        gain: float = 1.1 * math.pi,
    ):
        self.profile, self.yaw0, self.rate, self.t0, self.gain = profile, yaw0, rate, t0, gain

    def sample(self, t: float):
        if self.profile == "constant":
            return self.yaw0, 0.0, 0.0
        if self.profile == "rate":
            return self.yaw0 + self.rate * t, self.rate, 0.0
        k = self.gain
        th = math.tanh(k * (t - self.t0))
        s2 = 1.0 - th * th
        return (self.yaw0 - math.pi * (1.0 + th), -math.pi * k * s2, 2.0 * math.pi * k * k * s2 * th)

    def bounds(self):
        if self.profile == "constant":
            return 0.0, 0.0
        if self.profile == "rate":
            return abs(self.rate), 0.0
        k = self.gain
        # max |d/dx sech² x| = 4/(3√3)
        return math.pi * k, math.pi * k * k * 4.0 / (3.0 * math.sqrt(3.0))


class Trajectory:
    """Base: position derivatives from :meth:`_position` plus a yaw profile."""

    def __init__(self, yaw: Yaw):
        self.yaw = yaw

    def _position(self, t: float):  # -> 5 arrays: p, v, a, j, s
        raise NotImplementedError

    def _position_bounds(self):  # -> Ka12, Ka3, Kj, Ks
        raise NotImplementedError

    def top_speed(self) -> float:
        """A bound on ‖ṗd‖ over all time, m/s (the airspeed the drag sees in still air)."""
        raise NotImplementedError

    def sample(self, t: float) -> Reference:
        p, v, a, j, s = self._position(float(t))
        psi, dpsi, ddpsi = self.yaw.sample(float(t))
        return Reference(p, v, a, j, s, rot_z(psi), np.array([0.0, 0.0, dpsi]), np.array([0.0, 0.0, ddpsi]))

    def envelope(self) -> Envelope:
        Ka12, Ka3, Kj, Ks = self._position_bounds()
        Kw, Kwd = self.yaw.bounds()
        return Envelope(Ka12, Ka3, Kj, Ks, Kw, Kwd)


class PaperTrajectory(Trajectory):
    """Section 6/7: ``pd(t) = (r cos ft, r sin ft, z̄ - r cos ft)``."""

    def __init__(self, frequency: float, z_bar: float, radius: float, yaw: Yaw):
        super().__init__(yaw)
        self.f, self.z_bar, self.r = frequency, z_bar, radius

    def _position(self, t):
        f, r = self.f, self.r
        c, s = math.cos(f * t), math.sin(f * t)
        base = np.array([c, s, -c])  # the cosine-like pattern
        dbase = np.array([-s, c, s])  # its derivative / f
        p = r * base + np.array([0.0, 0.0, self.z_bar])
        return (p, r * f * dbase, -r * f**2 * base, -r * f**3 * dbase, r * f**4 * base)

    def _position_bounds(self):
        f, r = self.f, self.r
        return r * f**2, r * f**2, math.sqrt(2.0) * r * f**3, math.sqrt(2.0) * r * f**4

    def top_speed(self) -> float:
        return math.sqrt(2.0) * abs(self.r * self.f)  # ‖r f (−s, c, s)‖ ≤ √2 |r f|


class HoverTrajectory(Trajectory):
    def __init__(self, position, yaw: Yaw):
        super().__init__(yaw)
        self.p = np.asarray(position, float)

    def _position(self, t):
        z = np.zeros(3)
        return self.p.copy(), z, z.copy(), z.copy(), z.copy()

    def _position_bounds(self):
        return 0.0, 0.0, 0.0, 0.0

    def top_speed(self) -> float:
        return 0.0


class LissajousTrajectory(Trajectory):
    """``pd = c + A ⊙ sin(ω t + φ)`` per axis (a circle: equal ω, phases 90° apart)."""

    def __init__(self, center, amplitude, angular_frequency, phase, yaw: Yaw):
        super().__init__(yaw)
        self.c = np.asarray(center, float)
        self.A = np.asarray(amplitude, float)
        self.w = np.asarray(angular_frequency, float)
        self.ph = np.asarray(phase, float)

    def _position(self, t):
        x = self.w * t + self.ph
        s, c = np.sin(x), np.cos(x)
        A, w = self.A, self.w
        return (self.c + A * s, A * w * c, -A * w**2 * s, -A * w**3 * c, A * w**4 * s)

    def _position_bounds(self):
        A, w = np.abs(self.A), np.abs(self.w)
        return (
            math.hypot(A[0] * w[0] ** 2, A[1] * w[1] ** 2),
            A[2] * w[2] ** 2,
            float(np.linalg.norm(A * w**3)),
            float(np.linalg.norm(A * w**4)),
        )

    def top_speed(self) -> float:
        return float(np.linalg.norm(np.abs(self.A) * np.abs(self.w)))


def make_trajectory(cfg) -> Trajectory:
    """The trajectory described by ``cfg.trajectory``."""
    tp = cfg.trajectory
    yaw = Yaw(tp.yaw_profile, tp.yaw0, tp.yaw_rate, tp.yaw_turn_time, tp.yaw_turn_gain)
    if tp.type == "paper":
        return PaperTrajectory(tp.frequency, tp.z_bar, tp.radius, yaw)
    if tp.type == "hover":
        return HoverTrajectory(tp.position, yaw)
    if tp.type == "lissajous":
        return LissajousTrajectory(tp.center, tp.amplitude, tp.angular_frequency, tp.phase, yaw)
    raise ValueError(f"unknown trajectory type {tp.type!r}")


def certified_envelope(cfg) -> Envelope:
    """The envelope the controller is certified for: the config's ``envelope``
    values where given, else the configured trajectory's own bounds."""
    own = make_trajectory(cfg).envelope()
    vals = {
        k: (getattr(cfg.envelope, k) if getattr(cfg.envelope, k) is not None else v)
        for k, v in own.as_dict().items()
    }
    return Envelope(**vals)
