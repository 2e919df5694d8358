"""The YAML loader (quad_mrp_control/core/config.py): the shipped configs load,
and every kind of bad file raises exactly one ConfigError that names the key,
the value and the rule."""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import pytest
import yaml

from quad_mrp_control.core.config import (Config, ConfigError, check_keys, config_from_dict, load_config,
                                          read_params_file, REQUIRED_KEYS)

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
    _params(doc)[section][key] = value
    return _write(tmp_path, doc)


def _raises_config_error(path):
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.type is ConfigError          # exactly ConfigError, not a subclass or other error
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
@pytest.mark.parametrize("section, key, value, rule_part", [
    ("controller", "k_v", -6.0, "> 0"),                           # negative gain
    ("controller", "k_theta", 0.0, "> 0"),                        # zero gain
    ("controller", "M_v", 1.0, "22a"),                            # M_v = M_p
    ("controller", "M_v", 0.5, "22a"),                            # M_v < M_p
    ("controller", "saturation", "sigmoid", "must be one of"),    # unknown family
    ("controller", "k_p", "abc", "number"),                       # non-number
    ("controller", "k_p", True, "number"),                        # a bool is not a number
    ("controller", "b_Mp", -0.1, ">= 0"),
    ("vehicle", "inertia", [2.24e-3, 2.9e-3], "3 elements"),      # wrong length
    ("vehicle", "rotor_thrust_max", [3.0, 3.0, 3.0], "4 elements"),
    ("vehicle", "torque_max", [0.55, -0.65, 0.8], "> 0"),
    ("vehicle", "mass", -0.46, "> 0"),
    ("trajectory", "type", "spiral", "must be one of"),
    ("simulation", "physics_rate", 50.0, "control_rate"),
    ("simulation", "rotor_lag", "yes", "true or false"),
    ("simulation", "seed", 1.5, "integer"),
])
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
    path = _write(tmp_path, _params(doc))            # the sections without node/ros__parameters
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


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file_raises_config_error(tmp_path):
    path = tmp_path / "secret.yaml"
    path.write_text((CONFIG_DIR / "paper_experiment.yaml").read_text())
    path.chmod(0)
    try:
        err = _raises_config_error(path)
    finally:
        path.chmod(0o644)
    _assert_names(err, "<file>", str(path))
    assert "cannot be read" in err.rule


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


@pytest.mark.parametrize("section, values, key", [
    ("controller", {"k_v": -6.0}, "controller.k_v"),
    ("controller", {"M_v": 1.0}, "controller.M_v"),
    ("controller", {"M_p": 4.5}, "controller.M_v"),
    ("controller", {"saturation": "sigmoid"}, "controller.saturation"),
    ("controller", {"k_p": float("nan")}, "controller.k_p"),
    ("controller", {"alpha_l": 1.0}, "controller.alpha_l"),
    ("vehicle", {"torque_max": (0.5, 0.0, 0.7)}, "vehicle.torque_max"),
    ("simulation", {"physics_rate": 10.0}, "simulation.physics_rate"),
    ("envelope", {"K_j": -1.0}, "envelope.K_j"),
])
def test_with_validates_the_result(experiment, section, values, key):
    with pytest.raises(ConfigError) as info:
        experiment.with_(**{section: values})
    assert info.type is ConfigError
    assert info.value.key == key and key in str(info.value)


@pytest.mark.parametrize("section, values, key", [
    ("vehicle", {"inertia": (2.24e-3, 2.9e-3)}, "vehicle.inertia"),     # wrong length
    ("controller", {"k_p": "abc"}, "controller.k_p"),                    # non-number
    ("controller", {"k_p": math.inf}, "controller.k_p"),                 # non-finite
])
def test_with_applies_the_same_type_length_and_finiteness_rules_as_the_loader(
        experiment, section, values, key):
    """The loader rejects these three (see the file tests above); ``with_``
    must not produce a Config the loader would refuse."""
    with pytest.raises(ConfigError) as info:
        experiment.with_(**{section: values})
    assert info.type is ConfigError
    assert info.value.key == key and key in str(info.value)


# ---------------------------------------------------------------------------
# read as rcl reads a parameter file (issue 10, item 6)
# ---------------------------------------------------------------------------
def _text_variant(tmp_path, old, new, name="variant.yaml"):
    text = (CONFIG_DIR / "paper_experiment.yaml").read_text()
    assert text.count(old) == 1
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("text, value", [("1e3", 1000.0), ("1.0e3", 1000.0), ("1E-1", 0.1),
                                         ("2.5", 2.5), ("1.5e+1", 15.0), (".5", 0.5)])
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


@pytest.mark.parametrize("old, new, key, value, lines", [
    ("      k_p: 0.75", "      k_p: 0.75\n      k_p: 0.5", "controller.k_p", 0.5, "lines 7 and 8"),
    ("    vehicle:\n", "    vehicle: {mass: 1.0}\n    vehicle:\n", "vehicle", None, "and"),
])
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
    check_keys(flat)                                           # certify: a complete file
    check_keys({**flat, "odom_timeout": 0.2, "use_sim_time": True,
                "qos_overrides./odom.subscription.depth": 5}, node_names={"odom_timeout"})
    with pytest.raises(ConfigError) as info:
        check_keys({**flat, "odom_timout": 0.2}, node_names={"odom_timeout"}, where="controller_node")
    assert info.value.key == "odom_timout" and "controller_node" in info.value.rule
    check_keys({**flat, "odom_timout": 0.2})                   # no node: undotted names pass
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
