# Section 6 scenario with the remedy for the attitude-integral offset (attitude_integral: mrp, c_eps 0.25); otherwise identical to paper_sim.yaml. The simulation (upside-down start, disturbances, two roll flips, yaw turn at 30 s).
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
      attitude_integral: mrp  # remedy: ϵ̇ = kϑ c_eps ϑ̃ (paper: rate)
      c_eps: 0.25             # 0.5 oscillates for some noise seeds, 1.0 always (docs/scenarios.md)
      # flies under the paper's reading: its printed Λü and ι reproduce the paper's figures but are
      # not bounds (docs/per_axis_bounds.md); certify prints the sound reading beside it, which
      # refuses this file (51a-c, allocation_*): not a proof (docs/certifier.md, the two readings)
      lambda_ddot: printed    # printed (paper's figures) | complete (a bound; the default)
      iota: printed           # printed (paper's figures) | sound (a bound; the default)
    vehicle:
      mass: 0.46
      inertia: [2.24e-3, 2.90e-3, 5.30e-3]
      gravity: 9.81
      arm_length: 0.15
      yaw_coefficients: [0.17, 0.17, 0.17, 0.17]
      rotor_thrust_max: [4.0, 4.0, 4.0, 4.0]
      thrust_max: 10.0                        # bound (40): 9.01 N
      torque_max: [0.90, 1.10, 1.30]          # the yaw turn (peak 1.1 pi^2 rad/s) raises bounds (60)
      rotor_time_constant: 0.005
    trajectory:
      type: paper
      frequency: 0.41887902047863906          # 2 pi / 15 rad/s
      radius: 1.0
      z_bar: 4.5
      yaw_profile: tanh_turn                  # psi_d = yaw0 - pi (1 + tanh(gain (t - time)))
      yaw0: 0.0
      yaw_turn_time: 30.0                     # s
      yaw_turn_gain: 3.455751918948773        # 1.1 pi 1/s
    simulation:
      duration: 45.0
      control_rate: 100.0
      physics_rate: 1000.0
      initial_position: [0.0, 0.0, 5.0]
      initial_velocity: [0.0, 0.0, 0.0]
      initial_rpy_deg: [-179.0, 0.0, 100.0]
      initial_angular_velocity: [0.0, 0.0, 0.0]
      force_disturbance: [0.207, 0.2415, 0.552]   # m M_zeta (0.3, 0.35, 0.8) N
      torque_disturbance: [-0.016, -0.014, -0.014] # M_eps (-0.8, -0.7, -0.7) N m
      rotor_lag: true
      noise: true
      position_noise: 0.001
      attitude_noise: 0.002
      velocity_noise: 0.01
      angular_velocity_noise: 0.01
      seed: 1
      flip_times: [10.0, 20.0]                # s: 360 deg roll flips, position loop bypassed
      flip_duration: 1.0                      # s (peak rate 11.8 rad/s < Λω = 12.9)
      flip_axis: roll
