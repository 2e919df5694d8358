"""The ``/diagnostics`` values of the package's nodes: one typed schema, written and read here.

Every node's DiagnosticStatus carries its values as ``KeyValue`` text. The nodes
write them through :func:`format` (``ros/convert.diagnostic_status``), and the
launcher's monitor and the analysis of a bag read them through :func:`parse`
(:func:`parse_values`), so a value goes through text once, by its key's type:

=========  ======================================  ==========================
kind       written                                 read
=========  ======================================  ==========================
FLOAT      ``f"{x:.6g}"`` (``nan``, ``inf``)       ``float``
INT        ``str(int)``                            ``int``
BOOL       ``True`` / ``False``                    ``bool``
STRING     as is                                   ``str``
VECTOR     ``[a, b, c]``, each ``.6g``             ``list`` of ``float``
=========  ======================================  ==========================

:data:`KEYS` names every key the nodes publish, by status (``controller``:
controller_node, ``simulator``: sim_node, ``recorder``: recorder_node,
``reference``: reference_node, ``relay``: reference_relay); :data:`PREFIXES` the per-field and per-topic
families (``rejected.<field>``, ``written.<topic>`` ...). A key the schema
lacks is written from its value's Python type and read back as text
(test/test_diagnostics.py checks that every key each node publishes is here).
Text that does not parse as its key's type (a bag of an older version) is
returned as it is. No rclpy: the analysis reads bags without ROS.
"""

from __future__ import annotations

import operator

import numpy as np

FLOAT, INT, BOOL, STRING, VECTOR = "float", "int", "bool", "string", "vector"
KINDS = (FLOAT, INT, BOOL, STRING, VECTOR)

#: key → kind, per status (the status name ends ``: <role>``); units in the key's suffix
STATUS_KEYS: dict[str, dict[str, str]] = {
    "controller": {
        "mode": STRING,
        "enabled": BOOL,
        "certified": BOOL,
        "reading": STRING,
        "sound_refused_by": STRING,
        "thrust_bound_N": FLOAT,
        "torque_bound_Nm": VECTOR,
        "thrust_limit_N": FLOAT,
        "torque_limit_Nm": VECTOR,
        "odometry_age_s": FLOAT,
        "odometry_wall_age_s": FLOAT,
        "odometry_rate_hz": FLOAT,
        "odometry_received": INT,
        "commands_published": INT,
        "rejected_total": INT,
        "duplicates": INT,
        "unanswered": INT,
        "callback_errors": INT,
        "thrust_margin_N": FLOAT,
        "torque_margin_Nm": VECTOR,
        "thrust_limit_margin_N": FLOAT,
        "torque_limit_margin_Nm": VECTOR,
        "hybrid_jumps": INT,
        "flips": INT,
        "reference_points": INT,
        "compute_ms_p50": FLOAT,
        "compute_ms_max": FLOAT,
        "resyncs": INT,
        "max_angular_rate_rad_s": FLOAT,
        "late_odometry": INT,
        "late_odometry_max_s": FLOAT,
        "odometry_lost": INT,
        "odometry_lost_fraction": FLOAT,
        "odometry_period_s": FLOAT,
        "parameter_changes": INT,
        "parameter_service_restarts": INT,
    },
    "simulator": {
        "mode": STRING,
        "running": BOOL,
        "stopped": BOOL,
        "steps": INT,
        "sim_time_s": FLOAT,
        "real_time_factor": FLOAT,
        "latency_ms_p50": FLOAT,
        "latency_ms_p99": FLOAT,
        "latency_ms_max": FLOAT,
        "answered": INT,
        "missed_cycles": INT,
        "late_commands": INT,
        "future_commands": INT,
        "lockstep_timeouts": INT,
        "rejected_commands": INT,
        "callback_errors": INT,
        "command_stalls": INT,
        "command_stall_max_s": FLOAT,
        "command_stall_total_s": FLOAT,
        "command_stall_log": STRING,
        "loss_action": STRING,
    },
    "recorder": {
        "bag": STRING,
        "open": BOOL,
        "writing": BOOL,
        "messages_written": INT,
        "messages_closed": INT,
        "messages_lost": INT,
        "messages_missed": INT,
        "open_segment_messages": INT,
        "segments_closed": INT,
        "segments_failed": INT,
        "segments_unlisted": INT,
        "write_errors": INT,
        "metadata_errors": INT,
        "last_error": STRING,
        "bytes_on_disk": INT,
        "topics_wanted": INT,
        "topics_recorded": INT,
        "callback_errors": INT,
    },
    "reference": {
        "trajectory": STRING,
        "messages_published": INT,
        "windows_published": INT,
        "windows_past_horizon": INT,
        "last_points": INT,
        "last_tau_s": VECTOR,
        "last_message_time_ns": INT,
        "last_message_age_s": FLOAT,
        "trajectory_time_s": FLOAT,
        "horizon_s": FLOAT,
        "window_s": FLOAT,
        "window_rate_hz": FLOAT,
        "sample_rate_hz": FLOAT,
        "subscribers": INT,
        "callback_errors": INT,
    },
    "relay": {
        "forwarded": INT,
        "rejected_total": INT,
        "largest_bytes": INT,
        "max_reference_bytes": INT,
    },
}

