"""One loader for the YAML files in ``config/``, and one table of their keys.

The files are ROS 2 parameter files (``node_name: ros__parameters: ...``)
so that the nodes read the same files; nested keys are the dotted parameter
names (``controller.k_p``). The loader takes the ``/**`` entry (or the one
named by ``node``), validates every value and raises one :class:`ConfigError`
that names the key, the value and the rule. Units are SI; angles in the
``simulation`` section that end in ``_deg`` are degrees.

Every key is described once, in :data:`TABLE` (one :class:`Key` each: default,
unit, rule, the paper's symbol, one line of doc), after the model of PX4's
``*_params.yaml``. From it come the section dataclasses (``cfg.controller.k_p``),
the loader's per-key checks, :data:`REQUIRED_KEYS`, the nodes' ROS parameter
descriptors (``ros/params.py``) and the reference table ``docs/parameters.md``
(:func:`markdown`). Rules that span keys are code, in :func:`validate`.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from .law.attitude import ATTITUDE_INTEGRALS
from .law.saturation import FAMILIES, per_axis  # noqa: F401  (per_axis: read a PerAxis value)

# controller.law: the paper's law (core/law/controller.py) or the geometric baseline (core/law/se3.py)
LAWS = ("mrp", "se3")
# controller.thrust: the paper's T = m‖up‖ (16), or projected on the thrust axis (core/law/controller.py)
THRUST_LAWS = ("paper", "projected")
# vehicle.motor_model: what lags behind a rotor's command (core/sim/dynamics.py)
MOTOR_MODELS = ("thrust", "rotor_speed")


class ConfigError(ValueError):
    """A bad configuration value: names the key, the value and the rule."""

    def __init__(self, key: str, value, rule: str, path=None):
        self.key, self.value, self.rule = key, value, rule
        self.path = None if path is None else str(path)  # the file, when one was read
        where = f" [in {self.path}]" if self.path and key != "<file>" else ""
        # a dotted name is a config key; an undotted one a node's own parameter (or '<file>')
        what = "config key " if "." in key or key == "<file>" else ""
        super().__init__(f"{what}'{key}' = {value!r}: {rule}{where}")


TRAJECTORY_TYPES = ("paper", "hover", "lissajous")
YAW_PROFILES = ("constant", "rate", "tanh_turn")

# No gain, level, limit, rate, time or length of a quadrotor is near 1e6 in SI units; a
# bigger finite value (1e300) is a typo, and the certifier's products and squares of
# such values leave the doubles (OverflowError). Integers (simulation.seed) are not bound.
MAX_MAGNITUDE = 1.0e6
_MAGNITUDE_RULE = f"must be at most {MAX_MAGNITUDE:g} in magnitude (not a physical value)"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# ---------------------------------------------------------------------------
# rules: the type of a key and the bound on its value
# ---------------------------------------------------------------------------
# Each rule has ``coerce(key, value)`` (the type: the loader's and ``with_``'s first
# check, returns the value as the Config holds it), ``check(key, value)`` (the bound,
# run by :func:`validate`), ``type`` (of the dataclass field) and ``text`` (the rule
# column of docs/parameters.md). Both checks raise ConfigError(key, value, "must ...").
@dataclass(frozen=True)
class _Interval:
    """``lo <= x <= hi`` (``<`` where open); None: no bound on that side."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def holds(self, v) -> bool:  # False for NaN against any bound
        if self.lo is not None and not (v > self.lo if self.lo_open else v >= self.lo):
            return False
        return self.hi is None or bool(v < self.hi if self.hi_open else v <= self.hi)

    @property
    def bounded(self) -> bool:
        return self.lo is not None or self.hi is not None

    @property
    def bound(self) -> str:
        """``> 0``, ``>= 0``, ``in (0, 1)``, ``<= 5``; '' if unbounded."""
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None:
            return f"in {'(' if self.lo_open else '['}{lo:g}, {hi:g}{')' if self.hi_open else ']'}"
        if lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo:g}"
        if hi is not None:
            return f"{'<' if self.hi_open else '<='} {hi:g}"
        return ""


