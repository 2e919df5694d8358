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
      # tuned by quad_mrp_control.tune from config/vehicles/ar_drone_2.yaml (seed 0, 816 candidates, 265 certified, 604 s)
      # score 16.34: tracking RMS 0.65 cm after 10 s, from upside down upright in 2.01 s and on the track (< 0.1 m) in inf s, worst final error of 6 random starts 13096.86 cm
      # least phase margin 39.4 deg, least delay margin 92.2 ms; certified with lambda_ddot complete, iota sound
      law: mrp
      saturation: tanh
      k_p: 0.1173345195405393
      k_v: 2.0106493768684324
      k_zeta: 0.09342716009375024
      k_theta: [0.33053599873310624, 0.4279260697883965, 3.524411433834536]
      k_omega: [0.006304321858207137, 0.008161845262857455, 0.03614280701969269]
      k_eps: 0.001
      M_p: 0.9965150144842455
      M_v: 1.0579616410757737
      M_zeta: 0.02018644571513119
      M_theta: [0.0726006267688531, 0.0726006267688531, 0.0015385490658224542]
      M_omega: [0.024400903379043673, 0.024400903379043673, 0.0005291638621344362]
      M_eps: [0.00945, 0.00945, 0.00945]
      delta: 0.06
      alpha_l: 0.5
      b_Mp: 0.02
      d_Mtheta: [0.009, 0.009, 0.0003]
      yaw_rate: exact
      attitude_integral: mrp
      c_eps: 0.0755941558635872
      lambda_ddot: complete
      thrust: projected
      min_phase_margin: 30.0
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
