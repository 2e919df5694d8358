"""reference_node: the whole trajectory once, then moving windows cut from its serialized bytes."""

import numpy as np
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from conftest import config_overrides
from quad_mrp_control.reference_node import ReferenceNode
from quad_mrp_control.ros import convert


def _points(data):
    msg = deserialize_message(data, MultiDOFJointTrajectory)
    return msg, convert.trajectory_to_points(msg, "world")


def test_windows_inside_and_past_the_horizon_hold_the_trajectory_samples(ros_context):
    node = ReferenceNode(context=ros_context, parameter_overrides=config_overrides(
        "paper_sim", start_time=0.0, horizon=4.0, window_rate=0.0))
    try:
        h = 1.0 / node.p["sample_rate"]
        for tau0, tau1 in ((0.9, 3.0), (2.0, 4.0), (3.5, 6.0), (7.0, 8.0)):   # inside, across, past
            msg, pts = _points(node.publish_span(tau0, tau1))
            k = np.arange(int(np.floor(tau0 / h)), int(np.ceil(tau1 / h)) + 1)
            np.testing.assert_allclose(pts.t, k * h, rtol=0, atol=1e-9)
            assert msg.header.frame_id == "world" and list(msg.joint_names) == ["base_link"]
            for i in (0, len(k) // 2, len(k) - 1):
                r = node.traj.sample(k[i] * h)
                np.testing.assert_allclose(pts.position[i], r.position, rtol=0, atol=1e-12)
                np.testing.assert_allclose(pts.velocity[i], r.velocity, rtol=0, atol=1e-12)
                np.testing.assert_allclose(pts.rotation[i], r.rotation, rtol=0, atol=1e-9)
        assert node.n_published == 5                                              # the whole one too
    finally:
        node.destroy_node()
