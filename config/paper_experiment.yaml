# Section 7 of the paper: the experiment (slow yaw psi_d = 2 pi t / 90, z_bar = 1.5 m), Table 1 gains.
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
      mass: 0.46                              # kg
      inertia: [2.24e-3, 2.90e-3, 5.30e-3]    # diag(J), kg m²
      gravity: 9.81                           # m/s²
      arm_length: 0.12                        # L, m
      yaw_coefficients: [0.14, 0.14, 0.14, 0.14]   # ci, m (large: see docs/certifier.md, rotor sufficiency)
      rotor_thrust_max: [3.0, 3.0, 3.0, 3.0]  # Ti,max, N
      thrust_max: 10.0                        # actuator limit Tmax, N (bound (40) is 9.01 N)
      torque_max: [0.55, 0.65, 0.80]          # actuator limits, N m (bounds (60): 0.49, 0.57, 0.73)
      rotor_time_constant: 0.005              # first-order rotor lag, s
    trajectory:
      type: paper                             # pd = (r cos ft, r sin ft, z_bar - r cos ft)
      frequency: 0.41887902047863906          # f = 2 pi / 15 rad/s
      radius: 1.0                             # m
      z_bar: 1.5                              # m
      yaw_profile: rate                       # psi_d = yaw0 + yaw_rate t
      yaw0: 0.0                               # rad
      yaw_rate: 0.06981317007977318           # 2 pi / 90 rad/s
    simulation:
      duration: 60.0                          # s
      control_rate: 100.0                     # Hz
      physics_rate: 1000.0                    # Hz
      initial_position: [3.5, -0.9, 0.0]      # p~(0) = (2.5, -0.9, -0.5) m
      initial_velocity: [0.0, 0.0, 0.0]
      initial_rpy_deg: [0.0, 0.0, 0.0]
      initial_angular_velocity: [0.0, 0.0, 0.0]
      force_disturbance: [0.0, 0.0, 0.0]      # dp, N (world)
      torque_disturbance: [0.0, 0.0, 0.0]     # d_theta, N m (body)
      rotor_lag: true
      noise: true
      position_noise: 0.001                   # m
      attitude_noise: 0.002                   # rad
      velocity_noise: 0.01                    # m/s
      angular_velocity_noise: 0.01            # rad/s
      seed: 7
