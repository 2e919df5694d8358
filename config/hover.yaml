# Hover at (0, 0, 1.5) m from an offset, tilted start; Table 1 gains.
# ROS 2 parameter file: read by quad_mrp_control.core.load_config and by every node.
/**:
  ros__parameters:
    controller:
      saturation: tanh        # tanh (paper) | algebraic | arctan
      k_p: 0.75
      k_v: 6.0
      k_zeta: 0.5
      k_theta: 12.0
      k_omega: 0.05
      k_eps: 0.001
      M_p: 1.0                # m/s
      M_v: 4.0                # m/s²
      M_zeta: 1.5             # m/s²
      M_theta: 0.3            # N m
      M_omega: 0.05           # N m
      M_eps: 0.02             # N m
      delta: 0.06             # hybrid hysteresis
      alpha_l: 0.5            # memory-quaternion lifting threshold
      b_Mp: 0.02              # bound on Γ = (R - Rd)‖up‖e3 used by (10), (22b), m/s²
      d_Mtheta: 0.017         # bound on ‖dϑ‖∞, N m (must be < M_eps)
      yaw_rate: exact         # exact | paper (ωd3 = ωr3 as printed in (42))
      attitude_integral: rate # rate (paper, ϵ̇ = kϑ ω̃) | rate_mrp | mrp (remedies, docs/scenarios.md)
      c_eps: 0.0              # MRP weight of rate_mrp / mrp, rad/s
      # flies under the paper's reading: its printed Λü and ι reproduce the paper's figures but are
      # not bounds (docs/per_axis_bounds.md); certify prints the sound reading beside it, which
      # refuses this file (51a-c, allocation_*): not a proof (docs/certifier.md, the two readings)
      lambda_ddot: printed    # printed (paper's figures) | complete (a bound; the default)
      iota: printed           # printed (paper's figures) | sound (a bound; the default)
    vehicle:
      mass: 0.46
      inertia: [2.24e-3, 2.90e-3, 5.30e-3]
      gravity: 9.81
      arm_length: 0.12
      yaw_coefficients: [0.14, 0.14, 0.14, 0.14]
      rotor_thrust_max: [3.0, 3.0, 3.0, 3.0]
      thrust_max: 10.0
      torque_max: [0.55, 0.65, 0.80]
      rotor_time_constant: 0.005
    trajectory:
      type: hover
      position: [0.0, 0.0, 1.5]
      yaw_profile: constant
      yaw0: 0.0
    simulation:
      duration: 20.0
      control_rate: 100.0
      physics_rate: 1000.0
      initial_position: [0.5, -0.5, 1.0]
      initial_velocity: [0.0, 0.0, 0.0]
      initial_rpy_deg: [30.0, 0.0, 45.0]
      initial_angular_velocity: [0.0, 0.0, 0.0]
      force_disturbance: [0.0, 0.0, 0.0]
      torque_disturbance: [0.0, 0.0, 0.0]
      rotor_lag: true
      noise: true
      seed: 3
