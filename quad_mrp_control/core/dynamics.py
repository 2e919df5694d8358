"""Vehicle dynamics (7) with rotor lag, saturation, disturbances and noise.

``ṗ = v``, ``v̇ = -g e3 + R e3 T/m + dp/m``, ``Ṙ = R[ω]×``,
``J ω̇ = Jω × ω + τ + dϑ`` (world ENU, body FLU, R body→world, ω body).
``(T, τ) = A [T1..T4]`` from the rotor thrusts (9). Each rotor follows its
command through a first-order lag ``Ṫi = (sat(Ti,cmd) - Ti)/τr`` with the
command clipped to ``[0, Ti,max]`` (or instantly, with the lag off).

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

from .allocation import Allocation
from .rotation import E3, cross, euler_zyx_to_rot, quat_multiply, quat_to_rot, rot_to_quat


@dataclass
class RigidBodyState:
    p: np.ndarray
    v: np.ndarray
    q: np.ndarray        # scalar-first unit quaternion, body → world
    w: np.ndarray        # body rate
    rotors: np.ndarray   # actual rotor thrusts, N

    @property
    def R(self) -> np.ndarray:
        return quat_to_rot(self.q)


def _exp_quat(rv) -> np.ndarray:
    a = float(np.linalg.norm(rv))
    if a < 1e-12:
        return np.concatenate(([1.0], 0.5 * np.asarray(rv)))
    return np.concatenate(([math.cos(a / 2)], math.sin(a / 2) * np.asarray(rv) / a))


class Quadrotor:
    """The simulated vehicle; see the module docstring."""

    def __init__(self, mass, inertia, gravity=9.81, allocation: Allocation | None = None,
                 rotor_time_constant=0.0, force_disturbance=(0, 0, 0), torque_disturbance=(0, 0, 0),
                 physics_rate=1000.0, noise_std=(0.0, 0.0, 0.0, 0.0), seed=0):
        self.m = float(mass)
        self.J = np.asarray(inertia, float)
        self.g = float(gravity)
        self.alloc = allocation
        self.tau_r = float(rotor_time_constant)
        self.dp = np.asarray(force_disturbance, float)
        self.dth = np.asarray(torque_disturbance, float)
        self.h_max = 1.0 / float(physics_rate)
        self.noise_std = tuple(float(s) for s in noise_std)   # position, attitude, velocity, rate
        self.rng = np.random.default_rng(seed)
        self.state = RigidBodyState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]),
                                    np.zeros(3), np.zeros(4))
        self.t = 0.0
        self._A = allocation.matrix if allocation is not None else None
        self._accel_const = -self.g * E3 + self.dp / self.m

    @classmethod
    def from_config(cls, cfg) -> "Quadrotor":
        v, s = cfg.vehicle, cfg.simulation
        alloc = Allocation(v.arm_length, tuple(v.yaw_coefficients), tuple(v.rotor_thrust_max))
        noise = ((s.position_noise, s.attitude_noise, s.velocity_noise, s.angular_velocity_noise)
                 if s.noise else (0.0, 0.0, 0.0, 0.0))
        quad = cls(v.mass, v.inertia, v.gravity, alloc,
                   v.rotor_time_constant if s.rotor_lag else 0.0,
                   s.force_disturbance, s.torque_disturbance, s.physics_rate, noise, s.seed)
        quad.reset(s.initial_position, s.initial_velocity,
                   euler_zyx_to_rot(*np.radians(s.initial_rpy_deg)), s.initial_angular_velocity)
        return quad

    def reset(self, p, v, R, w, rotors=None) -> None:
        hover = self.m * self.g / 4.0
        self.state = RigidBodyState(np.asarray(p, float).copy(), np.asarray(v, float).copy(),
                                    rot_to_quat(R), np.asarray(w, float).copy(),
                                    np.full(4, hover) if rotors is None else np.asarray(rotors, float))
        self.t = 0.0

    # -- dynamics -------------------------------------------------------
    def wrench(self, rotors):
        """(T, τ) produced by the rotor thrusts ``rotors`` (N), by (9)."""
        return self.alloc.wrench_from_rotors(rotors)

    def _deriv(self, x: np.ndarray, rotor_cmd, wrench) -> np.ndarray:
        """ẋ for the flat state x = (p, v, q, ω, rotors) of length 17."""
        q0, q1, q2, q3 = x[6:10]
        w = x[10:13]
        if wrench is None:
            wr = self._A @ x[13:17]
            T, tau = wr[0], wr[1:]
            drot = (rotor_cmd - x[13:17]) / self.tau_r if self.tau_r > 0 else np.zeros(4)
        else:
            T, tau = wrench
            drot = np.zeros(4)
        # R e3 of q (third column of R(q))
        Re3 = np.array([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)])
        dv = Re3 * (T / self.m) + self._accel_const
        wx, wy, wz = w
        dq = 0.5 * np.array([-q1 * wx - q2 * wy - q3 * wz,
                             q0 * wx + q2 * wz - q3 * wy,
                             q0 * wy + q3 * wx - q1 * wz,
                             q0 * wz + q1 * wy - q2 * wx])
        dw = (cross(self.J * w, w) + tau + self.dth) / self.J
        return np.concatenate((x[3:6], dv, dq, dw, drot))

    def _rk4(self, x: np.ndarray, h: float, rotor_cmd, wrench) -> np.ndarray:
        k1 = self._deriv(x, rotor_cmd, wrench)
        k2 = self._deriv(x + (h / 2) * k1, rotor_cmd, wrench)
        k3 = self._deriv(x + (h / 2) * k2, rotor_cmd, wrench)
        k4 = self._deriv(x + h * k3, rotor_cmd, wrench)
        out = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        out[6:10] /= np.linalg.norm(out[6:10])
        return out

    def step(self, dt: float, rotor_cmd=None, wrench=None) -> None:
        """Advance by ``dt`` s holding the rotor command (N, clipped to the
        rotor limits) or, with ``wrench=(T, τ)``, an ideal thrust and torque."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if wrench is None:
            cmd = self.alloc.saturate(rotor_cmd)
            if self.tau_r <= 0.0:
                self.state.rotors = cmd.copy()
        else:
            cmd = None
            wrench = (float(wrench[0]), np.asarray(wrench[1], float))
        n = max(1, int(math.ceil(dt / self.h_max - 1e-9)))
        h = dt / n
        st = self.state
        x = np.concatenate((st.p, st.v, st.q, st.w, st.rotors))
        self._accel_const = -self.g * E3 + self.dp / self.m
        for _ in range(n):
            x = self._rk4(x, h, cmd, wrench)
        self.state = RigidBodyState(x[0:3].copy(), x[3:6].copy(), x[6:10].copy(),
                                    x[10:13].copy(), x[13:17].copy())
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
