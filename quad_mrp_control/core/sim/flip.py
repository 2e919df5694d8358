"""The 360° flip of the paper's simulation: a smooth Rd(t) with exact ωd, ω̇d.

During a flip the position loop is disconnected and ``Rd(t) = Rd0 Rx(φ(t))``
(or ``Ry`` for a pitch flip) goes straight to the attitude loop, with
``φ(s) = 2π(10s³ - 15s⁴ + 6s⁵)``, ``s = (t - t0)/D`` (minimum jerk, zero
rate and acceleration at both ends). Since the rotation is right-multiplied,
``ωd = φ̇ e_axis`` and ``ω̇d = φ̈ e_axis`` in the body frame, exactly.
Peak rate ``1.875·2π/D``, peak acceleration ``5.77·2π/D²``: choose D so that
they stay inside the certified Λω, Λω̇ (the certifier's bounds hold only
there). The thrust holds the height while the body is within 60° of
upright, ``T = m g / cos φ`` for ``cos φ ≥ ½`` (at most 2 m g, clipped to
the bound (40) by the controller), and is ``c_min m g`` otherwise, so the
inverted part of the flip is a short free fall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..law.rotation import rot_x, rot_y

AXES = {"roll": 0, "pitch": 1}


@dataclass(frozen=True)
class Flip:
    t0: float
    duration: float
    R_d0: np.ndarray
    axis: str = "roll"
    min_thrust_fraction: float = 0.2

    def active(self, t: float) -> bool:
        return self.t0 <= t < self.t0 + self.duration

    def angle(self, t: float):
        """(φ, φ̇, φ̈) at time t."""
        D = self.duration
        s = min(max((t - self.t0) / D, 0.0), 1.0)
        a = 2.0 * math.pi
        return (
            a * (10 * s**3 - 15 * s**4 + 6 * s**5),
            a / D * (30 * s**2 - 60 * s**3 + 30 * s**4),
            a / D**2 * (60 * s - 180 * s**2 + 120 * s**3),
        )

    def sample(self, t: float, mass: float, g: float):
        """(Rd, ωd, ω̇d, thrust) at time t."""
        phi, dphi, ddphi = self.angle(t)
        e = np.zeros(3)
        e[AXES[self.axis]] = 1.0
        R = rot_x(phi) if self.axis == "roll" else rot_y(phi)
        c = math.cos(phi)
        thrust = mass * g * (1.0 / c if c >= 0.5 else self.min_thrust_fraction)
        return self.R_d0 @ R, dphi * e, ddphi * e, thrust

    @staticmethod
    def peak_rate(duration: float) -> float:
        return 1.875 * 2.0 * math.pi / duration

    @staticmethod
    def peak_acceleration(duration: float) -> float:
        return 10.0 / math.sqrt(3.0) * 2.0 * math.pi / duration**2