@dataclass(frozen=True)
class Real(_Interval):
    """A finite float of magnitude <= MAX_MAGNITUDE within the interval.
    ``optional``: None is a value too (the envelope's "from the trajectory")."""

    optional: bool = False
    type = float

    def coerce(self, key, value):
        if not _is_number(value):
            raise ConfigError(key, value, "must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(key, value, "must be finite")
        if abs(value) > MAX_MAGNITUDE:
            raise ConfigError(key, value, _MAGNITUDE_RULE)
        return value

    def check(self, key, value) -> None:
        if self.optional and value is None:
            return
        if not self.holds(value):
            raise ConfigError(key, value, f"must be {self.bound}")

    @property
    def text(self) -> str:
        t = self.bound or "real"
        return (
            f"{t}, or unset (in a parameter file: negative, -1.0 as the nodes declare it)"
            if self.optional
            else t
        )


@dataclass(frozen=True)
class Integer(_Interval):
    """An integer within the interval (no magnitude bound)."""

    type = int

    def coerce(self, key, value):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(key, value, "must be an integer")
        return value

    def check(self, key, value) -> None:
        if not self.holds(value):
            raise ConfigError(key, value, f"must be {self.bound}")

    @property
    def text(self) -> str:
        return f"integer {self.bound}".rstrip()


@dataclass(frozen=True)
class Flag:
    """true or false."""

    type = bool
    text = "true or false"

    def coerce(self, key, value):
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be true or false")
        return value

    def check(self, key, value) -> None:
        pass


@dataclass(frozen=True)
class OneOf:
    """A string, one of ``options``."""

    options: tuple
    type = str

    def coerce(self, key, value):
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a string")
        return value

    def check(self, key, value) -> None:
        if value not in self.options:
            raise ConfigError(key, value, f"must be one of {list(self.options)}")

    @property
    def text(self) -> str:
        return "one of: " + ", ".join(self.options)


@dataclass(frozen=True)
class Vector:
    """A list of ``length`` numbers (None: any length), each a :class:`Real` of
    ``element``'s interval; held as a tuple of floats."""

    length: int | None = None
    element: Real = Real()
    type = tuple

    def coerce(self, key, value):
        if not isinstance(value, (list, tuple)) or not all(_is_number(v) for v in value):
            raise ConfigError(key, value, "must be a list of numbers")
        value = tuple(float(v) for v in value)
        if self.length is not None and len(value) != self.length:
            raise ConfigError(key, list(value), f"must have exactly {self.length} elements")
        if not all(math.isfinite(v) for v in value):
            raise ConfigError(key, list(value), "must be finite")
        if not all(abs(v) <= MAX_MAGNITUDE for v in value):
            raise ConfigError(key, list(value), _MAGNITUDE_RULE)
        return value

    def check(self, key, value) -> None:
        if not all(self.element.holds(x) for x in value):
            raise ConfigError(key, list(value), f"every element must be {self.element.bound}")

    @property
    def text(self) -> str:
        n = "list of numbers" if self.length is None else f"{self.length} numbers"
        return f"{n}, each {self.element.bound}" if self.element.bounded else n


@dataclass(frozen=True)
class PerAxis:
    """One number for every body axis, or a list of 3 (roll, pitch, yaw: body FLU), each a
    :class:`Real` of ``element``'s interval; held as given (a float, or a tuple of 3 floats),
    read per axis with :func:`per_axis`. In ROS a parameter of dynamic type: a double or a
    list of 3 doubles."""

    element: Real = Real()
    type = float

    def coerce(self, key, value):
        if isinstance(value, (list, tuple)):
            return Vector(3, self.element).coerce(key, value)
        return self.element.coerce(key, value)

    def check(self, key, value) -> None:
        if isinstance(value, tuple):
            Vector(3, self.element).check(key, value)
        else:
            self.element.check(key, value)

    @property
    def text(self) -> str:
        b = self.element.bound
        return f"a number or 3 numbers (roll, pitch, yaw){', each ' + b if b else ''}"


POSITIVE = Real(0.0, lo_open=True)
NONNEGATIVE = Real(0.0)
REAL = Real()
AXES_POSITIVE = PerAxis(POSITIVE)
AXES_NONNEGATIVE = PerAxis(NONNEGATIVE)


@dataclass(frozen=True)
class Key:
    """One config key: the dotted name, the default, the SI unit ('' if none), the rule,
    the paper's symbol ('' if the paper has none), one line of doc and whether a
    parameter file must give it."""

    name: str
    default: object
    unit: str
    rule: Real | Integer | Flag | OneOf | Vector | PerAxis
    symbol: str
    doc: str
    required: bool = False

    def __post_init__(self):
        sec, dot, fname = self.name.partition(".")
        if dot and (sec not in SECTIONS or not fname.isidentifier()):
            raise ValueError(f"key {self.name!r}: not 'section.field' with a section of {list(SECTIONS)}")
        if not dot and not sec.isidentifier():  # a node-level parameter (not in TABLE)
            raise ValueError(f"key {self.name!r}: not a parameter name")
        if not (self.default is None and getattr(self.rule, "optional", False)):
            coerced = self.rule.coerce(self.name, self.default)  # the default obeys its own rule
            if coerced != self.default or type(coerced) is not type(self.default):
                raise ValueError(
                    f"key {self.name!r}: default {self.default!r} is not a {self.rule.type.__name__}"
                )
            self.rule.check(self.name, self.default)

    @property
    def section(self) -> str:
        """The config section; '' for a node-level (undotted) parameter."""
        sec, dot, _ = self.name.partition(".")
        return sec if dot else ""

    @property
    def field(self) -> str:
        """The name of the dataclass field."""
        return self.name.rpartition(".")[2]

    @property
    def annotation(self):
        return float | None if getattr(self.rule, "optional", False) else self.rule.type

    @property
    def description(self) -> str:
        """One line for a ROS parameter descriptor: ``kp: position gain ... [1/s]``."""
        text = f"{self.symbol}: {self.doc}" if self.symbol else self.doc
        return f"{text} [{self.unit}]" if self.unit else text

    def coerce(self, value):
        """``value`` as the Config holds it, or ConfigError for a wrong type."""
        return self.rule.coerce(self.name, value)

    def check(self, value) -> None:
        """ConfigError if ``value`` (coerced) breaks the key's own rule."""
        self.rule.check(self.name, value)


# The sections, in order, with the docstrings of their dataclasses.
SECTIONS = {
    "controller": "Gains, levels and options of the control law (Table 1 names).",
    "vehicle": "Mass, inertia, rotor allocation and actuator limits.",
    "trajectory": "The reference trajectory and its yaw profile.",
    "envelope": "Trajectory envelope of Assumption 2; ``None`` = from the trajectory.",
    "simulation": "Initial state, disturbances, noise and flips of the in-process simulation.",
    "plant": "The simulated vehicle where it is not the controller's model: factors, aerodynamics, wind.",
}

_ENVELOPE = Real(0.0, optional=True)
_KEY = "quad_mrp_control.key"  # the dataclass field metadata that holds a key's row


def key(default, unit: str, rule, symbol: str, doc: str, required: bool = False) -> Any:
    """A field of a section dataclass and its row of :data:`TABLE`: the default, the SI unit
    ('' if none), the rule, the paper's symbol ('' if none), one line of doc, and whether a
    parameter file must give the key (see :class:`Key`)."""
    return field(
        default=default,
        metadata={_KEY: dict(unit=unit, rule=rule, symbol=symbol, doc=doc, required=required)},
    )


# fmt: off
@dataclass(frozen=True)
class ControllerParams:
    """Gains, levels and options of the control law (Table 1 names)."""

    law: str = key("mrp", "", OneOf(LAWS), "",
        "control law: mrp (the paper's, certified bounds) or se3 (the geometric baseline of Lee et al. "
        "2010 with the se3_* gains: no bound by construction, for comparison)")
    saturation: str = key("tanh", "", OneOf(FAMILIES), "σ",
        "saturation family of every σ: tanh (the paper's), algebraic or arctan", required=True)
    k_p: float = key(0.75, "1/s", POSITIVE, "kp", "position gain of σp(kp p̃)", required=True)
    k_v: float = key(6.0, "1/s", POSITIVE, "kv", "velocity gain of σv(kv z2)", required=True)
    k_zeta: float = key(0.5, "1/s", POSITIVE, "kζ", "gain of the position integral σζ(kζ ζ)",
        required=True)
    k_theta: float | tuple = key(12.0, "N m", AXES_POSITIVE, "kϑ", "MRP attitude gain of σϑ(kϑ ϑ̃)", required=True)
    k_omega: float | tuple = key(0.05, "N m s", AXES_POSITIVE, "kω", "rate gain of σω(kω ω̃)", required=True)
    k_eps: float | tuple = key(0.001, "", AXES_POSITIVE, "kϵ", "gain of the attitude integral σϵ(kϵ ϵ̃)",
        required=True)
    M_p: float = key(1.0, "m/s", POSITIVE, "Mp", "level of σp", required=True)
    M_v: float = key(4.0, "m/s²", POSITIVE, "Mv", "level of σv (> Mp, (22a))", required=True)
    M_zeta: float = key(1.5, "m/s²", POSITIVE, "Mζ", "level of σζ", required=True)
    M_theta: float | tuple = key(0.3, "N m", AXES_POSITIVE, "Mϑ", "level of σϑ", required=True)
    M_omega: float | tuple = key(0.05, "N m", AXES_POSITIVE, "Mω", "level of σω", required=True)
    M_eps: float | tuple = key(0.02, "N m", AXES_POSITIVE, "Mϵ", "level of σϵ", required=True)
    delta: float = key(0.06, "", POSITIVE, "δ", "hysteresis of the hybrid MRP jump", required=True)
    alpha_l: float = key(0.5, "", Real(0.0, 1.0, lo_open=True, hi_open=True), "αl",
        "lifting threshold of the memory quaternion")
    b_Mp: float = key(0.02, "m/s²", NONNEGATIVE, "bMp",
        "bound on the attitude interconnection Γ = (R − Rd)‖up‖e3 used by (10), (22b)")
    d_Mtheta: float | tuple = key(0.017, "N m", AXES_NONNEGATIVE, "dMϑ",
        "bound on the torque disturbance |dϑ,i|, one number or 3 for roll, pitch, yaw (a centre "
        "of mass offset makes roll and pitch torque, hardly yaw; the certifier checks dMϑ,i < Mϵ,i)")
    yaw_rate: str = key("exact", "", OneOf(("exact", "paper")), "ωd3",
        "third component of ωd: exact (the twist of Rs) or paper (ωd3 = ωr3 as printed in (42))")
    attitude_integral: str = key("rate", "", OneOf(ATTITUDE_INTEGRALS), "ϵ̃",
        "law of the attitude integral: rate (the paper's, ϵ̃̇ = kϑ ω̃), rate_mrp (kϑ(ω̃ + cϵ ϑ̃)) "
        "or mrp (kϑ cϵ ϑ̃), the remedies of docs/scenarios.md")
    c_eps: float = key(0.0, "rad/s", NONNEGATIVE, "cϵ",
        "MRP weight of the rate_mrp and mrp integrals (must be > 0 with them; not the paper's)")
    lambda_ddot: str = key("complete", "", OneOf(("printed", "complete")), "Λü",
        "reading of Lemma 5 in the certifier: complete (default; a bound) or printed (the paper's "
        "figures, not a bound: the file then flies under the paper's reading) (complete adds the "
        "omitted term of Λü, and bounds ‖ωd‖, ‖ω̇d‖ by the derivation of docs/per_axis_bounds.md, "
        "which counts the terms the printed Λω, Λω̇ omit)")
    min_phase_margin: float = key(30.0, "deg", Real(0.0, 90.0), "",
        "least phase margin certify accepts for each linearised loop (margin_*_phase)")
    min_delay_margin: float | None = key(None, "s", Real(0.0, 1.0, optional=True), "",
        "least delay margin certify accepts for each linearised loop (margin_*_delay); unset: "
        "simulation.odom_latency + one control period (ROS: negative)")
    thrust: str = key("paper", "", OneOf(THRUST_LAWS), "T",
        "thrust of the law: paper (T = m‖up‖, (16)) or projected (T = m‖up‖ max(0, (R e3)·(Rd e3)): "
        "no thrust pushes an inverted vehicle down while it rights itself; T ≤ m‖up‖, so (40) holds; "
        "not the paper's)")
    thrust_min: float = key(0.0, "N", NONNEGATIVE, "Tmin",
        "least thrust the law commands, T = max(Tmin, ·) (not the paper's): with every rotor ≥ 0 a "
        "torque needs thrust (with thrust: projected the law's own least thrust is 0); the "
        "certifier's allocation condition takes the least thrust as max(Tmin, m D) (paper) or "
        "Tmin (projected), and needs Tmin below (40)")
    iota: str = key("sound", "", OneOf(("printed", "sound")), "ι",
        "reading of ι in the torque bound (60): sound (default; (1 + (1+δ)²) ‖Mϑ‖/4 + Mω,i + Mϵ,i: "
        "T(ϑ̃)ᵀ mixes the axes) or printed ((1 + (1+δ)²) Mϑ,i/4 + Mω,i + Mϵ,i, the paper's figures, "
        "not a bound: the file then flies under the paper's reading) ("
        "docs/per_axis_bounds.md)")
    # se3_*: the gains of the geometric baseline (Lee et al. 2010, core/law/se3.py; nothing bounds
    # it), matched to Table 1's loops on the paper's vehicle in their linear region: position
    # s² + 6 s + 4.5 (kv, kv kp); attitude ωn = √(kϑ/(4 J1)) = 36.6 rad/s, critically damped
    # (ζ = 1, as RotorPy's defaults: at Table 1's ζ = 0.3 it does not hold a hover within the
    # rotor limits of hover.yaml from a 0.7 m offset)
    se3_k_x: float = key(4.5, "1/s²", POSITIVE, "kx", "se3 position gain (f = m(−kx ep − kv ev + …))")
    se3_k_v: float = key(6.0, "1/s", POSITIVE, "kv", "se3 velocity gain")
    se3_k_R: float = key(1340.0, "1/s²", POSITIVE, "kR", "se3 attitude gain (τ = J(−kR eR − kω eω) + ω × Jω)")
    se3_k_omega: float = key(73.0, "1/s", POSITIVE, "kω", "se3 body-rate gain")


@dataclass(frozen=True)
class VehicleParams:
    """Mass, inertia, rotor allocation and actuator limits."""

    mass: float = key(0.46, "kg", POSITIVE, "m", "vehicle mass", required=True)
    inertia: tuple = key((2.24e-3, 2.90e-3, 5.30e-3), "kg m²", Vector(3, POSITIVE), "J",
        "diagonal of the inertia matrix J (body FLU)", required=True)
    gravity: float = key(9.81, "m/s²", POSITIVE, "g", "gravitational acceleration")
    arm_length: float = key(0.1, "m", POSITIVE, "L", "rotor arm of the allocation (9)", required=True)
    yaw_coefficients: tuple = key((0.02, 0.02, 0.02, 0.02), "m", Vector(4, POSITIVE), "ci",
        "torque-to-thrust ratio of each rotor in the allocation (9)", required=True)
    rotor_thrust_max: tuple = key((4.0, 4.0, 4.0, 4.0), "N", Vector(4, POSITIVE), "Ti,max",
        "thrust limit of each rotor", required=True)
    thrust_max: float = key(10.0, "N", POSITIVE, "Tmax",
        "actuator limit on the total thrust (the certifier checks (40) against it)", required=True)
    torque_max: tuple = key((0.6, 0.6, 0.8), "N m", Vector(3, POSITIVE), "τmax",
        "actuator limits on the body torques (the certifier checks (60) against them)", required=True)
    rotor_time_constant: float = key(0.01, "s", POSITIVE, "τm",
        "time constant of the motor model: the first-order lag of each rotor's thrust, or of its "
        "speed (vehicle.motor_model); the simulator flies it and the margins (certify) count it")
    motor_model: str = key("thrust", "", OneOf(MOTOR_MODELS), "",
        "motor model: thrust (Ṫi = (Ti,cmd − Ti)/τm) or rotor_speed (ω̇i = (ωi,cmd − ωi)/τm with "
        "Ti = kT ωi², as RotorPy; the same τm about hover, slower to spin up from rest and faster to spin down)")
    mass_uncertainty: float = key(0.0, "", Real(0.0, 0.5, hi_open=True), "",
        "declared: the real mass lies within mass (1 ± this); certify checks the robust_* "
        "conditions for it (0: the model is exact)")
    inertia_uncertainty: float = key(0.0, "", Real(0.0, 0.5, hi_open=True), "",
        "declared: each real inertia lies within inertia (1 ± this)")
    parasitic_drag_max: tuple = key((0.0, 0.0, 0.0), "N s²/m²", Vector(3, NONNEGATIVE), "",
        "declared: the largest parasitic drag per body axis the vehicle may have (plant.parasitic_drag)")
    rotor_drag_max: float = key(0.0, "N s/(m √N)", NONNEGATIVE, "",
        "declared: the largest rotor drag the vehicle may have (plant.rotor_drag)")
    wind_max: float = key(0.0, "m/s", NONNEGATIVE, "",
        "declared: the largest wind the vehicle is certified for, mean and gust (3σ) together")


@dataclass(frozen=True)
class TrajectoryParams:
    """The reference trajectory and its yaw profile."""

    type: str = key("paper", "", OneOf(TRAJECTORY_TYPES), "",
        "reference trajectory: paper (Section 6), hover or lissajous", required=True)
    frequency: float = key(2.0 * math.pi / 15.0, "rad/s", REAL, "f",
        "frequency of the paper trajectory pd = (r cos ft, r sin ft, z̄ − r cos ft)")
    radius: float = key(1.0, "m", REAL, "r", "radius of the paper trajectory")
    z_bar: float = key(4.5, "m", REAL, "z̄", "mean height of the paper trajectory")
    position: tuple = key((0.0, 0.0, 1.0), "m", Vector(3), "", "hover position (world ENU)")
    center: tuple = key((0.0, 0.0, 1.5), "m", Vector(3), "",
        "lissajous center: pd = center + A ⊙ sin(ω t + φ) (world ENU)")
    amplitude: tuple = key((1.0, 1.0, 0.0), "m", Vector(3), "A", "lissajous amplitude per axis")
    angular_frequency: tuple = key((0.5, 0.5, 0.5), "rad/s", Vector(3), "ω",
        "lissajous angular frequency per axis")
    phase: tuple = key((math.pi / 2.0, 0.0, 0.0), "rad", Vector(3), "φ", "lissajous phase per axis")
    yaw_profile: str = key("constant", "", OneOf(YAW_PROFILES), "ψd",
        "yaw reference ψd(t): constant, rate or tanh_turn (ψd = ψ0 − π(1 + tanh(gain (t − time))))")
    yaw0: float = key(0.0, "rad", REAL, "ψ0", "initial yaw of the reference")
    yaw_rate: float = key(0.0, "rad/s", REAL, "ψ̇d", "yaw rate of the 'rate' profile")
    yaw_turn_time: float = key(30.0, "s", REAL, "", "time of the 'tanh_turn' yaw turn")
    yaw_turn_gain: float = key(1.1 * math.pi, "1/s", REAL, "", "gain of the 'tanh_turn' yaw turn")


@dataclass(frozen=True)
class EnvelopeParams:
    """Trajectory envelope of Assumption 2; ``None`` = from the trajectory."""

    K_a12: float | None = key(None, "m/s²", _ENVELOPE, "Ka12", "bound on ‖(p̈d1, p̈d2)‖")
    K_a3: float | None = key(None, "m/s²", _ENVELOPE, "Ka3", "bound on |p̈d3|")
    K_j: float | None = key(None, "m/s³", _ENVELOPE, "Kj", "bound on ‖pd⁽³⁾‖")
    K_s: float | None = key(None, "m/s⁴", _ENVELOPE, "Ks", "bound on ‖pd⁽⁴⁾‖")
    K_omega: float | None = key(None, "rad/s", _ENVELOPE, "Kω", "bound on ‖ωr‖")
    K_omega_dot: float | None = key(None, "rad/s²", _ENVELOPE, "Kω̇", "bound on ‖ω̇r‖")


@dataclass(frozen=True)
class SimulationParams:
    """Initial state, disturbances, noise and flips of the in-process simulation."""

    duration: float = key(45.0, "s", POSITIVE, "", "scenario length")
    control_rate: float = key(100.0, "Hz", POSITIVE, "", "controller rate of the in-process simulation")
    physics_rate: float = key(1000.0, "Hz", POSITIVE, "",
        "RK4 rate of the dynamics (>= simulation.control_rate)")
    initial_position: tuple = key((0.0, 0.0, 5.0), "m", Vector(3), "p(0)", "initial position (world ENU)")
    initial_velocity: tuple = key((0.0, 0.0, 0.0), "m/s", Vector(3), "v(0)", "initial velocity (world)")
    initial_rpy_deg: tuple = key((-179.0, 0.0, 100.0), "deg", Vector(3), "",
        "initial roll, pitch, yaw (ZYX)")
    initial_angular_velocity: tuple = key((0.0, 0.0, 0.0), "rad/s", Vector(3), "ω(0)",
        "initial angular velocity (body)")
    force_disturbance: tuple = key((0.0, 0.0, 0.0), "N", Vector(3), "dp", "constant force (world)")
    torque_disturbance: tuple = key((0.0, 0.0, 0.0), "N m", Vector(3), "dϑ", "constant torque (body)")
    odom_latency: float = key(0.0, "s", Real(0.0, 1.0), "",
        "measurement latency: the controller gets the measurement taken this long before, stamped "
        "when taken (motion capture: 5–15 ms); a whole number of control periods when "
        "simulation.odom_rate is 0; sim_node: a whole number of its steps (1/odom_rate)")
    odom_rate: float = key(0.0, "Hz", Real(0.0, 10000.0), "",
        "measurement rate (motion capture: 100–360 Hz), independent of the control rate; 0: one "
        "measurement each control step, taken at it")
    rotor_lag: bool = key(True, "", Flag(), "", "apply the first-order rotor lag")
    noise: bool = key(True, "", Flag(), "", "add measurement noise to the odometry")
    position_noise: float = key(0.002, "m", NONNEGATIVE, "", "position noise (1σ)")
    attitude_noise: float = key(0.002, "rad", NONNEGATIVE, "", "attitude noise (1σ, rotation vector)")
    velocity_noise: float = key(0.01, "m/s", NONNEGATIVE, "", "velocity noise (1σ)")
    angular_velocity_noise: float = key(0.01, "rad/s", NONNEGATIVE, "", "body-rate noise (1σ)")
    seed: int = key(1, "", Integer(), "", "seed of the measurement noise")
    flip_times: tuple = key((), "s", Vector(None, NONNEGATIVE), "",
        "start times of the 360° flips of a scenario")
    flip_duration: float = key(1.5, "s", POSITIVE, "", "duration of a flip")
    flip_axis: str = key("roll", "", OneOf(("roll", "pitch")), "", "flip axis: roll or pitch")


@dataclass(frozen=True)
class PlantParams:
    """The simulated vehicle where it is not the controller's model: factors, aerodynamics, wind.

    The simulators fly this plant; the controller, the certifier and the tuner read only
    ``vehicle``. Every default leaves the plant the model (core/sim/plant.py)."""

    mass_factor: float = key(1.0, "", POSITIVE, "", "the plant's mass over vehicle.mass")
    inertia_factor: tuple = key((1.0, 1.0, 1.0), "", Vector(3, POSITIVE), "",
        "the plant's inertia diagonal over vehicle.inertia, per body axis")
    com_offset: tuple = key((0.0, 0.0, 0.0), "m", Vector(3), "",
        "the plant's centre of mass from the rotors' centre (body FLU): the thrust makes a torque")
    rotor_thrust_factor: tuple = key((1.0, 1.0, 1.0, 1.0), "", Vector(4, POSITIVE), "",
        "each rotor's thrust over its command (a thrust-coefficient error; limits as commanded)")
    yaw_coefficient_factor: tuple = key((1.0, 1.0, 1.0, 1.0), "", Vector(4, POSITIVE), "",
        "each rotor's torque-to-thrust ratio over vehicle.yaw_coefficients")
    arm_length_factor: float = key(1.0, "", POSITIVE, "", "the plant's arm over vehicle.arm_length")
    rotor_time_constant_factor: float = key(1.0, "", POSITIVE, "",
        "the plant's motor time constant over vehicle.rotor_time_constant")
    parasitic_drag: tuple = key((0.0, 0.0, 0.0), "N s²/m²", Vector(3, NONNEGATIVE), "",
        "parasitic drag per body axis: F = −c ⊙ ‖va‖ va, va the body-frame airspeed")
    rotor_drag: float = key(0.0, "N s/(m √N)", NONNEGATIVE, "",
        "rotor (induced) drag: F = −k (Σ √Ti) (va,x, va,y, 0), linear in the in-plane airspeed")
    wind: tuple = key((0.0, 0.0, 0.0), "m/s", Vector(3), "", "mean wind (world ENU)")
    gust_intensity: tuple = key((0.0, 0.0, 0.0), "m/s", Vector(3, NONNEGATIVE), "σ",
        "gust standard deviation per world axis (Dryden's first-order form)")
    gust_length: float = key(10.0, "m", POSITIVE, "L", "gust scale length: correlation time L / V")
    gust_seed: int = key(7, "", Integer(), "", "seed of the gust (its own stream, not the noise's)")
# fmt: on

_SECTIONS = {
    "controller": ControllerParams,
    "vehicle": VehicleParams,
    "trajectory": TrajectoryParams,
    "envelope": EnvelopeParams,
    "simulation": SimulationParams,
    "plant": PlantParams,
}  # in the order of SECTIONS


def keys_of(cls, prefix: str = "") -> tuple:
    """The :class:`Key` rows of a dataclass of :func:`key` fields, named ``prefix`` + field
    (the sections here; the controller node's ``SupervisorParams`` with no prefix)."""
    return tuple(Key(prefix + f.name, f.default, **f.metadata[_KEY]) for f in fields(cls))


TABLE = tuple(k for sec, cls in _SECTIONS.items() for k in keys_of(cls, sec + "."))
KEYS = {k.name: k for k in TABLE}
if len(KEYS) != len(TABLE):
    raise ValueError("a key is in TABLE twice")

REQUIRED_KEYS = tuple(k.name for k in TABLE if k.required)


_FIELDS = {sec: tuple(f.name for f in fields(cls)) for sec, cls in _SECTIONS.items()}

# An optional key (``Real(optional=True)``: ``controller.min_delay_margin``, ``envelope.*``)
# is None in the core, "unset": its default rule (the trajectory's own bound, latency +
# one control period). ROS has no None, so the nodes declare these keys with UNSET and read
# any negative value as unset (a negative bound or margin means nothing else); a parameter
# file reads the same way, so that ``ros2 param dump`` of a node gives a file every tool
# takes as the node does. No other key has a sentinel: a negative gain is refused.
UNSET = -1.0


def is_unset(key: str, value) -> bool:
    """True if ``value`` of ``key`` in a parameter file or a node means "unset" (the core's
    None): a negative number for an optional key (see :data:`UNSET`)."""
    k = KEYS.get(key)
    return k is not None and getattr(k.rule, "optional", False) and _is_number(value) and value < 0


@dataclass(frozen=True)
class Config:
    controller: ControllerParams = field(default_factory=ControllerParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    trajectory: TrajectoryParams = field(default_factory=TrajectoryParams)
    envelope: EnvelopeParams = field(default_factory=EnvelopeParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    plant: PlantParams = field(default_factory=PlantParams)
    name: str = "default"

    def with_(self, **sections) -> Config:
        """A copy with some fields of some sections replaced: ``cfg.with_(controller={'k_p': 1.0})``."""
        out = self
        for sec, values in sections.items():
            if isinstance(values, dict):
                checked = {}
                for k, v in values.items():
                    key = KEYS.get(f"{sec}.{k}")
                    if key is None:
                        raise _unknown_key(f"{sec}.{k}", v)
                    checked[k] = (
                        None if (v is None and getattr(key.rule, "optional", False)) else key.coerce(v)
                    )
                out = replace(out, **{sec: replace(getattr(out, sec), **checked)})
            else:
                out = replace(out, **{sec: values})
        validate(out)
        return out


# Names rclpy declares on every node (and its QoS overrides): node-level, not the core's.
ROS_PARAMETER_NAMES = ("use_sim_time", "start_type_description_service")
_ROS_PREFIXES = ("qos_overrides",)
# First parts of node-level names that load_config has always ignored.
_NODE_LEVEL = ("use_sim_time", "allow_uncertified", "node", "topics")


def validate(cfg: Config) -> None:
    """Check every key's own rule (TABLE), then the rules that span keys; raise
    :class:`ConfigError` on the first break."""
    for key in TABLE:
        key.check(getattr(getattr(cfg, key.section), key.field))
    c = cfg.controller
    if not c.M_v > c.M_p:
        raise ConfigError("controller.M_v", c.M_v, f"must be > controller.M_p = {c.M_p} (22a)")
    if c.attitude_integral in ("rate_mrp", "mrp") and not c.c_eps > 0.0:
        raise ConfigError(
            "controller.c_eps", c.c_eps, "must be > 0 when attitude_integral is 'rate_mrp' or 'mrp'"
        )
    s = cfg.simulation
    if s.physics_rate < s.control_rate:
        raise ConfigError(
            "simulation.physics_rate",
            s.physics_rate,
            f"must be >= simulation.control_rate = {s.control_rate}",
        )
    periods = s.odom_latency * s.control_rate
    if s.odom_rate == 0.0 and abs(periods - round(periods)) > 1e-6:
        raise ConfigError(
            "simulation.odom_latency",
            s.odom_latency,
            f"must be a whole number of control periods (1/simulation.control_rate = {1 / s.control_rate:g} s)"
            " when simulation.odom_rate is 0 (with a rig rate, any latency >= 0)",
        )
    pl = cfg.plant
    drag = pl.rotor_drag > 0 or any(c > 0 for c in pl.parasitic_drag)
    if not drag:
        for name in ("wind", "gust_intensity"):
            value = getattr(pl, name)
            if any(w != 0 for w in value):
                raise ConfigError(
                    f"plant.{name}",
                    value,
                    "acts only through drag: give plant.parasitic_drag or plant.rotor_drag > 0",
                )


# The rules of validate that span keys, for docs/parameters.md.
CROSS_KEY_RULES = (
    "`controller.M_v` > `controller.M_p` (22a)",
    "`controller.c_eps` > 0 when `controller.attitude_integral` is `rate_mrp` or `mrp`",
    "`simulation.physics_rate` >= `simulation.control_rate`",
    "`simulation.odom_latency` a whole number of control periods when `simulation.odom_rate` is 0",
    "`plant.wind` and `plant.gust_intensity` zero unless `plant.parasitic_drag` or `plant.rotor_drag` > 0",
)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _names(names, none: str = "none") -> str:
    """``a, b, c`` (sorted), or ``none`` for no names: a reason never ends in ``[]``."""
    return ", ".join(sorted(names)) or none


def _did_you_mean(name: str, names) -> str:
    """``did you mean 'k_p'? `` when one name of ``names`` is closer to ``name`` than any
    other (``k_q`` is as close to ``k_p`` as to ``k_v``: no guess), else ''."""

    def ratio(other: str) -> float:
        return difflib.SequenceMatcher(None, name, other).ratio()

    close = sorted((n for n in names if ratio(n) >= 0.6), key=ratio, reverse=True)
    if close and (len(close) == 1 or ratio(close[0]) > ratio(close[1])):
        return f"did you mean '{close[0]}'? "
    return ""


def _unknown_key(key: str, value) -> ConfigError:
    """The error of a dotted name that is no config key: no such section, or no such key
    in its section; one line that lists what is known and the likeliest name meant."""
    sec, _, rest = key.partition(".")
    if sec not in SECTIONS:
        return ConfigError(
            key,
            value,
            f"unknown key: no section '{sec}' ({_did_you_mean(sec, SECTIONS)}sections: {_names(SECTIONS)})",
        )
    head = rest.partition(".")[0]
    if f"{sec}.{head}" in KEYS and head != rest:
        return ConfigError(key, value, f"unknown key: '{sec}.{head}' is a value, not a mapping")
    return ConfigError(
        key,
        value,
        f"unknown key in section '{sec}' ({_did_you_mean(rest, _FIELDS[sec])}known: {_names(_FIELDS[sec])})",
    )


def check_keys(flat: dict, node_names=None, where: str = "", own=()) -> None:
    """The rules on the names of a parameter set, shared by :func:`load_config` and the
    nodes (``ros/params.py``): no unknown section, no unknown key in a section, every
    key of :data:`REQUIRED_KEYS` present. ``flat`` maps dotted names to values.

    Undotted names are node-level parameters, not config keys: with ``node_names``
    None (a file read without a node, as ``certify`` does) any is allowed; otherwise
    each must be in ``node_names`` (the node's own and the other nodes' of the package)
    or rclpy's. ``where`` names the node and ``own`` lists its own parameters, for the
    reason of a refusal. Raises :class:`ConfigError` on the first break; its reason is
    one line that says what is known (or that nothing is).
    """
    for key, value in flat.items():
        parts = key.split(".")
        if parts[0] in _ROS_PREFIXES or key in ROS_PARAMETER_NAMES:
            continue
        if len(parts) == 1:
            if node_names is None or key in node_names:
                continue
            node = where or "the node"
            rclpy = _names(ROS_PARAMETER_NAMES + tuple(p + ".*" for p in _ROS_PREFIXES))
            raise ConfigError(
                key,
                value,
                f"unknown parameter: not a parameter of {node} ({_did_you_mean(key, set(own) | set(node_names))}"
                f"its own: {_names(own)}; rclpy's: {rclpy}) nor a config key (section.key,"
                f" sections: {_names(SECTIONS)})",
            )
        if parts[0] not in SECTIONS and node_names is None and parts[0] in _NODE_LEVEL:
            continue
        if key not in KEYS:
            raise _unknown_key(key, value)
    for key in REQUIRED_KEYS:
        if key not in flat:
            raise ConfigError(key, None, "missing: this key is required")


def config_from_dict(params: dict, name: str = "config") -> Config:
    """Build a :class:`Config` from ``ros__parameters`` content (nested or dotted keys)."""
    flat = _flatten(params)
    check_keys(flat)
    sections: dict[str, dict] = {s: {} for s in SECTIONS}
    for key, value in flat.items():
        k = KEYS.get(key)
        if k is None:
            continue  # node-level parameters, not the core's (check_keys let them pass)
        value = k.coerce(value)  # the type, finite, the magnitude: for a sentinel too
        # an optional key's negative value is unset (UNSET), as the nodes read it
        sections[k.section][k.field] = None if is_unset(key, value) else value
    cfg = Config(**{sec: _SECTIONS[sec](**vals) for sec, vals in sections.items()}, name=name)
    validate(cfg)
    return cfg


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, read as rcl reads a parameter file: a number with an
    exponent is a float with or without a dot or an exponent sign (``1e300``,
    ``1.0e300``; YAML 1.1, PyYAML's default, makes both strings), and a key repeated in
    one mapping is an error (PyYAML keeps the last silently), see :func:`read_params_file`."""


_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in rs if tag != "tag:yaml.org,2002:float"]
    for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                  |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _dotted(path: tuple) -> str:
    if len(path) >= 2 and path[1] == "ros__parameters":
        path = path[2:] or path
    return ".".join(str(p) for p in path)


def _check_duplicates(loader, node, path: tuple, where: str) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(loader.construct_object(k, deep=True))
            if key in seen:
                value = loader.construct_object(v, deep=True)
                raise ConfigError(
                    _dotted(path + (key,)),
                    value,
                    f"duplicate key (lines {seen[key] + 1} and {k.start_mark.line + 1};"
                    " YAML readers keep the last silently): give each key once",
                    where,
                )
            seen[key] = k.start_mark.line
            _check_duplicates(loader, v, path + (key,), where)
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_duplicates(loader, item, path, where)


def _yaml_problem(e: yaml.YAMLError) -> str:
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    what = getattr(e, "problem", None) or str(e).splitlines()[0]
    return f"{what} at line {mark.line + 1}, column {mark.column + 1}" if mark else what


# The largest parameter file any reader takes, in bytes. The largest shipped config
# (config/vehicles/crazyflie_2_1.yaml) has 6710 bytes and a ``ros2 param dump`` of a
# controller_node about 4 kB: 256 KiB is 39 times the largest, room for any hand-written
# or dumped config (12 000 flip times), while PyYAML's safe loader, the duplicate check
# included, takes about 8 s and 60 MB of memory per MB of a long list (read_params_file
# of paper_experiment.yaml padded with one list: 0.84 MB in 7.8 s, 74 MB maxrss; 3.4 MB
# in 25.7 s, 209 MB; on the shared 2-core development machine), so that a 100 MB file
# kept a node or certify busy for minutes before it said anything. Checked before reading.
MAX_PARAMS_FILE_BYTES = 256 * 1024


def _read_bounded(path: Path) -> bytes:
    """The bytes of ``path``, refused before reading when larger than
    :data:`MAX_PARAMS_FILE_BYTES` (a pipe or device, whose size is unknown until read,
    is read up to one byte past the bound)."""
    bound = MAX_PARAMS_FILE_BYTES
    with path.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > bound:
            raise ConfigError(
                "<file>",
                str(path),
                f"is {size} bytes, larger than a parameter file may be ({bound} bytes): not read",
            )
        data = f.read(bound + 1)
    if len(data) > bound:
        raise ConfigError(
            "<file>",
            str(path),
            f"is more than {bound} bytes, larger than a parameter file may be ({bound} bytes): not read",
        )
    return data


def read_params_file(path) -> dict:
    """The content of a ROS 2 parameter file, read with the rules every reader of it
    shares (``load_config`` and the nodes before rcl parses the file): at most
    :data:`MAX_PARAMS_FILE_BYTES` (checked before reading), readable UTF-8 text, valid
    YAML (one line naming the problem and its place), not empty, no key given twice, a
    mapping of node names. Raises :class:`ConfigError`."""
    path = Path(path)
    try:
        text = _read_bounded(path).decode("utf-8")
    except OSError as e:
        raise ConfigError("<file>", str(path), f"cannot be read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError("<file>", str(path), "is not UTF-8 text") from None
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ConfigError(
                "<file>",
                str(path),
                "is empty: a parameter file needs "
                "'/**: ros__parameters: {controller: ..., vehicle: ..., trajectory: ...}'",
            )
        _check_duplicates(loader, node, (), str(path))
        doc = loader.construct_document(node)
    except yaml.YAMLError as e:
        raise ConfigError("<file>", str(path), f"is not valid YAML: {_yaml_problem(e)}") from None
    finally:
        loader.dispose()
    if not isinstance(doc, dict) or not doc:
        raise ConfigError("<file>", str(path), "must map a node name to 'ros__parameters'")
    return doc


def load_config(path, node: str | None = None) -> Config:
    """Load a ROS 2 parameter file into a validated :class:`Config`."""
    path = Path(path)
    doc = read_params_file(path)
    try:
        return _config_from_doc(doc, node, path.stem)
    except ConfigError as e:
        raise ConfigError(e.key, e.value, e.rule, path) from None


def _config_from_doc(doc: dict, node: str | None, name: str) -> Config:
    return config_from_dict(ros_parameters(doc, node), name=name)


def ros_parameters(doc: dict, node: str | None = None) -> dict:
    """The ``ros__parameters`` mapping of a parameter file's content (:func:`read_params_file`):
    of ``node``, or the ``/**`` entry, or the first; ConfigError when there is none."""
    keys = [node] if node else ["/**"] + [k for k in doc if k != "/**"]
    entry = None
    for k in keys:
        if k in doc:
            entry = doc[k]
            break
    if not isinstance(entry, dict) or "ros__parameters" not in entry:
        raise ConfigError(
            f"{keys[0]}.ros__parameters", None, "missing: the file must be a ROS 2 parameter file"
        )
    params = entry["ros__parameters"]
    if not isinstance(params, dict):
        raise ConfigError("ros__parameters", params, "must be a mapping")
    return params


def parameter_items(cfg: Config | None = None):
    """``(dotted_name, value, description)`` for every key of ``cfg`` (defaults if None)."""
    cfg = Config() if cfg is None else cfg
    for k in TABLE:
        yield k.name, getattr(getattr(cfg, k.section), k.field), k.description


def params_file_text(cfg: Config, comment: str = "") -> str:
    """``cfg`` as a ROS 2 parameter file (every key that is set, nested by section) that
    :func:`load_config` reads back into an equal config; ``comment`` heads it."""
    params: dict = {}
    for name, value, _ in parameter_items(cfg):
        if value is None:
            continue
        section, field_name = name.split(".", 1)
        params.setdefault(section, {})[field_name] = list(value) if isinstance(value, tuple) else value
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + yaml.safe_dump({"/**": {"ros__parameters": params}}, sort_keys=False, allow_unicode=True)


def positive_keys() -> set:
    """Keys that must be > 0 (scalars) or have every element > 0 (vectors)."""
    return {k.name for k in TABLE if POSITIVE in (k.rule, getattr(k.rule, "element", None))}


def choices(key: str):
    """The options of a string key, None for any other."""
    rule = KEYS[key].rule if key in KEYS else None
    return rule.options if isinstance(rule, OneOf) else None


# ---------------------------------------------------------------------------
# docs/parameters.md
# ---------------------------------------------------------------------------
# (not ``python3 -m quad_mrp_control.core.config``: the package imports this module first,
# and runpy warns of running it twice)
MARKDOWN_COMMAND = (
    "python3 -c 'import quad_mrp_control.core.config as c; print(c.markdown(), end=\"\")'"
    " > docs/parameters.md"
)


def _format_default(v) -> str:
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        s = f"{v:.10g}"
        return s if any(ch in s for ch in ".en") else s + ".0"  # 6.0: a double, as ROS reads it
    if isinstance(v, tuple):
        return "[" + ", ".join(_format_default(x) for x in v) + "]"
    return str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown() -> str:
    """The reference table of every key (docs/parameters.md), generated from :data:`TABLE`."""
    lines = [
        "# Configuration keys",
        "",
        f"Generated from `TABLE` in `quad_mrp_control/core/config.py` by `{MARKDOWN_COMMAND}`;",
        "edit the table, not this file (a test compares the two).",
        "",
        "The keys are the dotted ROS 2 parameter names of `config/*.yaml`",
        "(`/**: ros__parameters: {controller: {k_p: 0.75}}` is `controller.k_p`).",
        f"Every number is finite and at most {MAX_MAGNITUDE:g} in magnitude;",
        "units are SI, angles ending in `_deg` are degrees.",
        "Keys marked **required** must be in every parameter file; the others take the default.",
        f"An optional key (default `unset`) is unset by a negative number ({UNSET}, as the nodes",
        "declare it and `ros2 param dump` writes it). A file is read for `/**`, or for its first",
        "node (a dump's `/controller_node`), and is at most"
        f" {MAX_PARAMS_FILE_BYTES} bytes ({MAX_PARAMS_FILE_BYTES // 1024} KiB).",
        "",
        "Rules across keys:",
        "",
    ]
    lines += [f"- {r}" for r in CROSS_KEY_RULES]
    for sec, doc in SECTIONS.items():
        lines += ["", f"## {sec}", "", doc.replace("``", "`"), ""]
        lines += markdown_rows(k for k in TABLE if k.section == sec)
    from .supervisor import SUPERVISOR_KEYS, SupervisorParams  # it reads this module's rules

    lines += [
        "",
        "## controller_node: safety parameters",
        "",
        " ".join((SupervisorParams.__doc__ or "").split()).replace("``", "`"),
        "",
    ]
    lines += markdown_rows(SUPERVISOR_KEYS)
    return "\n".join(lines) + "\n"


def markdown_rows(keys) -> list:
    """The lines of a markdown table of ``keys``: key, symbol, default, unit, rule, doc."""
    lines = ["| key | symbol | default | unit | rule | doc |", "|---|---|---|---|---|---|"]
    for k in keys:
        rule = f"**required**; {k.rule.text}" if k.required else k.rule.text
        lines.append(
            "| "
            + " | ".join(
                _cell(c)
                for c in (f"`{k.name}`", k.symbol, f"`{_format_default(k.default)}`", k.unit, rule, k.doc)
            )
            + " |"
        )
    return lines
