"""Every key of the core :class:`Config` as a ROS 2 parameter, with descriptors.

The parameter names are the dotted config keys (``controller.k_p``), so the
files in ``config/`` load unchanged with ``--ros-args --params-file``. An
``envelope.*`` value below zero means "the configured trajectory's own
bound" (the core's ``None``).
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.parameter import Parameter

from ..core.config import (Config, ConfigError, check_keys, choices, config_from_dict, parameter_items,
                           positive_keys)

_BIG = sys.float_info.max


def _ros_type(default) -> int:
    if isinstance(default, bool):
        return ParameterType.PARAMETER_BOOL
    if isinstance(default, int):
        return ParameterType.PARAMETER_INTEGER
    if isinstance(default, float) or default is None:
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, str):
        return ParameterType.PARAMETER_STRING
    return ParameterType.PARAMETER_DOUBLE_ARRAY


_TYPE_NAMES = {ParameterType.PARAMETER_BOOL: "a bool", ParameterType.PARAMETER_INTEGER: "an integer",
               ParameterType.PARAMETER_DOUBLE: "a double (write 1.0, not 1)",
               ParameterType.PARAMETER_STRING: "a string",
               ParameterType.PARAMETER_DOUBLE_ARRAY: "a list of doubles (write [1.0, 2.0])"}


def descriptor(key: str, default, description: str) -> ParameterDescriptor:
    d = ParameterDescriptor(name=key, type=_ros_type(default), description=description)
    opts = choices(key)
    if opts:
        d.additional_constraints = "one of: " + ", ".join(opts)
    if key in positive_keys() and d.type == ParameterType.PARAMETER_DOUBLE:
        d.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=_BIG, step=0.0)]
        d.additional_constraints = "> 0"
    return d


def declare(node, key: str, default, desc: ParameterDescriptor):
    """Declare one parameter; a bad override becomes a :class:`ConfigError` naming it.

    Call it before the node registers any on-set-parameters callback: an empty
    default is set right after the declaration (see below).
    """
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
            result, = node.set_parameters([empty])
            if not result.successful:
                raise ConfigError(key, [], f"refused at declaration ({result.reason})")
            return node.get_parameter(key)
        value = list(default) if isinstance(default, tuple) else default
        return node.declare_parameter(key, value, desc)
    except InvalidParameterTypeException:
        # the exception carries no value (rclpy 7.1): the bad value is the override's
        raise ConfigError(key, override_value(node, key),
                          f"must be {_TYPE_NAMES.get(desc.type, 'of the declared type')}") from None
    except InvalidParameterValueException:
        raise ConfigError(key, override_value(node, key),
                          f"rejected ({desc.additional_constraints or 'out of range'})") from None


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
    from ..controller_node import NODE_PARAMETERS as controller
    from ..recorder_node import PARAMETERS as recorder
    from ..reference_node import NODE_PARAMETERS as reference
    from sim_node.node import NODE_PARAMETERS as sim
    return set(controller) | set(recorder) | set(reference) | set(sim)


def check_overrides(node) -> None:
    """The file's verdict at a node's start, by the core's rules (:func:`check_keys`):
    no unknown section or key, every required key given. The node's own parameters
    (declared before this is called) and the other nodes' are not config keys."""
    given = overrides(node)
    own = {name for name in given if "." not in name and node.has_parameter(name)}
    if any("." not in name and name not in own for name in given):
        own |= package_node_parameters()
    check_keys(given, node_names=own, where=node.get_name())


def declare_config(node) -> Config:
    """Check the node's overrides (:func:`check_overrides`), declare every config key on
    ``node`` and return the validated :class:`Config`. Declare the node's own parameters
    first: an override that is neither one of them nor a config key is refused."""
    check_overrides(node)
    for key, default, text in parameter_items():
        if key.startswith("envelope."):
            default = -1.0
        declare(node, key, default, descriptor(key, default, text))
    return config_from_node(node)


def declare_node(node, table: dict) -> Config:
    """The prologue of sim_node and reference_node: their own read-only parameters
    (``{name: (default, description)}``) and every config key; a bad value raises
    :class:`~quad_mrp_control.ros.run.StartupError` naming it."""
    from .run import StartupError
    for name, (default, text) in table.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=text, read_only=True))
    try:
        return declare_config(node)
    except ConfigError as e:
        raise StartupError(f"parameter {e}") from None


def config_values(node) -> dict:
    """The node's current config parameter values as ``{dotted_key: value}``."""
    out = {}
    for key, _, _ in parameter_items():
        try:
            v = node.get_parameter(key).value
        except ParameterUninitializedException:
            continue
        out[key] = v
    return out


def config_from_values(values: dict, name: str = "ros_parameters") -> Config:
    """:class:`Config` from dotted values (negative envelope bounds → the trajectory's own)."""
    flat = {}
    for key, v in values.items():
        if key.startswith("envelope.") and isinstance(v, (int, float)) and v < 0:
            continue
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
    return name.split(".")[0] in Config.__dataclass_fields__ and "." in name
