"""One parameter file, one verdict: ``certify`` (exit 2) and the nodes started with
``--ros-args --params-file F`` (exit 1, "cannot start") refuse the same bad files with
one line that names the key, the value and the file.

Every case runs ``python -m quad_mrp_control.nodes.controller_node`` as a child process with
a deadline; sim_node and reference_node run one case each. A refused start makes no
DDS traffic, so the children need no domain of their own beyond conftest's.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import CONFIG_DIR, config_overrides
from node_helpers import Harness
from param_dump import dump_node, write_dump
from proc_helpers import LineReader
from rclpy.parameter import Parameter

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = CONFIG_DIR / "paper_experiment.yaml"
DEADLINE = 60.0  # s: a refused start takes about 1 s; loaded 2-core CI machines


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    )
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _doc():
    return yaml.safe_load(EXPERIMENT.read_text())


def _dump(path: Path, doc) -> Path:
    path.write_text(yaml.safe_dump(doc))
    return path


def _typo(tmp):
    d = _doc()
    d["/**"]["ros__parameters"]["controller"]["k_q"] = 1.0
    return _dump(tmp / "typo.yaml", d)


def _unknown_section(tmp):
    d = _doc()
    d["/**"]["ros__parameters"]["gains"] = {"k_p": 0.75}
    return _dump(tmp / "section.yaml", d)


def _missing_mass(tmp):
    d = _doc()
    del d["/**"]["ros__parameters"]["vehicle"]["mass"]
    return _dump(tmp / "nomass.yaml", d)


def _string_gain(tmp):
    d = _doc()
    d["/**"]["ros__parameters"]["controller"]["k_p"] = "fast"
    return _dump(tmp / "string.yaml", d)


def _empty(tmp):
    p = tmp / "empty.yaml"
    p.write_text("")
    return p


def _syntax(tmp):
    p = tmp / "syntax.yaml"
    p.write_text("/**:\n  ros__parameters:\n    controller: {k_p: [1.0\n")
    return p


def _text_variant(tmp, name, old, new):
    text = EXPERIMENT.read_text()
    assert text.count(old) == 1
    p = tmp / name
    p.write_text(text.replace(old, new))
    return p


def _duplicate(tmp):
    return _text_variant(tmp, "dup.yaml", "      k_p: 0.75", "      k_p: 0.75\n      k_p: 0.5")


def _huge_dot(tmp):
    return _text_variant(tmp, "huge_dot.yaml", "      k_p: 0.75", "      k_p: 1.0e300")


def _huge(tmp):
    return _text_variant(tmp, "huge.yaml", "      k_p: 0.75", "      k_p: 1e300")


def _negative_gain(tmp):
    return _text_variant(tmp, "negative.yaml", "      k_v: 6.0", "      k_v: -6.0")


def _open_bound(tmp):
    return _text_variant(tmp, "open_bound.yaml", "      alpha_l: 0.5", "      alpha_l: 1.5")


def _too_large(tmp):
    """100 MB (sparse: nothing written): it took 106 s and 2.4 GB before it was refused."""
    p = tmp / "too_large.yaml"
    with p.open("wb") as f:
        f.truncate(100 * 1024 * 1024)
    return p


# name: (file builder, key, the value as printed (None: the file's path), a word of the rule)
CASES = {
    "typo": (_typo, "controller.k_q", "1.0", "unknown key"),
    "unknown_section": (_unknown_section, "gains.k_p", "0.75", "unknown key"),
    "missing_mass": (_missing_mass, "vehicle.mass", "None", "missing"),
    "string_gain": (_string_gain, "controller.k_p", "'fast'", "must be"),
    "empty": (_empty, "<file>", None, "is empty"),
    "syntax": (_syntax, "<file>", None, "not valid YAML"),
    "duplicate": (_duplicate, "controller.k_p", "0.5", "duplicate key"),
    "huge_dot": (_huge_dot, "controller.k_p", "1e+300", "magnitude"),
    "huge": (_huge, "controller.k_p", "1e+300", "magnitude"),
    # refused by the descriptor's range at declaration, named by the key's own rule
    "negative_gain": (_negative_gain, "controller.k_v", "-6.0", "must be > 0"),
    "out_of_range": (_open_bound, "controller.alpha_l", "1.5", "must be in (0, 1)"),
    # refused by its size before it is read, by the core's reader every tool uses
    "too_large": (_too_large, "<file>", None, f"is {100 * 1024 * 1024} bytes, larger than"),
}


def _assert_one_line(stderr: str, path: Path, key: str, value, rule: str, marker: str = ""):
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if key in ln]
    assert len(lines) == 1, stderr
    line = lines[0]
    assert marker in line, stderr
    assert f"'{key}'" in line and rule in line, stderr
    value = repr(str(path)) if value is None else value
    assert f"= {value}" in line, stderr
    assert str(path) in line, stderr


def _start_node(module: str, path: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, "--ros-args", "--params-file", str(path), *extra],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=DEADLINE,
        cwd=ROOT,
    )


@pytest.mark.parametrize("case", CASES)
def test_certify_refuses_the_file_with_one_line_and_exit_2(tmp_path, case):
    build, key, value, rule = CASES[case]
    path = build(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.certify", str(path)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=DEADLINE,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ""
    _assert_one_line(proc.stderr, path, key, value, rule, marker="certify: bad config")
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.parametrize("case", CASES)
def test_controller_node_refuses_the_same_file_with_one_line_and_exit_1(tmp_path, case):
    build, key, value, rule = CASES[case]
    path = build(tmp_path)
    proc = _start_node("quad_mrp_control.nodes.controller_node", path)
    assert proc.returncode == 1, proc.stderr
    _assert_one_line(proc.stderr, path, key, value, rule, marker="[FATAL] [")
    assert "ready" not in proc.stderr + proc.stdout


@pytest.mark.parametrize(
    "module, case", [("sim_node", "missing_mass"), ("quad_mrp_control.nodes.reference_node", "typo")]
)
def test_sim_and_reference_nodes_refuse_the_same_files(tmp_path, module, case):
    build, key, value, rule = CASES[case]
    path = build(tmp_path)
    proc = _start_node(module, path)
    assert proc.returncode == 1, proc.stderr
    _assert_one_line(proc.stderr, path, key, value, rule, marker="[FATAL] [")


def test_an_unknown_node_parameter_is_refused_and_names_the_node(tmp_path):
    proc = _start_node("quad_mrp_control.nodes.controller_node", EXPERIMENT, "-p", "odom_timout:=0.2")
    assert proc.returncode == 1, proc.stderr
    (line,) = [ln for ln in proc.stderr.splitlines() if "odom_timout" in ln]
    assert "= 0.2" in line and "controller_node" in line and "unknown parameter" in line


def _starts(module: str, path: Path, *extra: str, ready: str) -> str:
    """Start the node, wait for its ``ready`` line, end it with SIGINT; its output."""
    p = subprocess.Popen(
        [sys.executable, "-m", module, "--ros-args", "--params-file", str(path), *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        cwd=ROOT,
    )
    reader = LineReader(p.stderr)
    try:
        ok = reader.wait_for(ready, DEADLINE)
        assert ok, f"{module} did not start in {DEADLINE} s: {reader.rest(1.0)}"
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
    return reader.rest(1.0)


def test_node_parameters_of_any_node_in_a_shared_file_are_not_flagged(tmp_path):
    """A ``/**`` entry reaches every node: controller_node's odom_timeout and
    sim_node's mode in it are nobody's typo; certify ignores undotted names too."""
    d = _doc()
    d["/**"]["ros__parameters"].update({"odom_timeout": 0.3, "mode": "realtime", "use_sim_time": False})
    path = _dump(tmp_path / "shared.yaml", d)
    out = _starts("quad_mrp_control.nodes.controller_node", path, ready="ready:")
    assert "FATAL" not in out
    proc = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.certify", str(path)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=DEADLINE,
    )
    assert proc.returncode == 3, proc.stderr  # the paper's file: its reading holds


def test_a_1e300_gain_at_run_time_is_refused_with_an_answer(ros_context):
    """set_parameters with a huge finite gain: refused by the config rules (it used to
    overflow the certifier inside the callback, and the service never answered)."""
    from quad_mrp_control.nodes.controller_node import ControllerNode

    node = ControllerNode(context=ros_context, parameter_overrides=config_overrides("paper_experiment"))
    try:
        (result,) = node.set_parameters([Parameter("controller.k_p", value=1e300)])
        assert not result.successful
        assert "controller.k_p" in result.reason and "magnitude" in result.reason
        assert node.get_parameter("controller.k_p").value == 0.75
    finally:
        node.destroy_node()


# ---------------------------------------------------------------------------
# the ROS descriptors come from the core's table
# ---------------------------------------------------------------------------
def _table():
    from quad_mrp_control.core.config import TABLE

    return TABLE


@pytest.mark.parametrize("key", _table(), ids=lambda k: k.name)
def test_every_descriptor_is_generated_from_the_table(key):
    from rcl_interfaces.msg import ParameterType

    from quad_mrp_control.core.config import Integer, OneOf, PerAxis, Real, Vector
    from quad_mrp_control.ros.params import descriptor

    d = descriptor(key.name)
    assert d.name == key.name and d.description == key.description and key.doc in d.description
    assert d.additional_constraints == key.rule.text
    rule = key.rule
    if isinstance(rule, Real) and rule.bounded and not rule.optional:
        (r,) = d.floating_point_range
        assert r.step == 0.0 and not d.integer_range
        assert r.from_value == (rule.lo if rule.lo is not None else -sys.float_info.max)
        assert r.to_value == (rule.hi if rule.hi is not None else sys.float_info.max)
        text = d.additional_constraints  # ROS ranges are closed: the open end is said
        if rule.lo_open:
            assert text.startswith(("> ", "in ("))
        if rule.hi_open:
            assert text.startswith("< ") or (text.startswith("in ") and text.endswith(")"))
    else:
        assert not d.floating_point_range and not d.integer_range
    if isinstance(rule, OneOf):
        assert d.additional_constraints == "one of: " + ", ".join(rule.options)
    expected = {
        Real: ParameterType.PARAMETER_DOUBLE,
        Integer: ParameterType.PARAMETER_INTEGER,
        OneOf: ParameterType.PARAMETER_STRING,
        Vector: ParameterType.PARAMETER_DOUBLE_ARRAY,
        PerAxis: ParameterType.PARAMETER_DOUBLE,  # or 3 doubles: of dynamic type
    }
    assert d.type == expected.get(type(rule), ParameterType.PARAMETER_BOOL)
    assert d.dynamic_typing == isinstance(rule, PerAxis)


def test_an_integer_range_becomes_an_integer_range_descriptor():
    """No config key is a bounded integer yet (the supervisor's resync_count will be)."""
    from quad_mrp_control.core.config import Integer, Key
    from quad_mrp_control.ros.params import descriptor

    d = descriptor(Key("simulation.some_count", 5, "", Integer(2, 100), "", "a count"))
    (r,) = d.integer_range
    assert (r.from_value, r.to_value, r.step) == (2, 100, 1) and not d.floating_point_range
    assert d.additional_constraints == "integer in [2, 100]"


@pytest.mark.parametrize(
    "key, value, rule",
    [
        ("controller.k_v", -6.0, "must be > 0"),  # the range [0, max] refuses it
        ("controller.b_Mp", -0.1, "must be >= 0"),
        ("controller.alpha_l", 1.5, "must be in (0, 1)"),
        ("controller.alpha_l", 1.0, "must be in (0, 1)"),  # the closed ROS range takes it, the rule not
        ("controller.k_theta", 0.0, "must be > 0"),  # likewise
        ("simulation.position_noise", -1.0, "must be >= 0"),
    ],
)
def test_a_bad_override_at_declaration_is_a_config_error_naming_key_value_and_rule(
    ros_context, key, value, rule
):
    import rclpy

    from quad_mrp_control.core.config import ConfigError
    from quad_mrp_control.ros.params import declare_config

    node = rclpy.create_node(
        "declare_probe",
        context=ros_context,
        parameter_overrides=config_overrides("paper_experiment", **{key: value}),
    )
    try:
        with pytest.raises(ConfigError) as info:
            declare_config(node)
        assert info.type is ConfigError
        e = info.value
        assert (e.key, e.value, e.rule) == (key, value, rule), str(e)
        assert str(e) == f"config key '{key}' = {value!r}: {rule}"
    finally:
        node.destroy_node()


def test_a_run_time_value_outside_a_range_is_refused_naming_the_key(ros_context):
    import rclpy

    from quad_mrp_control.ros.params import declare_config

    node = rclpy.create_node(
        "range_probe", context=ros_context, parameter_overrides=config_overrides("paper_experiment")
    )
    try:
        declare_config(node)
        for key, bad in (("controller.b_Mp", -0.1), ("controller.alpha_l", 2.0), ("controller.k_p", -1.0)):
            before = node.get_parameter(key).value
            (result,) = node.set_parameters([Parameter(key, value=bad)])
            assert not result.successful and key in result.reason and str(bad) in result.reason
            assert node.get_parameter(key).value == before
        d = node.describe_parameter("controller.alpha_l")
        assert d.floating_point_range[0].to_value == 1.0 and d.additional_constraints == "in (0, 1)"
        assert node.get_parameter("envelope.K_j").value == -1.0  # unset: the trajectory's own
    finally:
        node.destroy_node()


def test_a_per_axis_level_is_a_double_or_three_and_a_bad_one_is_refused_naming_it(ros_context):
    """controller.M_theta etc. take one double or 3 (roll, pitch, yaw), at start and at run
    time; 2 doubles are refused by the config's rule, naming the key, and change nothing."""
    from quad_mrp_control.nodes.controller_node import ControllerNode

    node = ControllerNode(
        context=ros_context,
        parameter_overrides=config_overrides(
            "paper_experiment", **{"controller.M_omega": [0.05, 0.05, 0.03]}
        ),
    )
    try:
        assert node.sup.cfg.controller.M_omega == (0.05, 0.05, 0.03)
        assert node.sup.cfg.controller.M_theta == 0.3
        (result,) = node.set_parameters([Parameter("controller.M_theta", value=[0.3, 0.3, 0.2])])
        assert result.successful, result.reason
        node.sup.apply_staged()  # what the control thread does before its next step
        assert node.sup.cfg.controller.M_theta == (0.3, 0.3, 0.2)
        (result,) = node.set_parameters([Parameter("controller.M_theta", value=[0.3, 0.2])])
        assert not result.successful
        assert "controller.M_theta" in result.reason and "3 elements" in result.reason, result.reason
        assert node.sup.cfg.controller.M_theta == (0.3, 0.3, 0.2)
        (result,) = node.set_parameters([Parameter("controller.M_theta", value=0.25)])
        node.sup.apply_staged()
        assert result.successful and node.sup.cfg.controller.M_theta == 0.25
    finally:
        node.destroy_node()


# ---------------------------------------------------------------------------
# a dump of a running node (``ros2 param dump /controller_node > d.yaml``)
# ---------------------------------------------------------------------------
def _run_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, env=_env(), timeout=DEADLINE, cwd=ROOT
    )


def _dump_of_a_running_node(ctx, tmp_path: Path, namespace: str):
    """Start a ControllerNode from paper_experiment.yaml and dump it as ``ros2 param dump``
    does (over its parameter services): the file and the node's config."""
    import rclpy

    from quad_mrp_control.nodes.controller_node import ControllerNode

    node = ControllerNode(
        context=ctx, parameter_overrides=config_overrides("paper_experiment"), namespace=namespace
    )
    client = rclpy.create_node("param_dump_client", context=ctx)
    h = Harness(ctx, node, client)
    try:
        fqn = node.get_fully_qualified_name()
        doc = dump_node(h.ex, client, fqn)
        cfg = node.sup.cfg
    finally:
        h.close()
    return write_dump(tmp_path / "d.yaml", doc), fqn, cfg


@pytest.mark.parametrize("namespace", ["", "ns"])
def test_a_dump_of_a_running_controller_node_is_a_file_every_tool_takes(ros_context, tmp_path, namespace):
    """The dump holds every declared parameter, "unset" sentinels (-1.0) included, keyed by
    the node's name: certify gives the original file's certificate (it exited 2 on
    controller.min_delay_margin = -1.0), the launcher's reader (load_config) gives its
    config, and the dump loaded into a node again gives the same config and starts."""
    import rclpy
    from rclpy.context import Context

    from quad_mrp_control.core.config import load_config
    from quad_mrp_control.nodes.controller_node import ControllerNode

    path, fqn, cfg = _dump_of_a_running_node(ros_context, tmp_path, namespace)
    doc = yaml.safe_load(path.read_text())
    assert list(doc) == [fqn] and fqn == ("/ns/controller_node" if namespace else "/controller_node")
    params = doc[fqn]["ros__parameters"]
    assert params["controller"]["min_delay_margin"] == -1.0 and set(params["envelope"].values()) == {-1.0}
    assert {"use_sim_time", "start_type_description_service", "allow_uncertified", "odom_timeout"} <= set(
        params
    )

    # certify: the original file's certificate and exit status (3: the paper's reading holds)
    dumped, original = (
        _run_tool("quad_mrp_control.certify", str(path), "--json"),
        _run_tool("quad_mrp_control.certify", str(EXPERIMENT), "--json"),
    )
    assert dumped.returncode == 3, dumped.stderr
    assert original.returncode == 3, original.stderr
    assert json.loads(dumped.stdout) == json.loads(original.stdout)

    # the launcher's reader of --config (tools/orchestrator.py: load_config)
    want = load_config(EXPERIMENT)
    assert dataclasses.replace(load_config(path), name=want.name) == want
    assert dataclasses.replace(cfg, name=want.name) == want

    # the dump loaded again: rcl parses it for a node of that name, in-process ...
    ns_args = ["-r", f"__ns:=/{namespace}"] if namespace else []
    ctx = Context()
    rclpy.init(
        args=["--ros-args", "--params-file", str(path), *ns_args],
        context=ctx,
        domain_id=int(os.environ["ROS_DOMAIN_ID"]),
    )
    try:
        again = ControllerNode(context=ctx)
        try:
            assert again.get_fully_qualified_name() == fqn
            assert again.sup.cfg == cfg and again.sup.certificate.holds
        finally:
            again.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    # ... and a node started with --params-file d.yaml starts and certifies
    out = _starts("quad_mrp_control.nodes.controller_node", path, *ns_args, ready="ready:")
    assert "FATAL" not in out and "certifier: PAPER'S READING HOLDS" in out, out


def test_every_tool_refuses_a_too_large_file_with_the_same_line(tmp_path):
    """certify, scenario, the launcher and the tuner read --config with the core's reader:
    one line naming the file, its size and the bound, exit 2, nothing else done."""
    from quad_mrp_control.core.config import MAX_PARAMS_FILE_BYTES

    path = _too_large(tmp_path)
    verdict = f"'<file>' = {str(path)!r}: is {100 * 1024 * 1024} bytes, larger than a parameter file may be ({MAX_PARAMS_FILE_BYTES} bytes)"
    for args in (
        ("quad_mrp_control.certify", str(path)),
        ("quad_mrp_control.scenario", "--config", str(path), "--out", str(tmp_path / "scenario")),
        ("quad_mrp_control.launch", "--config", str(path), "--out", str(tmp_path / "run")),
        ("quad_mrp_control.tune", str(path), "--out", str(tmp_path / "tuned.yaml")),
    ):
        proc = _run_tool(*args)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        assert "Traceback" not in proc.stderr
        (line,) = proc.stderr.strip().splitlines()
        assert verdict in line, (args, line)
    assert not (tmp_path / "scenario").exists() and not (tmp_path / "run").exists()


def test_an_unknown_override_of_a_node_with_no_parameters_of_its_own_says_so(ros_context):
    """declare_config on a node that declares nothing of its own: the reason says it has
    none and lists rclpy's (no empty list)."""
    import rclpy

    from quad_mrp_control.core.config import ConfigError
    from quad_mrp_control.ros.params import declare_config

    node = rclpy.create_node(
        "bare_probe",
        context=ros_context,
        parameter_overrides=config_overrides("paper_experiment", odom_timout=0.2),
    )
    try:
        with pytest.raises(ConfigError) as info:
            declare_config(node)
        rule = info.value.rule
        assert info.value.key == "odom_timout" and "[]" not in rule
        assert "not a parameter of bare_probe (did you mean 'odom_timeout'? its own: none;" in rule, rule
    finally:
        node.destroy_node()


def test_a_dump_of_a_running_controller_node_flies_through_the_launcher(ros_context, tmp_path):
    """The launcher gives its config file to every node: a dump is keyed by the controller's
    name, where sim_node and reference_node find no entry of theirs (reference_node refused
    it, "missing"); the run's config.yaml holds the dump under '/**' and every node starts."""
    path, _, cfg = _dump_of_a_running_node(ros_context, tmp_path, "")
    env = dict(_env())
    env.pop("ROS_DOMAIN_ID", None)  # the launcher picks a domain of its own
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "quad_mrp_control.launch", "--config", str(path), "--duration", "2"]
        + ["--mode", "lockstep", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=4 * DEADLINE,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["failures"] == [] and set(s["exit_codes"].values()) == {0}
    run_cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert list(run_cfg) == ["/**"]
    from quad_mrp_control.core.config import load_config

    assert dataclasses.replace(load_config(out / "config.yaml"), name=cfg.name) == cfg
