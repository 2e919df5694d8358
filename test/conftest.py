"""Shared fixtures of the node tests: an isolated DDS domain and parameter files.

Every test session picks its own ROS_DOMAIN_ID (from the process id) and
discovery stays on localhost, so concurrent test runs on one machine do not
see each other's topics.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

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
