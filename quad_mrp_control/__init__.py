"""quad_mrp_control: saturated MRP-based hybrid trajectory tracking for quadrotors.

Implements Martins, Cardeira and Oliveira, "Global trajectory tracking for
quadrotors: An MRP-based hybrid strategy with input saturation", Automatica
162 (2024) 111521. The control mathematics lives in :mod:`quad_mrp_control.core`
(plain numpy, no ROS); the ROS 2 nodes are thin shells around it.
"""

__version__ = "0.1.0"
