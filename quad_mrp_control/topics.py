"""The package's topics in one table (no ROS import): what the controller publishes on its
``~/`` debug topics, and what a full recording of a vehicle holds, with the message types.

Relative names take the vehicle's namespace; absolute ones (``/diagnostics``, ``/clock``)
do not (the launcher remaps a namespaced vehicle's ``/clock`` to ``<ns>/clock``). The
recorder records these by default, ``analyze`` reads them, the controller publishes the
debug vectors from the :class:`~quad_mrp_control.core.law.controller.LawTerms` attributes named
here.
"""

from __future__ import annotations

ODOMETRY = "nav_msgs/msg/Odometry"
TRAJECTORY = "trajectory_msgs/msg/MultiDOFJointTrajectory"
WRENCH = "geometry_msgs/msg/WrenchStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
VECTOR3 = "geometry_msgs/msg/Vector3Stamped"
QUATERNION = "geometry_msgs/msg/QuaternionStamped"
INT8 = "std_msgs/msg/Int8"
UINT32 = "std_msgs/msg/UInt32"
STRING = "std_msgs/msg/String"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"

# the six saturation terms of the law, (13)-(19) and (45)-(48)
SIGMAS = ("sigma_p", "sigma_theta", "sigma_v", "sigma_omega", "sigma_zeta", "sigma_eps")
# controller ~/ vector topic: the LawTerms attribute it carries (p̃ world, ϑ̃, ωd body)
DEBUG_VECTORS: dict[str, str] = {
    **{k: k for k in SIGMAS},
    "position_error": "p_err",
    "mrp_error": "theta_err",
    "desired_angular_velocity": "omega_d",
}

# a full recording of one vehicle: topic → message type
RECORDED_TOPICS: dict[str, str] = {
    "odom": ODOMETRY,
    "ground_truth/odom": ODOMETRY,
    "reference": TRAJECTORY,
    "cmd_wrench": WRENCH,
    "cmd_rotor_thrusts": JOINT_STATE,
    **{f"controller_node/{k}": VECTOR3 for k in DEBUG_VECTORS},
    "controller_node/desired_attitude": QUATERNION,
    "controller_node/mrp_set": INT8,
    "controller_node/jumps": UINT32,
    "controller_node/mode": STRING,
    "/diagnostics": DIAGNOSTICS,
    "/clock": CLOCK,
}
