"""Shared fixtures of the node tests: an isolated DDS domain and parameter files.

The suite sets every environment variable it needs itself, whatever the shell
that runs it has (or lacks):

* ROS_DOMAIN_ID: the session's own (from the process id), never the shell's,
  so that a test run does not join the domain of a rig or of another run;
* ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: nothing leaves this machine;
* AMENT_PREFIX_PATH: the ROS wheels installed in this interpreter's prefix
  are an ament prefix (``share/ament_index``) that the wheels do not put on
  the path; a sourced Jazzy install keeps its own entries ahead of it.

Child processes inherit these through ``os.environ``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ["ROS_DOMAIN_ID"] = str(120 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _hold_domain_lock(domain: int):
    """A shared lock on the launcher's lock file of this session's domain, held while the
    session runs: a launcher choosing a free domain for itself passes this one over."""
    import fcntl

    try:
        from quad_mrp_control.tools.orchestrator import lock_dir

        d = lock_dir()
        d.mkdir(parents=True, exist_ok=True)
        f = open(d / f"domain-{domain}.lock", "a")
        fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return f
    except (OSError, ImportError):
        return None  # no lock directory here: discovery still decides


_DOMAIN_LOCK = _hold_domain_lock(int(os.environ["ROS_DOMAIN_ID"]))
if (Path(sys.prefix) / "share" / "ament_index").is_dir():
    _prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if not any(Path(p).resolve() == Path(sys.prefix).resolve() for p in _prefixes):
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(_prefixes + [sys.prefix])

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def config_overrides(name: str, **extra):
    """rclpy Parameters of ``config/<name>.yaml`` (the ``/**`` entry) plus ``extra``."""
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    params = parameter_dict_from_yaml_file(str(CONFIG_DIR / f"{name}.yaml"), use_wildcard=True)
    out = {k: Parameter.from_parameter_msg(v) for k, v in params.items()}
    for k, v in extra.items():
        out[k] = Parameter(k, value=v)
    return list(out.values())


@pytest.fixture
def ros_context():
    """An initialised rclpy Context on this session's domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    yield ctx
    rclpy.try_shutdown(context=ctx)
