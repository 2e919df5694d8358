"""The YAML loader (quad_mrp_control/core/config.py): the shipped configs load,
and every kind of bad file raises exactly one ConfigError that names the key,
the value and the rule."""

from __future__ import annotations

import copy
import dataclasses
import errno
import math
import os
import pickle
import re
from pathlib import Path

import pytest
import yaml

from quad_mrp_control.core import config as config_module
from quad_mrp_control.core.config import (
    KEYS,
    MAX_MAGNITUDE,
    REQUIRED_KEYS,
    SECTIONS,
    TABLE,
    Config,
    ConfigError,
    Flag,
    Integer,
    OneOf,
    PerAxis,
    Real,
    Vector,
    check_keys,
    config_from_dict,
    load_config,
    markdown,
    read_params_file,
)
from quad_mrp_control.core.law.attitude import ATTITUDE_INTEGRALS

pytestmark = pytest.mark.core  # plain values, no ROS: the fast core run (-m core)

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "config"
SHIPPED = ("paper_sim.yaml", "paper_experiment.yaml", "hover.yaml")


def _experiment_doc():
    return yaml.safe_load((CONFIG_DIR / "paper_experiment.yaml").read_text())


def _params(doc):
    return doc["/**"]["ros__parameters"]


def _write(tmp_path, doc, name="variant.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


def _variant(tmp_path, section, key, value):
    doc = _experiment_doc()
    _params(doc).setdefault(section, {})[key] = value
    return _write(tmp_path, doc)


def _raises_config_error(path):
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.type is ConfigError  # exactly ConfigError, not a subclass or other error
    return info.value


def _assert_names(err, key, value):
    msg = str(err)
    assert err.key == key
    assert key in msg
    assert repr(value) in msg or str(value) in msg, msg
    assert err.rule and err.rule in msg


# ---------------------------------------------------------------------------
# the shipped files
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_config_loads_and_is_named_after_the_file(name):
    cfg = load_config(CONFIG_DIR / name)
    assert isinstance(cfg, Config)
    assert cfg.name == Path(name).stem
    assert cfg.controller.M_v > cfg.controller.M_p
    assert len(cfg.vehicle.inertia) == 3 and len(cfg.vehicle.rotor_thrust_max) == 4


def test_paper_configs_carry_table_1_gains_and_levels():
    for name in ("paper_sim.yaml", "paper_experiment.yaml"):
        c = load_config(CONFIG_DIR / name).controller
        assert (c.k_p, c.k_v, c.k_zeta, c.k_theta, c.k_omega, c.k_eps) == (0.75, 6.0, 0.5, 12.0, 0.05, 0.001)
        assert (c.M_p, c.M_v, c.M_zeta, c.M_theta, c.M_omega, c.M_eps) == (1.0, 4.0, 1.5, 0.3, 0.05, 0.02)
        assert c.delta == 0.06 and c.saturation == "tanh"


def test_paper_sim_scenario_values():
    cfg = load_config(CONFIG_DIR / "paper_sim.yaml")
    t, s = cfg.trajectory, cfg.simulation
    assert t.type == "paper" and t.frequency == pytest.approx(2 * math.pi / 15)
    assert t.z_bar == 4.5 and t.yaw_profile == "tanh_turn"
    assert t.yaw_turn_time == 30.0 and t.yaw_turn_gain == pytest.approx(1.1 * math.pi)
    assert s.initial_position == (0.0, 0.0, 5.0)
    assert s.initial_rpy_deg == (-179.0, 0.0, 100.0)


def test_config_from_dict_accepts_nested_and_dotted_keys():
    nested = _params(_experiment_doc())
    dotted = {f"{sec}.{k}": v for sec, vals in nested.items() for k, v in vals.items()}
    a, b = config_from_dict(nested), config_from_dict(dotted)
    assert a.controller == b.controller and a.vehicle == b.vehicle and a.trajectory == b.trajectory


def test_a_named_node_entry_is_read(tmp_path):
    doc = _experiment_doc()
    path = _write(tmp_path, {"controller_node": doc["/**"]})
    cfg = load_config(path, node="controller_node")
    assert cfg.controller.k_v == 6.0


# ---------------------------------------------------------------------------
# bad values in a file: one ConfigError naming key and value
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "section, key, value, rule_part",
    [
        ("controller", "k_v", -6.0, "> 0"),  # negative gain
        ("controller", "k_theta", 0.0, "> 0"),  # zero gain
        ("controller", "M_v", 1.0, "22a"),  # M_v = M_p
        ("controller", "M_v", 0.5, "22a"),  # M_v < M_p
        ("controller", "saturation", "sigmoid", "must be one of"),  # unknown family
        ("controller", "k_p", "abc", "number"),  # non-number
        ("controller", "k_p", True, "number"),  # a bool is not a number
        ("controller", "b_Mp", -0.1, ">= 0"),
        ("vehicle", "inertia", [2.24e-3, 2.9e-3], "3 elements"),  # wrong length
        ("vehicle", "rotor_thrust_max", [3.0, 3.0, 3.0], "4 elements"),
        ("vehicle", "torque_max", [0.55, -0.65, 0.8], "> 0"),
        ("vehicle", "mass", -0.46, "> 0"),
        ("trajectory", "type", "spiral", "must be one of"),
        ("simulation", "physics_rate", 50.0, "control_rate"),
        ("simulation", "rotor_lag", "yes", "true or false"),
        ("simulation", "seed", 1.5, "integer"),
    ],
)
def test_bad_value_raises_config_error_naming_key_and_value(tmp_path, section, key, value, rule_part):
    err = _raises_config_error(_variant(tmp_path, section, key, value))
    _assert_names(err, f"{section}.{key}", value)
    assert err.value == value
    assert rule_part in err.rule


