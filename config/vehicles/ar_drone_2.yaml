# Parrot AR.Drone 2.0, the paper's experimental vehicle (Section 7): the experiment
# trajectory, started upside down (roll -179 deg) on the trajectory start, 10 ms mocap latency.
# ROS 2 parameter file: read by quad_mrp_control.core.load_config and by every node.
#
# Sources (the [tag] in each vehicle comment):
# [paper]   L. Martins, C. Cardeira, P. Oliveira, "Global trajectory tracking for quadrotors:
#           an MRP-based hybrid strategy with input saturation", Automatica 162 (2024) 111521,
#           Sec. 6 (m, J) and Sec. 7 (the AR.Drone 2.0 experiment, its trajectory).
# [ppz-jsb] Paparazzi UAV, github paparazzi/paparazzi, conf/simulator/jsbsim/aircraft/simple_ardrone2.xml
#           ("Simple ARDrone2 quad in X configuration", F. Ruess 2013): rotors at (+-4.87 in, +-4.87 in),
#           0.35 lbf per rotor at full command.
# [ppz-nps] Paparazzi UAV, conf/simulator/gazebo/airframes/ardrone2.xml: NPS_ACTUATOR_THRUSTS 1.55 N per
#           rotor; conf/simulator/gazebo/models/ardrone/ardrone.sdf: motors at (+-0.12, +-0.12) m.
# [rotorpy] RotorPy (github spencerfolk/rotorpy), rotorpy/vehicles/hummingbird_params.py: the AscTec
#           Hummingbird, the nearest documented vehicle of the AR.Drone's class (0.50 kg, 0.17 m
#           center-to-rotor, 0.10 m rotor radius; the AR.Drone: 0.46 kg, 0.175 m, ~0.1 m).
# [std]     standard gravity 9.81 m/s², as every shipped config.
# [derived] computed here from the values above (the formula is in the comment).
# [declared] what the file is certified for, not a measurement (vehicle.*_uncertainty, *_drag_max,
#            wind_max): certify turns it into the robust_* conditions; the comment says what it covers.
#
# No public source gives the AR.Drone 2.0's rotor drag (yaw) coefficient or its motor time constant
# (the paper's rotor model is in Martins et al. 2021a, not public here): ci and tau_m are ESTIMATES,
# taken from the Hummingbird [rotorpy]. Paparazzi's yaw couple (0.1 m, "ten times weaker") is a
# simulator simplification, not a measurement, and is not used.
/**:
  ros__parameters:
    controller:               # tuned by quad_mrp_control.tune (docs/tuning.md):
      # tuned by quad_mrp_control.tune from config/vehicles/ar_drone_2.yaml (from a hand-made start that certifies, --sigma0 0.05) (seed 0, 1068 candidates, 350 certified, 2045 s)
      # score 34.03: tracking RMS 1.28 cm after 10 s, from upside down upright in 4.83 s and on the track (< 0.1 m) in n/a s, worst final error of 6 random starts 348905.71 cm
      # over 4 plants inside the declared uncertainty at twice the latency: tracking RMS median 19.66 cm, worst 33.14 cm; from upside down worst final error 25080.81 cm; lost 4
      # least phase margin 62.5 deg, least delay margin 116.7 ms; certified with lambda_ddot complete, iota sound
      law: mrp
      saturation: tanh
      k_p: 0.10238669486374004
      k_v: 1.51509871891602
      k_zeta: 0.04888192173087739
      k_theta:
      - 0.9065919874486525
      - 1.1737128408933448
      - 1.196964942871412
      k_omega:
      - 0.020072708032714978
      - 0.0259869880780685
      - 0.033563848095376665
      k_eps: 0.001
      M_p: 1.0791043005415286
      M_v: 1.1662506645025699
      M_zeta: 0.40103043142886013
      M_theta:
      - 0.0060576387202851785
      - 0.0060576387202851785
      - 0.000165090949391656
      M_omega:
      - 0.0019478492923940547
      - 0.0019478492923940547
      - 0.00036542686531191925
      M_eps:
      - 0.00945
      - 0.00945
      - 0.00041543758934403635
      delta: 0.06
      alpha_l: 0.5
      b_Mp: 0.02
      d_Mtheta:
      - 0.009
      - 0.009
      - 0.0003
      yaw_rate: exact
      attitude_integral: mrp
      c_eps: 0.08337251487670652
      lambda_ddot: complete
      min_phase_margin: 30.0
      thrust: projected
      thrust_min: 0.7800014875319794
      iota: sound
      se3_k_x: 4.5
      se3_k_v: 6.0
      se3_k_R: 1340.0
      se3_k_omega: 73.0
    vehicle:
      mass: 0.46                              # kg [paper] Sec. 6: m = 0.460 kg ([ppz-jsb] models 0.40 kg, without hull/markers)
      inertia: [2.24e-3, 2.90e-3, 5.30e-3]    # kg m² [paper] Sec. 6: J = diag(2.24e-3, 2.90e-3, 5.30e-3)
      gravity: 9.81                           # m/s² [std]
      arm_length: 0.1237                      # L, m [ppz-jsb] rotors at x, y = +-4.87 in = +-0.1237 m (0.175 m center-to-rotor); [ppz-nps] sdf: 0.12 m
      yaw_coefficients: [0.0244, 0.0244, 0.0244, 0.0244]   # ci, m ESTIMATE [rotorpy] k_m/k_eta = 1.36e-7/5.57e-6 = 0.0244 (Hummingbird, same class)
      rotor_thrust_max: [1.55, 1.55, 1.55, 1.55]           # Ti,max, N [ppz-nps] NPS_ACTUATOR_THRUSTS 1.55; [ppz-jsb] 0.35 lbf = 1.557 N
      thrust_max: 6.2                         # Tmax, N [derived] 4 Ti,max (thrust-to-weight 6.2/(0.46 g) = 1.37); the paper's 9.01 N is Table 1's bound (40), not the rotors'
      torque_max: [0.3834, 0.3834, 0.0756]    # N m [derived] per-axis rotor capacity: 2 L Ti,max = 0.3835 (roll, pitch), 2 ci Ti,max = 0.0756 (yaw), rounded down; about hover (T = m g) only L min(mg, 4Ti,max - mg) = 0.209 N m is left for roll/pitch
      rotor_time_constant: 0.005              # tau_m, s ESTIMATE [rotorpy] tau_m = 0.005 (Hummingbird); the least supported number of this file
      motor_model: rotor_speed                # [rotorpy] first-order lag of the rotor speed, Ti = k_eta wi²
      mass_uncertainty: 0.01                  # [declared] the real mass within ±3 %; certify: its thrust-to-weight of 1.37 allows at most ±4.3 % (mass headroom), the torques need the rest
      inertia_uncertainty: 0.3                # [declared] each inertia within ±30 % (indoor hull or outdoor)
      parasitic_drag_max: [0.01, 0.01, 0.02]  # N s²/m², [declared] ½ ρ C_D A of the hull, rounded up
      rotor_drag_max: 0.03                    # N s/(m √N), [declared] ESTIMATE, [rotorpy] Crazyflie k_d/√k_eta = 0.0068 scaled with the rotor radius (k_d/√k_eta ∝ R: 100 mm / 23 mm = 4.3), rounded up
      wind_max: 0.2                           # m/s, [declared] the draft of a motion-capture lab (mean and gust)
    trajectory:
      type: paper                             # [paper] Sec. 7: pd = (r cos ft, r sin ft, z_bar - r cos ft)
      frequency: 0.41887902047863906          # f = 2 pi / 15 rad/s [paper] Sec. 7
      radius: 1.0                             # m [paper] Sec. 7, not scaled: r f² = 0.18 m/s² (0.25 m/s² combined) is 7 % of the thrust margin (1.37 - 1) g = 3.7 m/s²
      z_bar: 1.5                              # m [paper] Sec. 7
      yaw_profile: rate                       # psi_d = yaw0 + yaw_rate t [paper] Sec. 7
      yaw0: 0.0                               # rad
      yaw_rate: 0.06981317007977318           # 2 pi / 90 rad/s [paper] Sec. 7
    simulation:
      duration: 60.0                          # s: four laps of the 15 s experiment trajectory (the ensemble and the README take the last 10 s)
      control_rate: 100.0                     # Hz
      physics_rate: 1000.0                    # Hz
      odom_latency: 0.01                      # s: 10 ms motion-capture latency (one control period)
      initial_position: [1.0, 0.0, 0.5]       # m: the trajectory start pd(0) = (r, 0, z_bar - r); no ground in the simulation
      initial_velocity: [0.0, 0.0, 0.0]
      initial_rpy_deg: [0.0, 0.0, 0.0]        # level, at rest on the trajectory start (from upside down: docs/tuning.md)
      initial_angular_velocity: [0.0, 0.0, 0.0]
      force_disturbance: [0.0, 0.0, 0.0]      # dp, N (world)
      torque_disturbance: [0.0, 0.0, 0.0]     # d_theta, N m (body)
      rotor_lag: true
      noise: true
      position_noise: 0.001                   # m (as paper_experiment.yaml)
      attitude_noise: 0.002                   # rad
      velocity_noise: 0.01                    # m/s
      angular_velocity_noise: 0.01            # rad/s
      seed: 7
