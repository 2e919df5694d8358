"""The plant: the vehicle the simulators fly, where it is not the controller's model.

The controller, the certifier and the tuner know the vehicle of the config's
``vehicle`` section (the model). The simulators (``sim/dynamics.py``, the batch
engine, ``sim_node``) fly a :class:`Plant` made of that vehicle and the config's
``plant`` section, which says where the real vehicle differs:

* factors on the model's mass, inertia diagonal, arm length, motor time constant,
  each rotor's thrust (a thrust-coefficient error: the rotor makes ``f_i`` times the
  thrust the model expects of its command; the command range stays ``[0, Ti,max]``,
  which is the firmware's) and each rotor's torque-to-thrust ratio;
* the centre of mass offset ``c`` from the rotors' centre (body FLU): the thrust
  acts at the rotors, so about the centre of mass each rotor adds the torque
  ``-c × (0, 0, Ti)``, that is ``τx -= c_y Ti``, ``τy += c_x Ti``;
* aerodynamics as published quadrotor models have them (RotorPy's Multirotor,
  Faessler et al. 2018), in the body frame on the airspeed ``va = Rᵀ(v - w)``,
  ``w`` the wind: parasitic drag quadratic in the airspeed,
  ``F = -c_D ⊙ ‖va‖ va`` (``plant.parasitic_drag``, RotorPy's ``c_Dx, c_Dy, c_Dz``),
  and rotor (induced) drag linear in the in-plane airspeed and in the rotor speeds,
  ``F = -k_r (Σ √Ti) (va_x, va_y, 0)`` (``plant.rotor_drag``; with ``Ti = kη ωi²``
  this is RotorPy's ``-k_d Σ ωi`` for ``k_r = k_d / √kη``, without the moments
  and the ``ω × r`` part of each rotor's velocity). The force acts at the centre of
  mass: no aerodynamic moment;
* the wind: a mean (world ENU) and a gust on each world axis with Dryden's
  first-order (longitudinal) spectrum ``Φ(Ω) = σ² (2L/π) / (1 + (LΩ)²)``, frozen
  turbulence carried past the vehicle at ``V = max(‖mean‖, 1 m/s)``: in time a
  Gauss-Markov process with correlation time ``L / V``, sampled exactly,
  ``g_{k+1} = a g_k + σ √(1 - a²) z_k``, ``a = exp(-dt V / L)``, started from its
  stationary law. The wind is held over each simulator step (the control period).

The plant of a config whose ``plant`` section is all defaults is the model: the
same numbers, so every run without a plant section flies as before, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..law.allocation import Allocation

GUST_MIN_SPEED = 1.0  # m/s: the speed that carries the gust past a vehicle in still air


def has_drag(parasitic_drag, rotor_drag) -> bool:
    """True if any drag coefficient (of one plant, or of a batch's rows) is positive: the
    aerodynamics act, and the wind with them."""
    return bool(np.any(np.asarray(parasitic_drag) > 0) or np.any(np.asarray(rotor_drag) > 0))


@dataclass(frozen=True)
class Plant:
    """The simulated vehicle: rigid body, rotors as they act about the centre of mass,
    aerodynamics and wind. ``matrix`` (4, 4): ``(T, τ) = matrix [T1..T4]`` with ``Ti``
    the rotor thrusts as commanded (the model's allocation (9) when the plant is the
    model); ``rotor_time_constant`` 0 with the lag off."""

    mass: float
    inertia: tuple
    matrix: np.ndarray
    rotor_time_constant: float
    parasitic_drag: tuple = (0.0, 0.0, 0.0)
    rotor_drag: float = 0.0
    wind: tuple = (0.0, 0.0, 0.0)
    gust_intensity: tuple = (0.0, 0.0, 0.0)
    gust_length: float = 10.0
    gust_seed: int = 7

    @classmethod
    def of(cls, cfg) -> Plant:
        """The plant of a config: its ``vehicle`` changed by its ``plant`` section, the
        motor lag as ``simulation.rotor_lag`` says."""
        v, pl = cfg.vehicle, cfg.plant
        return cls(
            mass=v.mass * pl.mass_factor,
            inertia=tuple(float(j * f) for j, f in zip(v.inertia, pl.inertia_factor)),
            matrix=plant_matrix(Allocation.of(v), pl),
            rotor_time_constant=(
                v.rotor_time_constant * pl.rotor_time_constant_factor if cfg.simulation.rotor_lag else 0.0
            ),
            parasitic_drag=tuple(float(c) for c in pl.parasitic_drag),
            rotor_drag=float(pl.rotor_drag),
            wind=tuple(float(w) for w in pl.wind),
            gust_intensity=tuple(float(s) for s in pl.gust_intensity),
            gust_length=float(pl.gust_length),
            gust_seed=int(pl.gust_seed),
        )

    @property
    def aero(self) -> bool:
        """True if the plant has any drag (and the wind acts on it)."""
        return has_drag(self.parasitic_drag, self.rotor_drag)

    def air(self) -> Wind | None:
        """The wind process of this plant (a fresh one, from its seed), or None without drag."""
        if not self.aero:
            return None
        return Wind(self.wind, self.gust_intensity, self.gust_length, self.gust_seed)


def plant_changes(pl) -> dict:
    """The keys of a ``plant`` section that differ from their defaults (the ways the plant
    is not the model), ``{"plant.mass_factor": 1.1, ...}``; empty for the model itself.
    The gust's length and seed count only with a gust."""
    out = {}
    gusty = any(s > 0 for s in pl.gust_intensity)
    for f in fields(pl):
        value = getattr(pl, f.name)
        if value != f.default and (gusty or f.name not in ("gust_length", "gust_seed")):
            out[f"plant.{f.name}"] = value
    return out


def describe(pl) -> str:
    """One line: ``the model`` or the changed keys, ``mass_factor 1.1, wind [1, 0, 0]``."""
    changed = plant_changes(pl)
    if not changed:
        return "the model"
    return ", ".join(
        f"{k[len('plant.') :]} {list(v) if isinstance(v, tuple) else v}" for k, v in changed.items()
    )


def plant_matrix(model: Allocation, pl) -> np.ndarray:
    """The plant's allocation (9) about its centre of mass (see the module docstring), from
    the model's allocation and a ``plant`` section; the model's own matrix if the section
    changes none of it."""
    same = (
        pl.arm_length_factor == 1.0
        and all(f == 1.0 for f in pl.yaw_coefficient_factor)
        and all(f == 1.0 for f in pl.rotor_thrust_factor)
        and all(c == 0.0 for c in pl.com_offset)
    )
    if same:
        return model.matrix
    geometry = Allocation(
        model.arm_length * pl.arm_length_factor,
        tuple(c * f for c, f in zip(model.yaw_coefficients, pl.yaw_coefficient_factor)),
        model.rotor_thrust_max,
    )
    A = geometry.matrix * np.asarray(pl.rotor_thrust_factor, float)[None, :]  # each rotor's thrust
    cx, cy, _ = (float(c) for c in pl.com_offset)
    A[1] = A[1] - cy * A[0]  # -c × (0, 0, Ti): τx -= c_y Ti, τy += c_x Ti
    A[2] = A[2] + cx * A[0]
    A.flags.writeable = False
    return A


def gust_pole(length: float, mean, dt: float) -> float:
    """``a = exp(-dt V / L)``, ``V = max(‖mean‖, GUST_MIN_SPEED)``: one step of the gust."""
    speed = max(math.sqrt(sum(float(m) ** 2 for m in mean)), GUST_MIN_SPEED)
    return math.exp(-dt * speed / float(length))


class Wind:
    """The wind at one vehicle (world ENU, m/s): the mean plus the gust of the module
    docstring, drawn from its own generator (``default_rng(seed)``, three standard normal
    draws to start and three per step, x y z)."""

    def __init__(self, mean, intensity, length: float, seed: int):
        self.mean = tuple(float(m) for m in mean)
        self.sigma = tuple(float(s) for s in intensity)
        self.length = float(length)
        self.gusty = any(s > 0 for s in self.sigma)
        self.rng = np.random.default_rng(seed)
        self._dt = -1.0
        self._a = self._b = 0.0
        if self.gusty:
            z = self.rng.standard_normal(3).tolist()
            self.gust = [s * zi for s, zi in zip(self.sigma, z)]  # the stationary law
        else:
            self.gust = [0.0, 0.0, 0.0]

    def advance(self, dt: float) -> tuple:
        """The wind over the next ``dt`` s (held over it); the gust moves on one step."""
        out = tuple(m + g for m, g in zip(self.mean, self.gust))
        if self.gusty:
            if dt != self._dt:
                self._dt = dt
                self._a = gust_pole(self.length, self.mean, dt)
                self._b = math.sqrt(max(0.0, 1.0 - self._a * self._a))
            a, b = self._a, self._b
            z = self.rng.standard_normal(3).tolist()
            self.gust = [a * g + b * s * zi for g, s, zi in zip(self.gust, self.sigma, z)]
        return out