def test_nan_gain_is_rejected(tmp_path):
    doc = _experiment_doc()
    path = tmp_path / "nan.yaml"
    text = yaml.safe_dump(doc).replace("k_p: 0.75", "k_p: .nan")
    assert ".nan" in text
    path.write_text(text)
    err = _raises_config_error(path)
    assert err.key == "controller.k_p" and math.isnan(err.value) and "nan" in str(err)


def test_missing_required_key_raises_config_error(tmp_path):
    doc = _experiment_doc()
    del _params(doc)["controller"]["k_p"]
    err = _raises_config_error(_write(tmp_path, doc))
    _assert_names(err, "controller.k_p", None)
    assert err.value is None and "missing" in err.rule


@pytest.mark.parametrize("key", REQUIRED_KEYS)
def test_every_required_key_is_required(key):
    params = copy.deepcopy(_params(_experiment_doc()))
    sec, name = key.split(".")
    del params[sec][name]
    with pytest.raises(ConfigError) as info:
        config_from_dict(params)
    assert info.value.key == key and key in str(info.value)


def test_unknown_key_in_a_section_raises_config_error(tmp_path):
    err = _raises_config_error(_variant(tmp_path, "controller", "k_foo", 1.25))
    _assert_names(err, "controller.k_foo", 1.25)
    assert "unknown key" in err.rule


def test_unknown_section_raises_config_error(tmp_path):
    doc = _experiment_doc()
    _params(doc)["gains"] = {"k_p": 0.75}
    err = _raises_config_error(_write(tmp_path, doc))
    _assert_names(err, "gains.k_p", 0.75)
    assert "unknown key" in err.rule and "no section 'gains'" in err.rule


def test_file_that_is_not_a_ros_parameter_file_raises_config_error(tmp_path):
    doc = _experiment_doc()
    path = _write(tmp_path, _params(doc))  # the sections without node/ros__parameters
    err = _raises_config_error(path)
    assert "ros__parameters" in err.key and "ros__parameters" in str(err)
    assert repr(err.value) in str(err)
    assert "ROS 2 parameter file" in err.rule


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just a string\n", "", "{}\n"])
def test_yaml_that_is_not_a_mapping_raises_config_error(tmp_path, text):
    path = tmp_path / "notamap.yaml"
    path.write_text(text)
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))


def test_ros_parameters_that_are_not_a_mapping_raise_config_error(tmp_path):
    path = _write(tmp_path, {"/**": {"ros__parameters": [1, 2, 3]}})
    err = _raises_config_error(path)
    _assert_names(err, "ros__parameters", [1, 2, 3])


def test_broken_yaml_raises_config_error(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("/**:\n  ros__parameters:\n    controller: {k_p: [1, 2\n")
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))
    assert "YAML" in err.rule


def test_missing_file_raises_config_error(tmp_path):
    path = tmp_path / "does_not_exist.yaml"
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))
    assert "cannot be read" in err.rule


def test_unreadable_file_raises_config_error(tmp_path, monkeypatch):
    """A file the process may not read (EACCES). Made by refusing the read itself, not by
    chmod 0: root (CI's containers) reads a mode-0 file."""
    path = tmp_path / "secret.yaml"
    path.write_text((CONFIG_DIR / "paper_experiment.yaml").read_text())
    open_ = Path.open

    def refuse(self, *args, **kwargs):
        if self == path:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return open_(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", refuse)
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))
    assert "cannot be read" in err.rule and os.strerror(errno.EACCES) in err.rule


def test_a_directory_path_raises_config_error(tmp_path):
    err = _raises_config_error(tmp_path)
    _assert_names(err, "<file>", str(tmp_path))


def test_a_path_below_a_regular_file_raises_config_error(tmp_path):
    parent = tmp_path / "plain.yaml"
    parent.write_text("x: 1\n")
    path = parent / "child.yaml"
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))


def test_a_file_that_is_not_text_raises_config_error(tmp_path):
    """Bytes that are not UTF-8 (a binary file given by mistake) are a bad
    config like any other unreadable file, not a UnicodeDecodeError."""
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"\xff\xfe\x00\x01binary")
    err = _raises_config_error(path)
    _assert_names(err, "<file>", str(path))


def test_config_error_is_a_value_error():
    err = ConfigError("controller.k_p", -1.0, "must be > 0")
    assert isinstance(err, ValueError)
    assert (err.key, err.value, err.rule) == ("controller.k_p", -1.0, "must be > 0")
    assert str(err) == "config key 'controller.k_p' = -1.0: must be > 0"


