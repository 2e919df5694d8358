"""Rotor allocation (9), rotor sufficiency (end of Section 5) and the joint wrench.

``[T; τ] = A [T1..T4]`` with rows ``[1 1 1 1]``, ``[L -L -L L]``,
``[-L -L L L]``, ``[c1 -c2 c3 -c4]``: body frame FLU, rotor 1 at
(+L, +L), rotor 2 at (+L, -L), rotor 3 at (-L, -L), rotor 4 at (-L, +L)
(x forward, y left); ``L`` is the distance of each rotor to the body x and
y axes, ``ci`` the yaw-moment to thrust ratio of rotor i (m). Rotor
thrusts live in ``[0, Ti,max]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Allocation:
    arm_length: float  # L, m
    yaw_coefficients: tuple  # (c1, c2, c3, c4), m
    rotor_thrust_max: tuple  # (T1max..T4max), N

    @classmethod
    def of(cls, vehicle) -> Allocation:
        """The allocation of a config's ``vehicle`` section."""
        return cls(vehicle.arm_length, tuple(vehicle.yaw_coefficients), tuple(vehicle.rotor_thrust_max))

    @cached_property
    def matrix(self) -> np.ndarray:
        """A of (9) (read-only)."""
        L = self.arm_length
        c1, c2, c3, c4 = self.yaw_coefficients
        A = np.array([[1.0, 1.0, 1.0, 1.0], [L, -L, -L, L], [-L, -L, L, L], [c1, -c2, c3, -c4]])
        A.flags.writeable = False
        return A

    @cached_property
    def _inverse(self) -> np.ndarray:
        """A⁻¹, computed once (A is constant: no solve per command)."""
        A_inv = np.linalg.inv(self.matrix)
        A_inv.flags.writeable = False
        return A_inv

    @cached_property
    def _t_max(self) -> np.ndarray:
        t = np.asarray(self.rotor_thrust_max, float)
        t.flags.writeable = False
        return t

    @cached_property
    def _inverse_rows(self) -> tuple:
        return tuple(tuple(row) for row in self._inverse.tolist())

    @cached_property
    def _t_max_floats(self) -> tuple:
        return tuple(self._t_max.tolist())

    def allocate_many(self, thrust: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(9) for N wrenches (``thrust`` (N,), ``torque`` (N, 3)): the rotor thrusts held to
        their limits (N, 4), and where the limits changed them (N,)."""
        raw = np.concatenate([thrust[:, None], torque], axis=1) @ self._inverse.T
        rot = self.saturate(raw)
        return rot, np.any(np.abs(rot - raw) > 1e-12, axis=1)

    def rotors_from_wrench(self, thrust: float, torque) -> np.ndarray:
        """Unclipped rotor thrusts A⁻¹[T; τ] (N)."""
        t0, t1, t2 = torque
        return np.array(self.rotors_from_wrench_floats(float(thrust), (float(t0), float(t1), float(t2))))

    def rotors_from_wrench_floats(self, thrust: float, torque) -> tuple:
        """:meth:`rotors_from_wrench` of Python floats (``torque`` 3 of them), as floats."""
        t0, t1, t2 = torque
        return tuple([a * thrust + b * t0 + c * t1 + d * t2 for a, b, c, d in self._inverse_rows])

    def wrench_from_rotors(self, rotors):
        """(T, τ) = A [T1..T4]."""
        w = self.matrix @ np.asarray(rotors, float)
        return float(w[0]), w[1:]

    def saturate(self, rotors) -> np.ndarray:
        """Clip each rotor thrust to [0, Ti,max]."""
        return np.minimum(np.maximum(np.asarray(rotors, float), 0.0), self._t_max)

    def saturate_floats(self, rotors) -> tuple:
        """:meth:`saturate` of 4 Python floats, as floats."""
        return tuple([min(max(r, 0.0), t) for r, t in zip(rotors, self._t_max_floats)])

    def sufficiency(self, thrust_max: float, torque_max) -> list[tuple[str, float, float]]:
        """Rotor sufficiency relations as ``(name, lhs, rhs)`` with lhs ≤ rhs required."""
        T = np.asarray(self.rotor_thrust_max, float)
        c = np.asarray(self.yaw_coefficients, float)
        L = self.arm_length
        return [
            ("rotor_thrust: Tmax <= sum Ti,max", float(thrust_max), float(T.sum())),
            (
                "rotor_roll: tau_phi,max <= L min(T1+T4, T2+T3)",
                float(torque_max[0]),
                L * min(T[0] + T[3], T[1] + T[2]),
            ),
            (
                "rotor_pitch: tau_theta,max <= L min(T1+T2, T3+T4)",
                float(torque_max[1]),
                L * min(T[0] + T[1], T[2] + T[3]),
            ),
            (
                "rotor_yaw: tau_psi,max <= min(c1 T1 + c3 T3, c2 T2 + c4 T4)",
                float(torque_max[2]),
                min(c[0] * T[0] + c[2] * T[2], c[1] * T[1] + c[3] * T[3]),
            ),
        ]

    def wrench_extremes(
        self, thrust_lo: float, thrust_hi: float, torque_bound
    ) -> tuple[np.ndarray, np.ndarray]:
        """The least and the greatest thrust of each rotor, ``A⁻¹[T; τ]``, over every wrench with
        ``T`` in ``[thrust_lo, thrust_hi]`` and ``|τi| ≤ torque_bound[i]``: exact, since each rotor
        is affine in the wrench and the set a box (its extremes are at vertices).
        Returns ``(least (4,), greatest (4,))``, N."""
        a, spread = self._inverse[:, 0], self._torque_spread(torque_bound)
        lo = np.minimum(a * thrust_lo, a * thrust_hi) - spread
        hi = np.maximum(a * thrust_lo, a * thrust_hi) + spread
        return lo, hi

    def least_thrust_for(self, torque_bound) -> float:
        """The least thrust at which every torque ``|τi| ≤ torque_bound[i]`` allocates with
        every rotor ≥ 0, N (``max_i Σj |A⁻¹ij| τj / A⁻¹i0``)."""
        return float(np.max(self._torque_spread(torque_bound) / self._inverse[:, 0]))

    def _torque_spread(self, torque_bound) -> np.ndarray:
        """How far the torques ``|τi| ≤ torque_bound[i]`` move each rotor, ``Σj |A⁻¹ij| τj`` (4,), N."""
        return np.abs(self._inverse[:, 1:]) @ np.asarray(torque_bound, float)
