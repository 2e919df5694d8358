"""Every key of the core :class:`Config` as a ROS 2 parameter, with descriptors.

The parameter names are the dotted config keys (``controller.k_p``), so the
files in ``config/`` load unchanged with ``--ros-args --params-file``. An
optional key (``envelope.*``, ``controller.min_delay_margin``) is declared with
the core's ``UNSET`` (-1.0) and any negative value of it is the core's ``None``
(the trajectory's own bound, the default margin rule): ``config.is_unset``, the
rule a parameter file is read by too.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter

from ..core.config import (
    KEYS,
    ROS_PARAMETER_NAMES,
    SECTIONS,
    UNSET,
    Config,
    ConfigError,
    Flag,
    Integer,
    Key,
    OneOf,
    PerAxis,
    Real,
    Vector,
    check_keys,
    config_from_dict,
)

_BIG = sys.float_info.max


_ROS_TYPES = {
    Real: ParameterType.PARAMETER_DOUBLE,
    Integer: ParameterType.PARAMETER_INTEGER,
    Flag: ParameterType.PARAMETER_BOOL,
    OneOf: ParameterType.PARAMETER_STRING,
    Vector: ParameterType.PARAMETER_DOUBLE_ARRAY,
    PerAxis: ParameterType.PARAMETER_DOUBLE,  # or a list of 3: declared with dynamic typing
}

_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "a bool",
    ParameterType.PARAMETER_INTEGER: "an integer",
    ParameterType.PARAMETER_DOUBLE: "a double (write 1.0, not 1)",
    ParameterType.PARAMETER_STRING: "a string",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "a list of doubles (write [1.0, 2.0])",
}


def descriptor(key: str | Key) -> ParameterDescriptor:
    """The ROS descriptor of a config key, from its row of the core's TABLE: the doc line
    (symbol, doc, unit) as description, its rule as ``additional_constraints`` and, for
    a bounded number, a ``floating_point_range`` / ``integer_range``.

    ROS ranges are closed: an open bound (``> 0``) is declared as the closed range
    [0, max] and the open end is said in ``additional_constraints``; the config rules
    (``config_from_values``) refuse the bound itself. A one-sided range ends at the
    largest double (or integer), not at MAX_MAGNITUDE, so that a huge value reaches
    the config rules and is refused with their message (they name the magnitude).
    An optional key (``envelope.*``, negative = the trajectory's own) has no range. A
    per-axis key (``controller.M_theta``: a double or 3) is of dynamic type, without range.
    """
    k = KEYS[key] if isinstance(key, str) else key
    rule = k.rule
    d = ParameterDescriptor(name=k.name, type=_ROS_TYPES[type(rule)], description=k.description)
    d.additional_constraints = rule.text
    if isinstance(rule, PerAxis):
        # a double or a list of 3 doubles: rclpy checks no type, the config rules do
        d.dynamic_typing = True
    elif isinstance(rule, Real) and rule.bounded and not rule.optional:
        lo = -_BIG if rule.lo is None else float(rule.lo)
        hi = _BIG if rule.hi is None else float(rule.hi)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif isinstance(rule, Integer) and rule.bounded:
        lo = -(2**63) if rule.lo is None else int(rule.lo)
        hi = 2**63 - 1 if rule.hi is None else int(rule.hi)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def _ros_default(k: Key):
    """The declared default: an optional key's None is the core's UNSET (-1.0)."""
    return UNSET if k.default is None else k.default


def declare(node, key: str | Key, default, desc: ParameterDescriptor):
    """Declare one parameter; a bad override becomes a :class:`ConfigError` naming it.

    Call it before the node registers any on-set-parameters callback: an empty
    default is set right after the declaration (see below). ``key``: a config key's
    name, or a :class:`Key` row (the Supervisor's parameters).
    """
    row = key if isinstance(key, Key) else KEYS.get(key)
    key = key.name if isinstance(key, Key) else key
    try:
        if isinstance(default, tuple) and not default:
            # rclpy infers no DOUBLE_ARRAY from [] (it takes an empty list for a byte
            # array), so declare the type, then give it the empty value unless an override
            # did: a declared parameter left NOT_SET makes ~/get_parameters answer nothing
            # for the whole request (``ros2 param dump`` prints {}).
            p = node.declare_parameter(key, Parameter.Type.DOUBLE_ARRAY, desc)
            if p.type_ != Parameter.Type.NOT_SET:
                return p
            empty = Parameter(key, Parameter.Type.DOUBLE_ARRAY, [])
            (result,) = node.set_parameters([empty])
            if not result.successful:
                raise ConfigError(key, [], f"refused at declaration ({result.reason})")
            return node.get_parameter(key)
        value = list(default) if isinstance(default, tuple) else default
        return node.declare_parameter(key, value, desc)
    except InvalidParameterTypeException:
        # the exception carries no value (rclpy 7.1): the bad value is the override's
        raise ConfigError(
            key, override_value(node, key), f"must be {_TYPE_NAMES.get(desc.type, 'of the declared type')}"
        ) from None
    except InvalidParameterValueException:
        # only a descriptor's range refuses a value here (no callback is registered yet):
        # say why by the key's own rule, as load_config would ("must be > 0")
        value = override_value(node, key)
        if row is not None:
            try:
                row.check(row.coerce(value))
            except ConfigError as e:
                raise ConfigError(key, e.value, e.rule) from None
        raise ConfigError(key, value, f"rejected ({desc.additional_constraints or 'out of range'})") from None


def _plain(v):
    if isinstance(v, (list, tuple)) or type(v).__name__ == "array":
        return list(v)
    return v


def overrides(node) -> dict:
    """``{name: value}`` of the node's parameter overrides: ``--params-file`` entries that
    match the node, ``-p`` arguments and the constructor's ``parameter_overrides``.

    rclpy 7.1 has no public accessor (``Node.__init__`` merges them into
    ``_parameter_overrides`` and the context keeps no parsed form), hence the attribute.
    """
    return {name: _plain(p.value) for name, p in getattr(node, "_parameter_overrides", {}).items()}


def override_value(node, key: str):
    return overrides(node).get(key)


def package_node_parameters() -> set:
    """The node-level parameter names of every node of the package: a ``/**`` entry
    reaches every node, so one node's name in it is no typo for another. Imported
    only when an override is not the node's own (the recorder's import is heavy)."""
    from sim_node.node import NODE_PARAMETERS as sim

    from ..core.supervisor import SUPERVISOR_KEYS
    from ..nodes.controller_node import NODE_PARAMETERS as controller
    from ..nodes.recorder_node import PARAMETERS as recorder
    from ..nodes.reference_node import NODE_PARAMETERS as reference

    return set(controller) | {k.name for k in SUPERVISOR_KEYS} | set(recorder) | set(reference) | set(sim)


def check_overrides(node) -> None:
    """The file's verdict at a node's start, by the core's rules (:func:`check_keys`):
    no unknown section or key, every required key given. The node's own parameters
    (declared before this is called) and the other nodes' are not config keys."""
    given = overrides(node)
    declared = [n for n in node.list_parameters([], 1).names if n not in ROS_PARAMETER_NAMES]
    own = {name for name in given if "." not in name and node.has_parameter(name)}
    if any("." not in name and name not in own for name in given):
        own |= package_node_parameters()
    check_keys(given, node_names=own, where=node.get_name(), own=declared)


def declare_config(node) -> Config:
    """Check the node's overrides (:func:`check_overrides`), declare every config key on
    ``node`` and return the validated :class:`Config`. Declare the node's own parameters
    first: an override that is neither one of them nor a config key is refused."""
    check_overrides(node)
    for k in KEYS.values():
        declare(node, k.name, _ros_default(k), descriptor(k))
    return config_from_node(node)


_PY_TYPE_NAMES = {bool: "a bool", int: "an integer", float: "a double (write 1.0, not 1)", str: "a string"}


def declare_own(node, name: str, default, description: str, read_only: bool = True):
    """Declare one of the node's own parameters (not a config key); an override of the
    wrong type (``-p lockstep_timeout:=0`` for a double) is a :class:`ConfigError` naming
    it instead of rclpy's exception."""
    try:
        return node.declare_parameter(
            name, default, ParameterDescriptor(description=description, read_only=read_only)
        )
    except InvalidParameterTypeException:
        raise ConfigError(
            name, override_value(node, name), f"must be {_PY_TYPE_NAMES.get(type(default), 'a list')}"
        ) from None


def declare_node(node, table: dict) -> Config:
    """The prologue of sim_node and reference_node: their own read-only parameters
    (``{name: (default, description)}``) and every config key; a bad value raises
    :class:`~quad_mrp_control.ros.run.StartupError` naming it."""
    from .run import StartupError

    try:
        for name, (default, text) in table.items():
            declare_own(node, name, default, text)
        return declare_config(node)
    except ConfigError as e:
        raise StartupError(f"parameter {e}") from None


def config_values(node) -> dict:
    """The node's current config parameter values as ``{dotted_key: value}``."""
    out = {}
    for key in KEYS:
        try:
            v = node.get_parameter(key).value
        except ParameterUninitializedException:
            continue
        out[key] = v
    return out


def config_from_values(values: dict, name: str = "ros_parameters") -> Config:
    """:class:`Config` from dotted values, read as a parameter file is
    (:func:`~quad_mrp_control.core.config.config_from_dict`: an optional key's negative
    value is unset)."""
    flat = {}
    for key, v in values.items():
        if isinstance(v, (list, tuple)) or type(v).__name__ == "array":
            v = [float(x) for x in v]
        flat[key] = v
    return config_from_dict(flat, name=name)


def config_from_node(node) -> Config:
    return config_from_values(config_values(node), name=node.get_name())


def changed_config(node, params) -> Config:
    """The config the node would have after ``params`` (a list of rclpy Parameters)."""
    values = config_values(node)
    for p in params:
        if is_config_key(p.name):
            values[p.name] = p.value
    return config_from_values(values, name=node.get_name())


def is_config_key(name: str) -> bool:
    return "." in name and name.split(".")[0] in SECTIONS