# ---------------------------------------------------------------------------
# Config.with_
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def experiment():
    return load_config(CONFIG_DIR / "paper_experiment.yaml")


def test_with_replaces_fields_and_leaves_the_original_alone(experiment):
    new = experiment.with_(controller={"k_p": 1.0, "saturation": "arctan"}, vehicle={"mass": 0.5})
    assert new.controller.k_p == 1.0 and new.controller.saturation == "arctan"
    assert new.vehicle.mass == 0.5 and new.controller.k_v == experiment.controller.k_v
    assert experiment.controller.k_p == 0.75 and experiment.vehicle.mass == 0.46


@pytest.mark.parametrize(
    "section, values, key",
    [
        ("controller", {"k_v": -6.0}, "controller.k_v"),
        ("controller", {"M_v": 1.0}, "controller.M_v"),
        ("controller", {"M_p": 4.5}, "controller.M_v"),
        ("controller", {"saturation": "sigmoid"}, "controller.saturation"),
        ("controller", {"k_p": float("nan")}, "controller.k_p"),
        ("controller", {"alpha_l": 1.0}, "controller.alpha_l"),
        ("vehicle", {"torque_max": (0.5, 0.0, 0.7)}, "vehicle.torque_max"),
        ("simulation", {"physics_rate": 10.0}, "simulation.physics_rate"),
        ("envelope", {"K_j": -1.0}, "envelope.K_j"),
    ],
)
def test_with_validates_the_result(experiment, section, values, key):
    with pytest.raises(ConfigError) as info:
        experiment.with_(**{section: values})
    assert info.type is ConfigError
    assert info.value.key == key and key in str(info.value)


@pytest.mark.parametrize(
    "section, values, key",
    [
        ("vehicle", {"inertia": (2.24e-3, 2.9e-3)}, "vehicle.inertia"),  # wrong length
        ("controller", {"k_p": "abc"}, "controller.k_p"),  # non-number
        ("controller", {"k_p": math.inf}, "controller.k_p"),  # non-finite
    ],
)
def test_with_applies_the_same_type_length_and_finiteness_rules_as_the_loader(
    experiment, section, values, key
):
    """The loader rejects these three (see the file tests above); ``with_``
    must not produce a Config the loader would refuse."""
    with pytest.raises(ConfigError) as info:
        experiment.with_(**{section: values})
    assert info.type is ConfigError
    assert info.value.key == key and key in str(info.value)


# ---------------------------------------------------------------------------
# read as rcl reads a parameter file
# ---------------------------------------------------------------------------
def _text_variant(tmp_path, old, new, name="variant.yaml"):
    text = (CONFIG_DIR / "paper_experiment.yaml").read_text()
    assert text.count(old) == 1
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    "text, value",
    [("1e3", 1000.0), ("1.0e3", 1000.0), ("1E-1", 0.1), ("2.5", 2.5), ("1.5e+1", 15.0), (".5", 0.5)],
)
def test_numbers_with_an_exponent_are_floats_as_rcl_reads_them(tmp_path, text, value):
    """PyYAML's YAML 1.1 reads ``1e3`` and ``1.0e3`` as strings; rcl (strtod) and YAML 1.2
    as doubles. The loader agrees with rcl."""
    cfg = load_config(_text_variant(tmp_path, "      k_v: 6.0", f"      k_v: {text}"))
    assert cfg.controller.k_v == value and isinstance(cfg.controller.k_v, float)


def test_integers_and_strings_stay_what_they_were(tmp_path):
    cfg = load_config(_text_variant(tmp_path, "      seed: 7", "      seed: 11"))
    assert cfg.simulation.seed == 11 and isinstance(cfg.simulation.seed, int)
    err = _raises_config_error(_text_variant(tmp_path, "      k_v: 6.0", "      k_v: e3"))
    _assert_names(err, "controller.k_v", "e3")


@pytest.mark.parametrize("text", ["1.0e300", "1e300", "-1e7", "1.0e7"])
def test_a_non_physical_magnitude_is_rejected_naming_key_and_value(tmp_path, text):
    err = _raises_config_error(_text_variant(tmp_path, "      k_v: 6.0", f"      k_v: {text}"))
    _assert_names(err, "controller.k_v", float(text))
    assert "magnitude" in err.rule and err.path == str(tmp_path / "variant.yaml")


def test_a_non_physical_magnitude_in_a_vector_is_rejected(tmp_path):
    err = _raises_config_error(_variant(tmp_path, "vehicle", "torque_max", [0.5, 1e300, 0.8]))
    assert err.key == "vehicle.torque_max" and "magnitude" in err.rule


def test_the_magnitude_bound_applies_to_with_too(experiment):
    with pytest.raises(ConfigError) as info:
        experiment.with_(controller={"k_p": 1e300})
    assert info.value.key == "controller.k_p"