#: key families: ``<prefix><field or topic>`` → kind
PREFIXES: dict[str, str] = {
    "rejected.": INT,  # controller: inputs rejected, per message field
    "written.": INT,  # recorder: messages written, per topic
    "lost.": INT,  # recorder: messages in failed segments, per topic
    "missed.": INT,  # recorder: messages never received (gaps in a writer's sequence), per topic
    "write_errors.": INT,  # recorder: messages that could not be written, per topic
    "problem.": STRING,  # recorder: why a topic is not recorded
}


def _merge(tables: dict) -> dict[str, str]:
    out: dict[str, str] = {}
    for role, table in tables.items():
        for k, kind in table.items():
            if kind not in KINDS:
                raise ValueError(f"diagnostics key {k!r} ({role}): unknown kind {kind!r}")
            if out.setdefault(k, kind) != kind:
                raise ValueError(f"diagnostics key {k!r} has two kinds: {out[k]} and {kind} ({role})")
    return out


#: every key of every status, one kind each (a key two nodes share has the same kind)
KEYS: dict[str, str] = _merge(STATUS_KEYS)


def kind(key: str) -> str | None:
    """The kind of ``key`` (one of :data:`KINDS`), or None when the schema lacks it."""
    k = KEYS.get(key)
    if k is not None:
        return k
    for prefix, pk in PREFIXES.items():
        if key.startswith(prefix) and len(key) > len(prefix):
            return pk
    return None


def _real(x) -> float:
    if isinstance(x, (bool, np.bool_)) or isinstance(x, str):
        raise TypeError(f"not a number: {x!r}")
    return float(x)


def _float_text(x) -> str:
    return f"{_real(x):.6g}"


def _vector_text(v) -> str:
    if isinstance(v, np.ndarray):
        v = v.ravel().tolist()
    elif not isinstance(v, (list, tuple)):
        raise TypeError(f"not a vector: {v!r}")
    return "[" + ", ".join(_float_text(x) for x in v) + "]"


def _int_text(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        raise TypeError(f"not an integer: {v!r}")
    return str(operator.index(v))


def _bool_text(v) -> str:
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"not a bool: {v!r}")
    return "True" if v else "False"


_WRITE = {FLOAT: _float_text, INT: _int_text, BOOL: _bool_text, STRING: str, VECTOR: _vector_text}


def _kind_of_value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return BOOL
    if isinstance(v, (int, np.integer)):
        return INT
    if isinstance(v, (float, np.floating)):
        return FLOAT
    if isinstance(v, (list, tuple, np.ndarray)):
        return VECTOR
    return STRING


def format(key: str, value) -> str:  # noqa: A001 (the schema's verb, beside parse)
    """The text of ``value`` for ``key`` (see the module's table). A value of the wrong type
    for its key raises TypeError; a key the schema lacks is written by its value's type."""
    k = kind(key) or _kind_of_value(value)
    try:
        return _WRITE[k](value)
    except (TypeError, ValueError) as e:
        raise TypeError(f"diagnostics key {key!r} is {k}: {e}") from None


def _parse_vector(s: str) -> list:
    if not (s.startswith("[") and s.endswith("]")):
        raise ValueError(s)
    inner = s[1:-1].strip()
    return [float(x) for x in inner.split(",")] if inner else []


def _parse_bool(s: str) -> bool:
    if s not in ("True", "False"):
        raise ValueError(s)
    return s == "True"


_READ = {FLOAT: float, INT: int, BOOL: _parse_bool, STRING: str, VECTOR: _parse_vector}


def parse(key: str, text: str):
    """The value of ``key`` from its text: typed by the schema; text when the schema lacks the
    key or the text is not of its key's type."""
    k = kind(key)
    if k is None or k == STRING:
        return text
    try:
        return _READ[k](text.strip())
    except ValueError:
        return text


def format_values(values: dict, strict: bool = True) -> list[tuple[str, str]]:
    """``[(key, text)]`` of a status's values, in their order. ``strict=False`` (the nodes,
    from their control path) writes a value of the wrong type for its key by the value's
    own type instead of raising: a status must never stop going out over one value
    (test_diagnostics.py holds every key the nodes publish to the schema)."""
    out = []
    for k, v in values.items():
        try:
            text = format(str(k), v)
        except TypeError:
            if strict:
                raise
            text = _WRITE[_kind_of_value(v)](v) if v is not None else "None"
        out.append((str(k), text))
    return out


def parse_values(key_values) -> dict:
    """``{key: value}`` of a status's KeyValues (objects with ``key`` and ``value``: rclpy's
    or rosbags' ``diagnostic_msgs/KeyValue``), or of ``(key, text)`` pairs."""
    out = {}
    for kv in key_values:
        key, text = (kv.key, kv.value) if hasattr(kv, "key") else kv
        out[key] = parse(key, text)
    return out
