# Holybro X500 v2 class (450/500-class, 0.5 m wheelbase) as PX4 simulates it: the paper's experiment
# trajectory, started upside down (roll -179 deg) on the trajectory start, 10 ms mocap latency.
# ROS 2 parameter file: read by quad_mrp_control.core.load_config and by every node.
#
# Sources (the [tag] in each vehicle comment):
# [px4-gz]  PX4 Gazebo models, github PX4/PX4-gazebo-models (2025), models/x500_base/model.sdf:
#           base_link 2.0 kg, Ixx = Iyy = 0.021667, Izz = 0.04 kg m²; four rotor links of 0.016077 kg
#           at (+-0.174, +-0.174, 0.06) m; models/x500/model.sdf (MulticopterMotorModel, one per rotor):
#           motorConstant 8.54858e-06 N/(rad/s)², momentConstant 0.016 m, maxRotVelocity 1000 rad/s,
#           timeConstantUp 0.0125 s, timeConstantDown 0.025 s, motorType velocity. PX4's docs list it
#           as the "X500 Quadrotor" (make px4_sitl gz_x500); its model.config describes the mesh
#           (NXP HoverGames kit), a frame of the same class.
# [std]     standard gravity 9.81 m/s², as every shipped config.
# [derived] computed here from the values above (the formula is in the comment).
# [rotorpy]  RotorPy (github spencerfolk/rotorpy), rotorpy/vehicles/crazyflie_params.py: k_d = 1.025e-6,
#            k_eta = 2.3e-8 (the rotor drag of a Crazyflie, which the X500's estimate scales).
# [declared] what the file is certified for, not a measurement (vehicle.*_uncertainty, *_drag_max,
#            wind_max): certify turns it into the robust_* conditions; the comment says what it covers.
/**:
  ros__parameters:
    controller:               # tuned by quad_mrp_control.tune (docs/tuning.md):
      # tuned by quad_mrp_control.tune from config/vehicles/x500.yaml (from a hand-made start that certifies, --sigma0 0.05) (seed 0, 1740 candidates, 604 certified, 2464 s)
      # score 34.23: tracking RMS 1.12 cm after 10 s, from upside down upright in 6.39 s and on the track (< 0.1 m) in n/a s, worst final error of 6 random starts 417350.05 cm
      # over 4 plants inside the declared uncertainty at twice the latency: tracking RMS median 16.82 cm, worst 36.11 cm; from upside down worst final error 25167.16 cm; lost 4
      # least phase margin 46.6 deg, least delay margin 197.5 ms; certified with lambda_ddot complete, iota sound
      law: mrp
      saturation: tanh
      k_p: 0.13559130617943135
      k_v: 1.396773598440301
      k_zeta: 0.08677225270815195
      k_theta:
      - 3.6406335902132203
      - 3.6406335902132203
      - 1.929809414411082
      k_omega:
      - 0.08191801523630077
      - 0.08191801523630077
      - 0.1742234101006343
      k_eps: 0.001
      M_p: 1.3363446239902723
      M_v: 1.403163377838489
      M_zeta: 0.5142030917331183
      M_theta:
      - 0.0644897267367469
      - 0.0644897267367469
      - 0.0005740502760689765
      M_omega:
      - 0.02006785825556816
      - 0.02006785825556816
      - 0.0005573472663612559
      M_eps:
      - 0.063
      - 0.063
      - 0.0063
      delta: 0.06
      alpha_l: 0.5
      b_Mp: 0.02
      d_Mtheta:
      - 0.06
      - 0.06
      - 0.006
      yaw_rate: exact
      attitude_integral: mrp
      c_eps: 0.274628720332697
      lambda_ddot: complete
      min_phase_margin: 30.0
      thrust: projected
      thrust_min: 9.06704227268551
      iota: sound
      se3_k_x: 4.5
      se3_k_v: 6.0
      se3_k_R: 1340.0
      se3_k_omega: 73.0
    vehicle:
      mass: 2.0643                            # kg [px4-gz] [derived] base_link 2.0 + 4 rotors x 0.016077
      inertia: [0.02389, 0.02389, 0.04400]    # kg m² [px4-gz] [derived] base_link + the 4 rotor links (parallel axis, about the composite CoM 1.9 mm above the base's)
      gravity: 9.81                           # m/s² [std]
      arm_length: 0.174                       # L, m [px4-gz] rotors at x, y = +-0.174 m (0.246 m center-to-rotor)
      yaw_coefficients: [0.016, 0.016, 0.016, 0.016]   # ci, m [px4-gz] momentConstant 0.016 (yaw moment / thrust)
      rotor_thrust_max: [8.5486, 8.5486, 8.5486, 8.5486]   # Ti,max, N [px4-gz] [derived] motorConstant x maxRotVelocity² = 8.54858e-6 x 1000²
      thrust_max: 34.19                       # Tmax, N [derived] 4 Ti,max = 34.194, rounded down (thrust-to-weight 34.19/(2.0643 g) = 1.69)
      torque_max: [2.974, 2.974, 0.2735]      # N m [derived] per-axis rotor capacity: 2 L Ti,max = 2.9749 (roll, pitch), 2 ci Ti,max = 0.27356 (yaw), rounded down; about hover only L min(mg, 4Ti,max - mg) = 2.43 N m is left for roll/pitch
      rotor_time_constant: 0.025              # tau_m, s [px4-gz] timeConstantDown 0.025 (timeConstantUp 0.0125): the slower of the two, one lag for both directions
      motor_model: rotor_speed                # [px4-gz] the motor model lags the rotor speed (motorType velocity), T = motorConstant w²
      mass_uncertainty: 0.03                  # [declared] the real mass within ±8 % (±165 g of battery or payload); certify: the thrust margin allows at most ±10.4 % (mass headroom), the torques need the rest
      inertia_uncertainty: 0.3                # [declared] each inertia within ±30 % (battery placement)
      parasitic_drag_max: [0.03, 0.03, 0.06]  # N s²/m², [declared] ½ ρ C_D A of a 0.05 m² frame, rounded up
      rotor_drag_max: 0.04                    # N s/(m √N), [declared] ESTIMATE, [rotorpy] Crazyflie k_d/√k_eta = 0.0068 scaled with the rotor radius (k_d/√k_eta ∝ R: 127 mm / 23 mm = 5.5), rounded up
      wind_max: 0.2                           # m/s, [declared] the draft of a motion-capture lab (mean and gust)
    trajectory:
      type: paper                             # the paper's Sec. 7 experiment: pd = (r cos ft, r sin ft, z_bar - r cos ft)
      frequency: 0.41887902047863906          # f = 2 pi / 15 rad/s (paper, Sec. 7)
      radius: 1.0                             # m (paper), not scaled: r f² = 0.18 m/s² (0.25 m/s² combined) is 4 % of the thrust margin (1.69 - 1) g = 6.8 m/s²
      z_bar: 1.5                              # m (paper, Sec. 7)
      yaw_profile: rate                       # psi_d = yaw0 + yaw_rate t (paper, Sec. 7)
      yaw0: 0.0                               # rad
      yaw_rate: 0.06981317007977318           # 2 pi / 90 rad/s (paper, Sec. 7)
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