@pytest.mark.parametrize(
    "old, new, key, value, lines",
    [
        ("      k_p: 0.75", "      k_p: 0.75\n      k_p: 0.5", "controller.k_p", 0.5, "lines 7 and 8"),
        ("    vehicle:\n", "    vehicle: {mass: 1.0}\n    vehicle:\n", "vehicle", None, "and"),
    ],
)
def test_a_key_given_twice_is_rejected_naming_it(tmp_path, old, new, key, value, lines):
    err = _raises_config_error(_text_variant(tmp_path, old, new))
    assert err.key == key and "duplicate key" in err.rule and lines in err.rule, str(err)
    if value is not None:
        assert err.value == value
    assert str(tmp_path / "variant.yaml") in str(err)


def test_an_empty_file_is_named_empty(tmp_path):
    for text in ("", "\n# only a comment\n"):
        path = tmp_path / "empty.yaml"
        path.write_text(text)
        err = _raises_config_error(path)
        _assert_names(err, "<file>", str(path))
        assert err.rule.startswith("is empty")


def test_a_yaml_error_is_one_line_with_its_place(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("/**:\n  ros__parameters:\n    controller: {k_p: [1, 2\n")
    err = _raises_config_error(path)
    assert "\n" not in str(err) and "line 4" in err.rule


def test_key_errors_name_the_file(tmp_path):
    path = _variant(tmp_path, "controller", "k_q", 1.0)
    err = _raises_config_error(path)
    assert err.path == str(path) and str(err).endswith(f"[in {path}]")


def test_check_keys_is_the_rule_of_the_nodes_too():
    """``check_keys`` with a node's names: undotted names must be the node's (or
    rclpy's); dotted ones are config keys, checked as load_config checks them."""
    flat = _flatten_params()
    check_keys(flat)  # certify: a complete file
    check_keys(
        {**flat, "odom_timeout": 0.2, "use_sim_time": True, "qos_overrides./odom.subscription.depth": 5},
        node_names={"odom_timeout"},
    )
    with pytest.raises(ConfigError) as info:
        check_keys({**flat, "odom_timout": 0.2}, node_names={"odom_timeout"}, where="controller_node")
    assert info.value.key == "odom_timout" and "controller_node" in info.value.rule
    check_keys({**flat, "odom_timout": 0.2})  # no node: undotted names pass
    for bad, rule in (("controller.k_q", "unknown key in section"), ("gains.k_p", "no section 'gains'")):
        with pytest.raises(ConfigError) as info:
            check_keys({**flat, bad: 1.0}, node_names=set())
        assert info.value.key == bad and rule in info.value.rule
    partial = {k: v for k, v in flat.items() if k != "vehicle.mass"}
    with pytest.raises(ConfigError) as info:
        check_keys(partial, node_names=set())
    assert info.value.key == "vehicle.mass" and "missing" in info.value.rule


def _flatten_params():
    out = {}
    for sec, values in _params(_experiment_doc()).items():
        for k, v in values.items():
            out[f"{sec}.{k}"] = v
    return out


@pytest.mark.parametrize("name", SHIPPED + ("paper_sim_remedy.yaml",))
def test_shipped_configs_read_the_same_with_the_strict_reader(name):
    """The rcl-like reader (floats, duplicates) changes nothing in the shipped files."""
    path = CONFIG_DIR / name
    assert read_params_file(path) == yaml.safe_load(path.read_text())


# ---------------------------------------------------------------------------
# the one table of keys: every key described once, checked by its rule
# ---------------------------------------------------------------------------
RULES = (Real, Integer, Flag, OneOf, Vector, PerAxis)


@pytest.mark.parametrize("key", TABLE, ids=lambda k: k.name)
def test_every_key_has_a_doc_a_unit_a_symbol_and_a_rule(key):
    assert isinstance(key.doc, str) and key.doc.strip() and "\n" not in key.doc, key.name
    assert isinstance(key.unit, str) and "\n" not in key.unit  # '' if none
    assert isinstance(key.symbol, str) and "\n" not in key.symbol  # '' if the paper has none
    assert isinstance(key.rule, RULES) and key.rule.text
    assert key.section in SECTIONS and KEYS[key.name] is key
    assert key.doc in key.description
    if key.unit:
        assert f"[{key.unit}]" in key.description
    if key.symbol:
        assert key.description.startswith(f"{key.symbol}: ")


@pytest.mark.parametrize("key", [k for k in TABLE if isinstance(k.rule, OneOf)], ids=lambda k: k.name)
def test_the_doc_of_a_string_key_names_every_option(key):
    """The doc says what each option means, so it must name each one: a new option in the
    code (``mrp`` in ATTITUDE_INTEGRALS) fails here until its doc says what it is."""
    for option in key.rule.options:
        assert re.search(rf"\b{re.escape(option)}\b", key.doc), f"{key.name}: doc omits {option!r}"


def test_the_attitude_integral_choices_are_the_laws_of_the_core():
    assert KEYS["controller.attitude_integral"].rule.options == ATTITUDE_INTEGRALS
    remedy = load_config(CONFIG_DIR / "paper_sim_remedy.yaml").controller
    assert remedy.attitude_integral == "mrp" and remedy.c_eps > 0


def test_the_section_dataclasses_are_the_table():
    """The typed holders users read (``cfg.controller.k_p``): fields, order and defaults
    come from TABLE; nothing is written twice."""
    default = Config()
    for sec in SECTIONS:
        rows = [k for k in TABLE if k.section == sec]
        fields = dataclasses.fields(getattr(default, sec))
        assert [f.name for f in fields] == [k.field for k in rows]
        for f, k in zip(fields, rows):
            assert f.default == k.default and getattr(getattr(default, sec), f.name) == k.default
    assert set(REQUIRED_KEYS) == {k.name for k in TABLE if k.required}
    assert pickle.loads(pickle.dumps(default)) == default  # picklable (worker processes)
    with pytest.raises(dataclasses.FrozenInstanceError):
        default.controller.k_p = 1.0


def _breaking_values(rule):
    """(value, a part of the rule the loader must name) for every way to break ``rule``."""
    if isinstance(rule, (Real, Integer)):
        out = [
            ("abc", "must be a number" if isinstance(rule, Real) else "must be an integer"),
            (True, "must be"),
        ]
        if isinstance(rule, Real):
            out += [
                (math.nan, "must be finite"),
                (math.inf, "must be finite"),
                (MAX_MAGNITUDE * 10, "magnitude"),
                (-MAX_MAGNITUDE * 10, "magnitude"),
            ]
        else:
            out += [(1.5, "must be an integer")]
        step = 1 if isinstance(rule, Integer) else 1.0
        # an optional key's negative value is unset, not a break (config.UNSET)
        if rule.lo is not None and not (getattr(rule, "optional", False) and rule.lo == 0.0):
            out.append((rule.lo if rule.lo_open else rule.lo - step, f"must be {rule.bound}"))
        if rule.hi is not None:
            out.append((rule.hi if rule.hi_open else rule.hi + step, f"must be {rule.bound}"))
        return out
    if isinstance(rule, Flag):
        return [("yes", "true or false"), (1, "true or false")]
    if isinstance(rule, OneOf):
        return [(1.0, "must be a string"), ("no_such_option", "must be one of")]
    if isinstance(rule, Vector):
        n = rule.length or 2
        out = [
            ("abc", "list of numbers"),
            ([1.0, "x"] + [1.0] * (n - 2), "list of numbers"),
            ([math.nan] * n, "finite"),
            ([MAX_MAGNITUDE * 10] * n, "magnitude"),
        ]
        if rule.length is not None:
            out += [([1.0] * (n + 1), f"exactly {n} elements"), ([1.0] * (n - 1), f"exactly {n} elements")]
        e = rule.element
        if e.lo is not None:
            out.append(
                (
                    [e.lo if e.lo_open else e.lo - 1.0] + [abs(e.lo) + 1.0] * (n - 1),
                    f"every element must be {e.bound}",
                )
            )
        if e.hi is not None:
            out.append(
                (
                    [e.hi if e.hi_open else e.hi + 1.0] + [e.hi - 1.0] * (n - 1),
                    f"every element must be {e.bound}",
                )
            )
        return out
    if isinstance(rule, PerAxis):  # a number, or 3: each broken as its own rule would be
        return [
            (v, part)
            for v, part in _breaking_values(rule.element) + _breaking_values(Vector(3, rule.element))
            if not (isinstance(v, str) and "number" in part)  # a string: both refuse, in its words
        ] + [("abc", "must be a number")]
    raise AssertionError(f"no breaking values known for {rule!r}: extend _breaking_values")


_BREAKS = [
    pytest.param(k, v, part, id=f"{k.name}={v!r}") for k in TABLE for v, part in _breaking_values(k.rule)
]


@pytest.mark.parametrize("key, value, rule_part", _BREAKS)
def test_the_loader_refuses_a_value_breaking_each_rule_naming_the_key(tmp_path, key, value, rule_part):
    """For every key of the table (a new one is tested without a new test) and every
    way to break its rule: one ConfigError naming key, value, rule and file."""
    doc = _experiment_doc()
    _params(doc).setdefault(key.section, {})[key.field] = value
    path = _write(tmp_path, doc)
    err = _raises_config_error(path)
    assert err.key == key.name and f"'{key.name}'" in str(err), str(err)
    assert rule_part in err.rule, str(err)
    assert err.path == str(path) and str(path) in str(err)
    shown = list(value) if isinstance(value, (list, tuple)) else value
    assert repr(err.value) in str(err)
    if not (isinstance(value, float) and math.isnan(value)) and not isinstance(value, list):
        assert err.value == shown or err.value == float(shown), (err.value, value)


@pytest.mark.parametrize("key", TABLE, ids=lambda k: k.name)
def test_the_default_of_every_key_loads(key):
    """The table's default obeys its own rule in a file too (Key checks it at import)."""
    params = _params(_experiment_doc())
    value = list(key.default) if isinstance(key.default, tuple) else key.default
    if key.default is None:  # optional (envelope.*): unset is its default
        params.get(key.section, {}).pop(key.field, None)
    else:
        params.setdefault(key.section, {})[key.field] = value
    if key.name == "simulation.physics_rate":
        params["simulation"]["control_rate"] = 100.0  # the cross-key rule (>= control_rate)
    cfg = config_from_dict(params)
    assert getattr(getattr(cfg, key.section), key.field) == key.default


def test_a_key_whose_default_breaks_its_rule_is_refused_at_import():
    with pytest.raises(ConfigError):
        config_module.Key("controller.k_x", -1.0, "", config_module.POSITIVE, "", "a negative default")
    with pytest.raises(ValueError, match="not a float"):
        config_module.Key("controller.k_x", 1, "", config_module.POSITIVE, "", "an int default of a real")
    with pytest.raises(ValueError, match="section"):
        config_module.Key("gains.k_x", 1.0, "", config_module.POSITIVE, "", "no such section")


def test_a_node_level_table_builds_its_keys_from_the_dataclass_and_checks_the_same_way():
    """The design covers node-level parameters too (the supervisor's, undotted names): a
    dataclass of key() fields is the typed holder and gives the rows."""
    from quad_mrp_control.core.supervisor import SUPERVISOR_KEYS, SupervisorParams

    @dataclasses.dataclass(frozen=True)
    class ProbeParams:
        resync_count: int = config_module.key(5, "", Integer(2, 100), "", "backward stamps that re-sync")
        odom_timeout: float = config_module.key(0.2, "s", Real(0.001, 1.0), "", "odometry age limit")
        failsafe: str = config_module.key(
            "cut", "", OneOf(("hover_then_cut", "cut")), "", "hover_then_cut or cut"
        )

    keys = config_module.keys_of(ProbeParams)
    assert dataclasses.asdict(ProbeParams()) == {"resync_count": 5, "odom_timeout": 0.2, "failsafe": "cut"}
    assert [k.section for k in keys] == ["", "", ""] and keys[0].field == "resync_count"
    with pytest.raises(ConfigError) as info:
        keys[0].check(keys[0].coerce(1))
    assert str(info.value) == "'resync_count' = 1: must be in [2, 100]"  # a node's own, no config key
    with pytest.raises(ConfigError, match="must be an integer"):
        keys[0].coerce(2.5)
    assert config_module.markdown_rows(keys)[2].startswith(
        "| `resync_count` |  | `5` |  | integer in [2, 100] |"
    )
    assert [k.name for k in SUPERVISOR_KEYS] == [f.name for f in dataclasses.fields(SupervisorParams)]
    assert all(k.doc and k.rule.text for k in SUPERVISOR_KEYS)


def test_c_eps_must_be_positive_with_a_remedy_integral(tmp_path):
    for law in ("rate_mrp", "mrp"):
        doc = _experiment_doc()
        _params(doc)["controller"].update(attitude_integral=law, c_eps=0.0)
        err = _raises_config_error(_write(tmp_path, doc))
        assert err.key == "controller.c_eps" and law in err.rule


def test_docs_parameters_md_is_the_generated_table():
    """docs/parameters.md is generated from TABLE (key, symbol, default, unit, rule, doc);
    regenerate it with the command it names when the table changes."""
    path = ROOT / "docs" / "parameters.md"
    assert path.read_text() == markdown(), (
        f"docs/parameters.md is stale; run: {config_module.MARKDOWN_COMMAND}"
    )
    for k in TABLE:
        assert f"| `{k.name}` |" in markdown()


@pytest.mark.parametrize("name", ["paper_sim", "paper_experiment", "hover"])
def test_a_config_written_as_a_parameter_file_reads_back_equal(tmp_path, name):
    cfg = load_config(CONFIG_DIR / f"{name}.yaml").with_(controller={"law": "se3"}, simulation={"seed": 7})
    path = tmp_path / "c.yaml"
    path.write_text(config_module.params_file_text(cfg, "a replay\nof a run"))
    back = load_config(path)
    assert path.read_text().startswith("# a replay\n# of a run\n")
    for section in ("controller", "vehicle", "trajectory", "envelope", "simulation"):
        assert getattr(back, section) == getattr(cfg, section), section


@pytest.mark.parametrize(
    "latency, ok", [(0.0, True), (0.01, True), (0.03, True), (0.015, False), (-0.01, False)]
)
def test_a_measurement_latency_is_a_whole_number_of_control_periods(latency, ok):
    cfg = load_config(CONFIG_DIR / "hover.yaml")
    if ok:
        config_module.validate(cfg.with_(simulation={"odom_latency": latency}))
        return
    with pytest.raises(ConfigError) as e:
        config_module.validate(cfg.with_(simulation={"odom_latency": latency}))
    assert e.value.key == "simulation.odom_latency" and e.value.value == latency


# ---------------------------------------------------------------------------
# a ``ros2 param dump`` of a node: the "unset" sentinels, node-level names
# ---------------------------------------------------------------------------
OPTIONAL_KEYS = tuple(k.name for k in TABLE if getattr(k.rule, "optional", False))


def _dump_like(cfg_path: Path, fqn: str) -> dict:
    """A file shaped as ``ros2 param dump`` writes it for a node that declared every config
    key from ``cfg_path`` (the keys it does not give at their defaults, an unset key at
    the nodes' -1.0), its own parameters and rclpy's (qos_overrides nested, as a C++ node's)."""
    given = config_module._flatten(config_module.ros_parameters(read_params_file(cfg_path)))
    params: dict = {}
    for k in TABLE:
        value = given.get(k.name, k.default)
        value = -1.0 if value is None else (list(value) if isinstance(value, tuple) else value)
        params.setdefault(k.section, {})[k.field] = value
    params.update(
        {
            "allow_uncertified": False,
            "control_rate": 0.0,
            "flip_start_time": -1.0,  # a node's own "unset" sentinel: not a config key
            "max_angular_rate": 0.0,
            "use_sim_time": False,
            "start_type_description_service": True,
            "qos_overrides": {
                "/parameter_events": {
                    "publisher": {"depth": 1000, "durability": "volatile", "history": "keep_last"}
                }
            },
        }
    )
    return {fqn: {"ros__parameters": params}}


def test_every_optional_key_is_declared_unset_by_the_nodes_with_the_cores_sentinel():
    """The keys whose -1.0 means "unset" are exactly those the core holds None for."""
    from quad_mrp_control.core.config import UNSET, is_unset

    assert UNSET == -1.0
    assert set(OPTIONAL_KEYS) == {k.name for k in TABLE if k.default is None}
    assert "controller.min_delay_margin" in OPTIONAL_KEYS and "envelope.K_j" in OPTIONAL_KEYS
    for name in OPTIONAL_KEYS:
        assert is_unset(name, UNSET) and is_unset(name, -0.5) and not is_unset(name, 0.0)
    for k in TABLE:  # no other key reads a negative number as unset
        if k.name not in OPTIONAL_KEYS:
            assert not is_unset(k.name, -1.0), k.name


@pytest.mark.parametrize("fqn", ["/controller_node", "/ns/controller_node"])
def test_a_dump_with_the_unset_sentinels_loads_as_the_file_it_came_from(tmp_path, fqn):
    """``ros2 param dump`` writes every optional key as -1.0 (the nodes' "unset"), every
    other key, the node's own and rclpy's parameters, keyed by the node's name: the core
    reads it as the original file (it refused controller.min_delay_margin = -1.0)."""
    from quad_mrp_control.core.law.certifier import certify

    original = CONFIG_DIR / "paper_experiment.yaml"
    path = tmp_path / "dump.yaml"
    path.write_text(yaml.dump(_dump_like(original, fqn), default_flow_style=False))
    cfg, want = load_config(path), load_config(original)
    assert dataclasses.replace(cfg, name=want.name) == want
    assert all(getattr(cfg.envelope, f.name) is None for f in dataclasses.fields(cfg.envelope))
    assert cfg.controller.min_delay_margin is None
    a, b = certify(cfg).as_dict(), certify(want).as_dict()
    assert a == b and a["holds"]


@pytest.mark.parametrize("value", [-1.0, -0.25, -1])
def test_a_negative_optional_key_in_a_file_is_unset_as_at_the_node(tmp_path, value):
    cfg = load_config(_variant(tmp_path, "envelope", "K_j", value))
    assert cfg.envelope.K_j is None
    cfg = load_config(_variant(tmp_path, "controller", "min_delay_margin", value))
    assert cfg.controller.min_delay_margin is None


@pytest.mark.parametrize("value, rule", [(-1.0e7, "magnitude"), (-math.inf, "finite"), ("unset", "number")])
def test_a_sentinel_is_a_number_within_the_magnitude_bound(tmp_path, value, rule):
    """Only a plausible number reads as unset: the type and magnitude rules come first."""
    err = _raises_config_error(_variant(tmp_path, "envelope", "K_s", value))
    assert err.key == "envelope.K_s" and rule in err.rule


def test_a_set_optional_key_still_obeys_its_bound(tmp_path):
    err = _raises_config_error(_variant(tmp_path, "controller", "min_delay_margin", 1.5))
    assert err.key == "controller.min_delay_margin" and "must be in [0, 1]" in err.rule
    assert load_config(_variant(tmp_path, "envelope", "K_j", 0.0)).envelope.K_j == 0.0


# ---------------------------------------------------------------------------
# a parameter file's size
# ---------------------------------------------------------------------------
def _padded(tmp_path, size: int) -> Path:
    """paper_experiment.yaml with a comment line that brings it to exactly ``size`` bytes."""
    text = (CONFIG_DIR / "paper_experiment.yaml").read_text()
    pad = size - len(text.encode()) - 3
    path = tmp_path / f"padded_{size}.yaml"
    path.write_text(text + "#" + "x" * pad + "\n\n")
    assert path.stat().st_size == size
    return path


def test_the_size_bound_is_far_beyond_every_shipped_config():
    from quad_mrp_control.core.config import MAX_PARAMS_FILE_BYTES

    largest = max(p.stat().st_size for p in CONFIG_DIR.rglob("*.yaml"))
    assert 1000 < largest and 20 * largest < MAX_PARAMS_FILE_BYTES <= 4 * 1024 * 1024


def test_a_file_at_the_size_bound_loads(tmp_path):
    from quad_mrp_control.core.config import MAX_PARAMS_FILE_BYTES

    assert load_config(_padded(tmp_path, MAX_PARAMS_FILE_BYTES)).controller.k_p == 0.75


def test_a_file_larger_than_the_bound_is_refused_before_it_is_read(tmp_path, monkeypatch):
    """One byte past the bound: one line naming the file, its size and the bound; the
    YAML reader never sees it (a 100 MB file took 106 s and 2.4 GB before it was refused)."""
    from quad_mrp_control.core.config import MAX_PARAMS_FILE_BYTES

    path = _padded(tmp_path, MAX_PARAMS_FILE_BYTES + 1)
    read = []
    monkeypatch.setattr(config_module._Loader, "__init__", lambda *a: read.append(a) or 1 / 0)
    err = _raises_config_error(path)
    assert not read
    _assert_names(err, "<file>", str(path))
    assert f"is {MAX_PARAMS_FILE_BYTES + 1} bytes" in err.rule and str(MAX_PARAMS_FILE_BYTES) in err.rule
    assert "\n" not in str(err)


def test_a_100_mb_file_is_refused_by_its_size(tmp_path):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as f:  # sparse: no 100 MB written
        f.truncate(100 * 1024 * 1024)
    with pytest.raises(ConfigError) as info:
        read_params_file(path)
    assert info.value.key == "<file>" and f"is {100 * 1024 * 1024} bytes" in info.value.rule


def test_a_pipe_is_read_up_to_the_bound_only(tmp_path):
    """A pipe (``certify /dev/stdin``) has no size until read: at most one byte past the
    bound is read, then it is refused."""
    import threading

    from quad_mrp_control.core.config import MAX_PARAMS_FILE_BYTES

    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    written = []

    def writer():
        try:
            with fifo.open("wb") as f:
                for _ in range(4 * MAX_PARAMS_FILE_BYTES // 4096):
                    f.write(b"#" * 4095 + b"\n")
                    written.append(4096)
        except BrokenPipeError:
            pass  # the reader stopped at the bound

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    with pytest.raises(ConfigError) as info:
        read_params_file(fifo)
    t.join(30.0)
    assert not t.is_alive(), "the writer is still blocked: the reader did not close the pipe"
    assert f"more than {MAX_PARAMS_FILE_BYTES} bytes" in info.value.rule
    assert sum(written) < 4 * MAX_PARAMS_FILE_BYTES  # it did not read to the end


# ---------------------------------------------------------------------------
# the reason of an unknown name: one useful line, never an empty "[]"
# ---------------------------------------------------------------------------
def test_an_unknown_node_parameter_of_a_node_with_none_of_its_own_says_so():
    """A node that declares no parameter of its own: the reason says it has none (it
    used to point at nothing), and lists rclpy's and the sections."""
    with pytest.raises(ConfigError) as info:
        check_keys({**_flatten_params(), "odom_timout": 0.2}, node_names=set(), where="probe", own=())
    rule = info.value.rule
    assert "[]" not in rule and "\n" not in rule
    assert "probe" in rule and "its own: none" in rule and "use_sim_time" in rule
    assert "controller, envelope, plant, simulation, trajectory, vehicle" in rule


def test_an_unknown_node_parameter_lists_the_nodes_own_and_the_likeliest():
    with pytest.raises(ConfigError) as info:
        check_keys(
            {**_flatten_params(), "odom_timout": 0.2},
            node_names={"odom_timeout", "failsafe"},
            where="controller_node",
            own=("odom_timeout", "failsafe"),
        )
    rule = info.value.rule
    assert "did you mean 'odom_timeout'?" in rule and "its own: failsafe, odom_timeout" in rule


@pytest.mark.parametrize(
    "key, words",
    [
        ("controller.k_pp", ("unknown key in section 'controller'", "did you mean 'k_p'?", "known: M_eps,")),
        ("controller.k_q", ("unknown key in section 'controller'", "known: M_eps,")),  # k_p or k_v: no guess
        ("vehicle.mas", ("did you mean 'mass'?", "known: arm_length,")),
        ("controler.k_p", ("no section 'controler'", "did you mean 'controller'?", "sections: controller,")),
        ("gains.k_p", ("no section 'gains'", "sections: controller, envelope")),
        ("controller.k_p.x", ("'controller.k_p' is a value, not a mapping",)),
    ],
)
def test_an_unknown_config_key_says_what_is_known_in_one_line(key, words):
    for where in (None, set()):  # certify's reading and a node's
        with pytest.raises(ConfigError) as info:
            check_keys({**_flatten_params(), key: 1.0}, node_names=where)
        rule = info.value.rule
        assert info.value.key == key and "[]" not in rule and "\n" not in rule
        assert "did you mean" not in rule or any("did you mean" in w for w in words), rule
        for w in words:
            assert w in rule, rule


@pytest.mark.parametrize("section, values", [("gains", {"k_p": 1.0}), ("controller", {"k_q": 1.0})])
def test_with_names_what_is_known_for_an_unknown_key(experiment, section, values):
    with pytest.raises(ConfigError) as info:
        experiment.with_(**{section: values})
    assert ("no section 'gains' (sections: " if section == "gains" else "known: M_eps,") in info.value.rule
