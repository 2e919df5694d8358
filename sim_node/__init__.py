"""sim_node: the dynamics simulator that stands in for the motion-capture rig.

The physics is :mod:`quad_mrp_control.core.sim.dynamics`; this package is the
ROS 2 shell around it (see :mod:`sim_node.node`).
"""
