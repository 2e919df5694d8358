"""One loader for the YAML files in ``config/``.

The files are ROS 2 parameter files (``node_name: ros__parameters: ...``)
so that the nodes read the same files; nested keys are the dotted parameter
names (``controller.k_p``). The loader takes the ``/**`` entry (or the one
named by ``node``), validates every value and raises one :class:`ConfigError`
that names the key, the value and the rule. Units are SI; angles in the
``simulation`` section that end in ``_deg`` are degrees.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from .attitude import ATTITUDE_INTEGRALS
from .saturation import FAMILIES


class ConfigError(ValueError):
    """A bad configuration value: names the key, the value and the rule."""

    def __init__(self, key: str, value, rule: str, path=None):
        self.key, self.value, self.rule = key, value, rule
        self.path = None if path is None else str(path)      # the file, when one was read
        where = f" [in {self.path}]" if self.path and key != "<file>" else ""
        super().__init__(f"config key '{key}' = {value!r}: {rule}{where}")


TRAJECTORY_TYPES = ("paper", "hover", "lissajous")
YAW_PROFILES = ("constant", "rate", "tanh_turn")


@dataclass(frozen=True)
class ControllerParams:
    """Gains, levels and options of the control law (Table 1 names)."""

    saturation: str = "tanh"
    k_p: float = 0.75
    k_v: float = 6.0
    k_zeta: float = 0.5
    k_theta: float = 12.0
    k_omega: float = 0.05
    k_eps: float = 0.001
    M_p: float = 1.0
    M_v: float = 4.0
    M_zeta: float = 1.5
    M_theta: float = 0.3
    M_omega: float = 0.05
    M_eps: float = 0.02
    delta: float = 0.06            # hysteresis of the hybrid MRP jump
    alpha_l: float = 0.5           # lifting threshold of the memory quaternion
    b_Mp: float = 0.02             # bound on the attitude interconnection term Γ, m/s²
    d_Mtheta: float = 0.017        # bound on ‖dϑ‖∞, N m
    yaw_rate: str = "exact"        # 'exact' twist of Rs, or 'paper' (ωd3 = ωr3)
    attitude_integral: str = "rate"  # 'rate' (paper) or 'rate_mrp' (remedy)
    c_eps: float = 0.0             # MRP weight of the 'rate_mrp' integral, rad/s
    lambda_ddot: str = "printed"   # Λü: 'printed' (paper's figures) or 'complete'


@dataclass(frozen=True)
class VehicleParams:
    mass: float = 0.46
    inertia: tuple = (2.24e-3, 2.90e-3, 5.30e-3)   # diag(J), kg m²
    gravity: float = 9.81
    arm_length: float = 0.1                        # L, m
    yaw_coefficients: tuple = (0.02, 0.02, 0.02, 0.02)   # ci, m
    rotor_thrust_max: tuple = (4.0, 4.0, 4.0, 4.0)      # Ti,max, N
    thrust_max: float = 10.0                       # actuator limit Tmax, N
    torque_max: tuple = (0.6, 0.6, 0.8)            # actuator limits, N m
    rotor_time_constant: float = 0.01              # first-order rotor lag, s


@dataclass(frozen=True)
class TrajectoryParams:
    type: str = "paper"
    # paper: pd = (r cos ft, r sin ft, z̄ - r cos ft)
    frequency: float = 2.0 * math.pi / 15.0        # f, rad/s
    radius: float = 1.0
    z_bar: float = 4.5
    # hover
    position: tuple = (0.0, 0.0, 1.0)
    # lissajous: pd = center + A ⊙ sin(ω t + φ)
    center: tuple = (0.0, 0.0, 1.5)
    amplitude: tuple = (1.0, 1.0, 0.0)
    angular_frequency: tuple = (0.5, 0.5, 0.5)
    phase: tuple = (math.pi / 2.0, 0.0, 0.0)
    # yaw ψd(t)
    yaw_profile: str = "constant"
    yaw0: float = 0.0                              # rad
    yaw_rate: float = 0.0                          # rad/s ('rate')
    yaw_turn_time: float = 30.0                    # s ('tanh_turn')
    yaw_turn_gain: float = 1.1 * math.pi           # 1/s ('tanh_turn')


@dataclass(frozen=True)
class EnvelopeParams:
    """Trajectory envelope of Assumption 2; ``None`` = from the trajectory."""

    K_a12: float | None = None
    K_a3: float | None = None
    K_j: float | None = None
    K_s: float | None = None
    K_omega: float | None = None
    K_omega_dot: float | None = None


@dataclass(frozen=True)
class SimulationParams:
    duration: float = 45.0
    control_rate: float = 100.0                     # Hz
    physics_rate: float = 1000.0                    # Hz, RK4 substeps
    initial_position: tuple = (0.0, 0.0, 5.0)
    initial_velocity: tuple = (0.0, 0.0, 0.0)
    initial_rpy_deg: tuple = (-179.0, 0.0, 100.0)   # roll, pitch, yaw (ZYX)
    initial_angular_velocity: tuple = (0.0, 0.0, 0.0)
    force_disturbance: tuple = (0.0, 0.0, 0.0)      # dp, N (world)
    torque_disturbance: tuple = (0.0, 0.0, 0.0)     # dϑ, N m (body)
    rotor_lag: bool = True
    noise: bool = True
    position_noise: float = 0.002                   # m, 1σ
    attitude_noise: float = 0.002                   # rad, 1σ (rotation vector)
    velocity_noise: float = 0.01                    # m/s, 1σ
    angular_velocity_noise: float = 0.01            # rad/s, 1σ
    seed: int = 1
    flip_times: tuple = ()                          # s
    flip_duration: float = 1.5                      # s
    flip_axis: str = "roll"


@dataclass(frozen=True)
class Config:
    controller: ControllerParams = field(default_factory=ControllerParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    trajectory: TrajectoryParams = field(default_factory=TrajectoryParams)
    envelope: EnvelopeParams = field(default_factory=EnvelopeParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    name: str = "default"

    def with_(self, **sections) -> "Config":
        """A copy with some fields of some sections replaced: ``cfg.with_(controller={'k_p': 1.0})``."""
        out = self
        for sec, values in sections.items():
            if isinstance(values, dict):
                cls = _SECTIONS[sec]
                checked = {}
                for k, v in values.items():
                    if k not in cls.__dataclass_fields__:
                        raise ConfigError(f"{sec}.{k}", v, f"unknown key in section '{sec}'")
                    d = 0.0 if sec == "envelope" else getattr(cls(), k)
                    checked[k] = None if (sec == "envelope" and v is None) else _coerce(f"{sec}.{k}", d, v)
                out = replace(out, **{sec: replace(getattr(out, sec), **checked)})
            else:
                out = replace(out, **{sec: values})
        validate(out)
        return out


_SECTIONS = {
    "controller": ControllerParams,
    "vehicle": VehicleParams,
    "trajectory": TrajectoryParams,
    "envelope": EnvelopeParams,
    "simulation": SimulationParams,
}

_VECTOR_LENGTHS = {
    "vehicle.inertia": 3, "vehicle.yaw_coefficients": 4, "vehicle.rotor_thrust_max": 4,
    "vehicle.torque_max": 3, "trajectory.position": 3, "trajectory.center": 3,
    "trajectory.amplitude": 3, "trajectory.angular_frequency": 3, "trajectory.phase": 3,
    "simulation.initial_position": 3, "simulation.initial_velocity": 3,
    "simulation.initial_rpy_deg": 3, "simulation.initial_angular_velocity": 3,
    "simulation.force_disturbance": 3, "simulation.torque_disturbance": 3,
}
_CHOICES = {
    "controller.saturation": FAMILIES,
    "controller.yaw_rate": ("exact", "paper"),
    "controller.attitude_integral": ATTITUDE_INTEGRALS,
    "controller.lambda_ddot": ("printed", "complete"),
    "trajectory.type": TRAJECTORY_TYPES,
    "trajectory.yaw_profile": YAW_PROFILES,
    "simulation.flip_axis": ("roll", "pitch"),
}
_POSITIVE = {
    "controller": ("k_p", "k_v", "k_zeta", "k_theta", "k_omega", "k_eps", "M_p", "M_v",
                   "M_zeta", "M_theta", "M_omega", "M_eps", "delta"),
    "vehicle": ("mass", "gravity", "arm_length", "thrust_max", "rotor_time_constant"),
    "simulation": ("duration", "control_rate", "physics_rate", "flip_duration"),
}
_NONNEGATIVE = {
    "controller": ("b_Mp", "d_Mtheta", "c_eps"),
    "simulation": ("position_noise", "attitude_noise", "velocity_noise", "angular_velocity_noise"),
}
REQUIRED_KEYS = tuple(
    [f"controller.{k}" for k in ("saturation", "k_p", "k_v", "k_zeta", "k_theta", "k_omega",
                                 "k_eps", "M_p", "M_v", "M_zeta", "M_theta", "M_omega",
                                 "M_eps", "delta")]
    + [f"vehicle.{k}" for k in ("mass", "inertia", "arm_length", "yaw_coefficients",
                                "rotor_thrust_max", "thrust_max", "torque_max")]
    + ["trajectory.type"])

_POSITIVE_VECTORS = ("vehicle.inertia", "vehicle.yaw_coefficients", "vehicle.rotor_thrust_max",
                     "vehicle.torque_max")


# No gain, level, limit, rate, time or length of a quadrotor is near 1e6 in SI units; a
# bigger finite value (1e300) is a typo, and the certifier's products and squares of
# such values leave the doubles (OverflowError). Integers (simulation.seed) are not bound.
MAX_MAGNITUDE = 1.0e6
_MAGNITUDE_RULE = f"must be at most {MAX_MAGNITUDE:g} in magnitude (not a physical value)"

# Names rclpy declares on every node (and its QoS overrides): node-level, not the core's.
ROS_PARAMETER_NAMES = ("use_sim_time", "start_type_description_service")
_ROS_PREFIXES = ("qos_overrides",)
# First parts of node-level names that load_config has always ignored.
_NODE_LEVEL = ("use_sim_time", "allow_uncertified", "node", "topics")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _coerce(key: str, default, value):
    """Check the type of one value against its default; return it coerced."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(key, value, "must be true or false")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(key, value, "must be a string")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(key, value, "must be an integer")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or not all(_is_number(v) for v in value):
            raise ConfigError(key, value, "must be a list of numbers")
        value = tuple(float(v) for v in value)
        n = _VECTOR_LENGTHS.get(key)
        if n is not None and len(value) != n:
            raise ConfigError(key, list(value), f"must have exactly {n} elements")
        if not all(math.isfinite(v) for v in value):
            raise ConfigError(key, list(value), "must be finite")
        if not all(abs(v) <= MAX_MAGNITUDE for v in value):
            raise ConfigError(key, list(value), _MAGNITUDE_RULE)
        return value
    # float or Optional[float]
    if not _is_number(value):
        raise ConfigError(key, value, "must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(key, value, "must be finite")
    if abs(value) > MAX_MAGNITUDE:
        raise ConfigError(key, value, _MAGNITUDE_RULE)
    return value


def validate(cfg: Config) -> None:
    """Check the rules that span values; raise :class:`ConfigError` on the first break."""
    for key, choices in _CHOICES.items():
        sec, name = key.split(".")
        v = getattr(getattr(cfg, sec), name)
        if v not in choices:
            raise ConfigError(key, v, f"must be one of {list(choices)}")
    for sec, names in _POSITIVE.items():
        for name in names:
            v = getattr(getattr(cfg, sec), name)
            if not (v > 0.0):
                raise ConfigError(f"{sec}.{name}", v, "must be > 0")
    for sec, names in _NONNEGATIVE.items():
        for name in names:
            v = getattr(getattr(cfg, sec), name)
            if not (v >= 0.0):
                raise ConfigError(f"{sec}.{name}", v, "must be >= 0")
    for key in _POSITIVE_VECTORS:
        sec, name = key.split(".")
        v = getattr(getattr(cfg, sec), name)
        if not all(x > 0.0 for x in v):
            raise ConfigError(key, list(v), "every element must be > 0")
    for name in EnvelopeParams.__dataclass_fields__:
        v = getattr(cfg.envelope, name)
        if v is not None and not v >= 0.0:
            raise ConfigError(f"envelope.{name}", v, "must be >= 0")
    c = cfg.controller
    if not c.M_v > c.M_p:
        raise ConfigError("controller.M_v", c.M_v, f"must be > controller.M_p = {c.M_p} (22a)")
    if not 0.0 < c.alpha_l < 1.0:
        raise ConfigError("controller.alpha_l", c.alpha_l, "must be in (0, 1)")
    if c.attitude_integral in ("rate_mrp", "mrp") and not c.c_eps > 0.0:
        raise ConfigError("controller.c_eps", c.c_eps, "must be > 0 when attitude_integral is 'rate_mrp' or 'mrp'")
    s = cfg.simulation
    if s.physics_rate < s.control_rate:
        raise ConfigError("simulation.physics_rate", s.physics_rate,
                          f"must be >= simulation.control_rate = {s.control_rate}")
    if not all(t >= 0.0 for t in s.flip_times):
        raise ConfigError("simulation.flip_times", list(s.flip_times), "times must be >= 0")


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def check_keys(flat: dict, node_names=None, where: str = "") -> None:
    """The rules on the names of a parameter set, shared by :func:`load_config` and the
    nodes (``ros/params.py``): no unknown section, no unknown key in a section, every
    key of :data:`REQUIRED_KEYS` present. ``flat`` maps dotted names to values.

    Undotted names are node-level parameters, not config keys: with ``node_names``
    None (a file read without a node, as ``certify`` does) any is allowed; otherwise
    each must be in ``node_names`` (the node's own and the other nodes' of the package)
    or rclpy's. Raises :class:`ConfigError` on the first break.
    """
    for key, value in flat.items():
        parts = key.split(".")
        if parts[0] in _ROS_PREFIXES or key in ROS_PARAMETER_NAMES:
            continue
        if len(parts) == 1:
            if node_names is None or key in node_names:
                continue
            raise ConfigError(key, value, f"unknown parameter: not a config key (sections: {list(_SECTIONS)})"
                              f" nor a parameter of {where or 'the node'}")
        if parts[0] not in _SECTIONS:
            if node_names is None and parts[0] in _NODE_LEVEL:
                continue
            raise ConfigError(key, value, f"unknown key: no section '{parts[0]}' (sections: {list(_SECTIONS)})")
        fields = _SECTIONS[parts[0]].__dataclass_fields__
        if len(parts) != 2 or parts[1] not in fields:
            raise ConfigError(key, value, f"unknown key in section '{parts[0]}' (known: {sorted(fields)})")
    for key in REQUIRED_KEYS:
        if key not in flat:
            raise ConfigError(key, None, "missing: this key is required")


def config_from_dict(params: dict, name: str = "config") -> Config:
    """Build a :class:`Config` from ``ros__parameters`` content (nested or dotted keys)."""
    flat = _flatten(params)
    check_keys(flat)
    sections: dict[str, dict] = {s: {} for s in _SECTIONS}
    for key, value in flat.items():
        parts = key.split(".")
        if len(parts) != 2 or parts[0] not in _SECTIONS:
            continue   # node-level parameters, not the core's (check_keys let them pass)
        sec, fname = parts
        d = 0.0 if sec == "envelope" else getattr(_SECTIONS[sec](), fname)
        sections[sec][fname] = _coerce(key, d, value)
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
    for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                  |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _dotted(path: tuple) -> str:
    if len(path) >= 2 and path[1] == "ros__parameters":
        path = path[2:] or path
    return ".".join(str(p) for p in path)


def _check_duplicates(loader, node, path: tuple, where: str) -> None:
    if isinstance(node, yaml.MappingNode):
        seen = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(loader.construct_object(k, deep=True))
            if key in seen:
                value = loader.construct_object(v, deep=True)
                raise ConfigError(_dotted(path + (key,)), value,
                                  f"duplicate key (lines {seen[key] + 1} and {k.start_mark.line + 1};"
                                  " YAML readers keep the last silently): give each key once", where)
            seen[key] = k.start_mark.line
            _check_duplicates(loader, v, path + (key,), where)
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_duplicates(loader, item, path, where)


def _yaml_problem(e: yaml.YAMLError) -> str:
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    what = getattr(e, "problem", None) or str(e).splitlines()[0]
    return f"{what} at line {mark.line + 1}, column {mark.column + 1}" if mark else what


def read_params_file(path) -> dict:
    """The content of a ROS 2 parameter file, read with the rules every reader of it
    shares (``load_config`` and the nodes before rcl parses the file): readable UTF-8
    text, valid YAML (one line naming the problem and its place), not empty, no key
    given twice, a mapping of node names. Raises :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError("<file>", str(path), f"cannot be read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError("<file>", str(path), "is not UTF-8 text") from None
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise ConfigError("<file>", str(path), "is empty: a parameter file needs "
                              "'/**: ros__parameters: {controller: ..., vehicle: ..., trajectory: ...}'")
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
    keys = [node] if node else ["/**"] + [k for k in doc if k != "/**"]
    entry = None
    for k in keys:
        if k in doc:
            entry = doc[k]
            break
    if not isinstance(entry, dict) or "ros__parameters" not in entry:
        raise ConfigError(f"{keys[0]}.ros__parameters", None, "missing: the file must be a ROS 2 parameter file")
    params = entry["ros__parameters"]
    if not isinstance(params, dict):
        raise ConfigError("ros__parameters", params, "must be a mapping")
    return config_from_dict(params, name=name)


# One line per key, for ROS parameter descriptors and ``--help`` texts.
PARAMETER_DOCS = {
    "controller.saturation": "saturation family of every σ: tanh (paper) | algebraic | arctan",
    "controller.k_p": "kp, position gain of σp(kp p̃), 1/s",
    "controller.k_v": "kv, velocity gain of σv(kv z2), 1/s",
    "controller.k_zeta": "kζ, gain of the position integral σζ(kζ ζ), 1/s",
    "controller.k_theta": "kϑ, MRP attitude gain of σϑ(kϑ ϑ̃), N m",
    "controller.k_omega": "kω, rate gain of σω(kω ω̃), N m s",
    "controller.k_eps": "kϵ, gain of the attitude integral σϵ(kϵ ϵ̃)",
    "controller.M_p": "Mp, level of σp, m/s",
    "controller.M_v": "Mv, level of σv, m/s² (> Mp, (22a))",
    "controller.M_zeta": "Mζ, level of σζ, m/s²",
    "controller.M_theta": "Mϑ, level of σϑ, N m",
    "controller.M_omega": "Mω, level of σω, N m",
    "controller.M_eps": "Mϵ, level of σϵ, N m",
    "controller.delta": "δ, hysteresis of the hybrid MRP jump",
    "controller.alpha_l": "αl, lifting threshold of the memory quaternion, in (0, 1)",
    "controller.b_Mp": "bound on the attitude interconnection Γ used by (10), (22b), m/s²",
    "controller.d_Mtheta": "bound on the torque disturbance ‖dϑ‖∞, N m (< Mϵ)",
    "controller.yaw_rate": "ωd3: exact (twist of Rs) | paper (ωd3 = ωr3 as printed)",
    "controller.attitude_integral": "ϵ̃ law: rate (paper) | rate_mrp | mrp (remedies)",
    "controller.c_eps": "MRP weight of the rate_mrp / mrp integral, rad/s",
    "controller.lambda_ddot": "Λü of the certifier: printed (paper's figures) | complete",
    "vehicle.mass": "m, kg",
    "vehicle.inertia": "diag(J), kg m² (body FLU)",
    "vehicle.gravity": "g, m/s²",
    "vehicle.arm_length": "L, rotor arm of the allocation (9), m",
    "vehicle.yaw_coefficients": "ci, torque-to-thrust ratio of each rotor (9), m",
    "vehicle.rotor_thrust_max": "Ti,max, thrust limit of each rotor, N",
    "vehicle.thrust_max": "actuator limit on the total thrust, N (the certifier checks (40) against it)",
    "vehicle.torque_max": "actuator limits on the body torques, N m (the certifier checks (60) against them)",
    "vehicle.rotor_time_constant": "first-order rotor lag of the simulator, s",
    "trajectory.type": "reference: paper | hover | lissajous",
    "trajectory.frequency": "f of the paper trajectory, rad/s",
    "trajectory.radius": "r of the paper trajectory, m",
    "trajectory.z_bar": "z̄ of the paper trajectory, m",
    "trajectory.position": "hover position, m (world ENU)",
    "trajectory.center": "lissajous center, m (world ENU)",
    "trajectory.amplitude": "lissajous amplitude per axis, m",
    "trajectory.angular_frequency": "lissajous angular frequency per axis, rad/s",
    "trajectory.phase": "lissajous phase per axis, rad",
    "trajectory.yaw_profile": "ψd(t): constant | rate | tanh_turn",
    "trajectory.yaw0": "ψ0, rad",
    "trajectory.yaw_rate": "ψ̇d of the 'rate' profile, rad/s",
    "trajectory.yaw_turn_time": "time of the tanh yaw turn, s",
    "trajectory.yaw_turn_gain": "gain of the tanh yaw turn, 1/s",
    "envelope.K_a12": "Ka12, bound on ‖(p̈d1, p̈d2)‖, m/s² (negative: the trajectory's own)",
    "envelope.K_a3": "Ka3, bound on |p̈d3|, m/s² (negative: the trajectory's own)",
    "envelope.K_j": "Kj, bound on ‖pd⁽³⁾‖, m/s³ (negative: the trajectory's own)",
    "envelope.K_s": "Ks, bound on ‖pd⁽⁴⁾‖, m/s⁴ (negative: the trajectory's own)",
    "envelope.K_omega": "Kω, bound on ‖ωr‖, rad/s (negative: the trajectory's own)",
    "envelope.K_omega_dot": "Kω̇, bound on ‖ω̇r‖, rad/s² (negative: the trajectory's own)",
    "simulation.duration": "scenario length, s",
    "simulation.control_rate": "controller rate of the in-process simulation, Hz",
    "simulation.physics_rate": "RK4 rate of the dynamics, Hz",
    "simulation.initial_position": "p(0), m (world ENU)",
    "simulation.initial_velocity": "v(0), m/s (world)",
    "simulation.initial_rpy_deg": "initial roll, pitch, yaw (ZYX), degrees",
    "simulation.initial_angular_velocity": "ω(0), rad/s (body)",
    "simulation.force_disturbance": "dp, constant force, N (world)",
    "simulation.torque_disturbance": "dϑ, constant torque, N m (body)",
    "simulation.rotor_lag": "apply the first-order rotor lag",
    "simulation.noise": "add measurement noise to the odometry",
    "simulation.position_noise": "position noise, m (1σ)",
    "simulation.attitude_noise": "attitude noise, rad (1σ, rotation vector)",
    "simulation.velocity_noise": "velocity noise, m/s (1σ)",
    "simulation.angular_velocity_noise": "body-rate noise, rad/s (1σ)",
    "simulation.seed": "noise seed",
    "simulation.flip_times": "times of the 360° flips of a scenario, s",
    "simulation.flip_duration": "duration of a flip, s",
    "simulation.flip_axis": "flip axis: roll | pitch",
}


def parameter_items(cfg: Config | None = None):
    """``(dotted_name, value, description)`` for every key of ``cfg`` (defaults if None)."""
    cfg = Config() if cfg is None else cfg
    for sec, cls in _SECTIONS.items():
        obj = getattr(cfg, sec)
        for name in cls.__dataclass_fields__:
            key = f"{sec}.{name}"
            yield key, getattr(obj, name), PARAMETER_DOCS.get(key, "")


def positive_keys() -> set:
    """Keys that must be > 0 (scalars) or have every element > 0 (vectors)."""
    out = {f"{s}.{n}" for s, names in _POSITIVE.items() for n in names}
    return out | set(_POSITIVE_VECTORS)


def choices(key: str):
    return _CHOICES.get(key)
