"""controller_node + sim_node + reference_node in one process, lockstep.

The ROS loop must fly the core's closed loop: same vehicle, same noise, the
reference rebuilt from 50 Hz samples; so it reaches and tracks the reference
as the core run does, step for step.

The simulator runs with ``lockstep_timeout = 0``: it waits for every step's
command however long the wall clock says. With the default 0.5 s timeout the run
depended on the machine's load: the three nodes share one executor, which runs a
node's ready timers before its subscriptions (the simulator's first), so when the
process was held up for more than 0.5 s between an odometry and its answer (the
controller's work and the other two nodes' callbacks in one thread, or the
process descheduled on a loaded machine), the watchdog stepped on before the
answer was taken: one lockstep timeout, then a run that departs from the core's.
Without a wall-clock timeout every step is integrated with its own command, so
the run depends on the configuration only. A lost command would stop the run
instead, and the wait for ``DURATION`` below fails naming the simulator's stats.
"""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from conftest import CONFIG_DIR, config_overrides
from nav_msgs.msg import Odometry
from node_helpers import Harness
from rclpy.qos import QoSProfile, ReliabilityPolicy

from quad_mrp_control.core import load_config
from quad_mrp_control.core.sim.closed_loop import simulate
from quad_mrp_control.nodes.controller_node import ControllerNode
from quad_mrp_control.nodes.reference_node import ReferenceNode
from quad_mrp_control.ros import convert
from sim_node.node import SimNode

pytestmark = pytest.mark.dds  # nodes or processes on a DDS domain

DURATION = 20.0  # s: the recovery from upside-down and 5 s of tracking


def test_ros_loop_reproduces_the_core_closed_loop(ros_context):
    ctx = ros_context
    sim = SimNode(
        context=ctx, parameter_overrides=config_overrides("paper_sim", mode="lockstep", lockstep_timeout=0.0)
    )
    ctl = ControllerNode(
        context=ctx,
        parameter_overrides=config_overrides("paper_sim", use_sim_time=True, odom_reliability="reliable"),
    )
    ref = ReferenceNode(context=ctx, parameter_overrides=config_overrides("paper_sim", use_sim_time=True))
    probe = rclpy.create_node("probe", context=ctx)
    truth = []
    probe.create_subscription(
        Odometry,
        "ground_truth/odom",
        truth.append,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    )
    h = Harness(ctx, sim, ctl, ref, probe)
    try:
        assert h.spin_until(lambda: sim.t >= DURATION, timeout=240.0), sim.stats()
        h.spin_for(0.2)
    finally:
        stats = sim.stats()
        h.close()
    assert stats["lockstep_timeouts"] == 0 and stats["missed_cycles"] == 0
    assert sum(ctl.sup.rejected.values()) == 0
    seen = {}
    for m in truth:
        seen[round(convert.stamp_to_sec(m.header.stamp) * 100)] = m.pose.pose.position
    n = int(DURATION * 100)
    p_ros = np.array([[seen[k].x, seen[k].y, seen[k].z] for k in range(n)])

    cfg = load_config(CONFIG_DIR / "paper_sim.yaml").with_(simulation={"flip_times": []})
    log = simulate(cfg, DURATION)
    p_core = log["p"][:n]
    diff = np.linalg.norm(p_ros - p_core, axis=1)
    assert diff.max() < 1e-3, f"ROS loop departs from the core run by {diff.max():.3g} m"
    err = np.linalg.norm(p_ros[n - 500 :] - log["pd"][n - 500 : n], axis=1)
    assert err.mean() < 0.05  # tracking again, 5 s after the recovery from upside-down
