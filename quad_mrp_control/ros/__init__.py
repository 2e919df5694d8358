"""The ROS 2 shell: message conversion, parameters and QoS shared by the nodes.

Nothing here does control math; the nodes call :mod:`quad_mrp_control.core`.
"""
