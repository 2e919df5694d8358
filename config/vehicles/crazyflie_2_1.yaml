# Bitcraze Crazyflie 2.1 (brushed 7x16 mm motors, stock "legacy" propellers): the paper's experiment
# trajectory, started upside down (roll -179 deg) on the trajectory start, 10 ms mocap latency.
# ROS 2 parameter file: read by quad_mrp_control.core.load_config and by every node.
#
# Sources (the [tag] in each vehicle comment):
# [cf-fw]    Bitcraze crazyflie-firmware, src/platform/interface/platform_defaults_cf2.h (cf2 platform,
#            i.e. Crazyflie 2.0/2.1; values of Nov. 2025): CF_MASS 0.029 kg, ARM_LENGTH 0.046 m
#            (center to motor; src/modules/src/power_distribution_quadrotor.c allocates with
#            0.707106781 * ARM_LENGTH, the L of this package), and for CONFIG_CRAZYFLIE_LEGACY_PROPELLERS
#            THRUST_MAX 0.12 N per motor, THRUST2TORQUE 0.007350862856566459 m.
# [cf-docs]  Bitcraze, crazyflie-firmware docs/functional-areas/pwm-to-thrust.md ("PWM to Thrust"):
#            about 58 g total thrust at 93.75 % PWM on a bench supply.
# [foerster] J. Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", BSc thesis,
#            ETH Zurich (IDSC), 2015: J = diag(1.395e-5, 1.436e-5, 2.173e-5) kg m².
# [cf-sim]   Bitcraze crazyflie-simulation, simulator_files/gazebo/crazyflie/model.sdf (2024 system
#            identification): body 0.025 kg, Ixx 1.657e-5, Iyy 1.666e-5, Izz 2.926e-5; rotors at
#            (+-0.031, +-0.031) m; momentConstant 0.005964552 (Förster's torque/thrust ratio).
# [rotorpy]  RotorPy (github spencerfolk/rotorpy), rotorpy/vehicles/crazyflie_params.py: tau_m = 0.072 s,
#            a first-order rotor-speed lag (its header cites Förster 2015 and Eschmann et al. 2024,
#            "Data-Driven System Identification of Quadrotors Subject to Motor Delays").
# [std]      standard gravity 9.81 m/s², as every shipped config.
# [derived]  computed here from the values above (the formula is in the comment).
# [declared] what the file is certified for, not a measurement (vehicle.*_uncertainty, *_drag_max,
#            wind_max): certify turns it into the robust_* conditions; the comment says what it covers.
/**:
  ros__parameters:
    controller:               # tuned by quad_mrp_control.tune (docs/tuning.md):
      # tuned by quad_mrp_control.tune from config/vehicles/crazyflie_2_1.yaml (from a hand-made start that certifies, --sigma0 0.05) (seed 0, 1656 candidates, 699 certified, 2461 s)
      # score 1.814: tracking RMS 1.18 cm after 10 s, from upside down upright in 2.40 s and on the track (< 0.1 m) in n/a s, worst final error of 6 random starts 57.93 cm
      # over 4 plants inside the declared uncertainty at twice the latency: tracking RMS median 16.65 cm, worst 26.08 cm; from upside down worst final error 21.58 cm; lost 0
      # least phase margin 40.3 deg, least delay margin 165.1 ms; certified with lambda_ddot complete, iota sound
      law: mrp
      saturation: tanh
      k_p: 0.21037500592032574
      k_v: 1.464045344090913
      k_zeta: 0.29142483980635864
      k_theta:
      - 0.002058528580346689
      - 0.0021190301371884195
      - 0.0027779639124960796
      k_omega:
      - 5.813085804628758e-05
      - 5.9839363551590654e-05
      - 0.00010487841741733042
      k_eps: 0.001
      M_p: 2.05861873113159
      M_v: 2.163113419763933
      M_zeta: 0.7580593131966643
      M_theta:
      - 0.00031345699068979305
      - 0.00031345699068979305
      - 1.3465734267069551e-05
      M_omega:
      - 0.00010971248327975799
      - 0.00010971248327975799
      - 2.430675004254056e-05
      M_eps:
      - 0.00021
      - 0.00021
      - 2.1000000000000002e-05
      delta: 0.06
      alpha_l: 0.5
      b_Mp: 0.02
      d_Mtheta:
      - 0.0002
      - 0.0002
      - 2.0e-05
      yaw_rate: exact
      attitude_integral: mrp
      c_eps: 0.6560475928386771
      lambda_ddot: complete
      min_phase_margin: 30.0
      thrust: projected
      thrust_min: 0.08667010754347745
      iota: sound
      se3_k_x: 4.5
      se3_k_v: 6.0
      se3_k_R: 1340.0
      se3_k_omega: 73.0
    vehicle:
      mass: 0.029                             # kg [cf-fw] CF_MASS 0.029 (Bitcraze's spec sheet: 27 g take-off weight, + mocap markers)
      inertia: [1.395e-5, 1.436e-5, 2.173e-5] # kg m² [foerster] measured (Sec. 2); [cf-sim] gives (1.657e-5, 1.666e-5, 2.926e-5)
      gravity: 9.81                           # m/s² [std]
      arm_length: 0.03253                     # L, m [cf-fw] 0.707106781 ARM_LENGTH = 0.707 x 0.046 ([cf-sim] rotors at +-0.031)
      yaw_coefficients: [0.00735, 0.00735, 0.00735, 0.00735]   # ci, m [cf-fw] THRUST2TORQUE (legacy propellers) 0.00735; Förster's 0.00596 in [cf-sim]
      rotor_thrust_max: [0.12, 0.12, 0.12, 0.12]               # Ti,max, N [cf-fw] THRUST_MAX 0.12 (legacy propellers, held over the battery's range); [cf-docs] 0.142 on a bench supply
      thrust_max: 0.48                        # Tmax, N [derived] 4 Ti,max (thrust-to-weight 0.48/(0.029 g) = 1.69; [cf-docs] 58 g: 2.0 at full battery)
      torque_max: [0.007807, 0.007807, 0.001764]   # N m [derived] per-axis rotor capacity: 2 L Ti,max = 0.0078072 (roll, pitch), 2 ci Ti,max = 0.001764 (yaw), rounded down; about hover only L min(mg, 4Ti,max - mg) = 0.0064 N m is left for roll/pitch
      rotor_time_constant: 0.072              # tau_m, s [rotorpy] crazyflie_params.py tau_m (brushed motors: slow)
      motor_model: rotor_speed                # [rotorpy] first-order lag of the rotor speed, Ti = k_eta wi²
      mass_uncertainty: 0.04                  # [declared] the real mass within ±4 % (RotorPy's Crazyflie: 0.030 kg, +3.4 %); certify: the thrust margin allows at most ±9.5 % (mass headroom), the torques and the margins need the rest; ±10 % does not fit 0.12 N rotors
      inertia_uncertainty: 0.35               # [declared] each inertia within ±35 % ([cf-sim] and RotorPy's Izz 2.89e-5 are +35 % and +33 % of [foerster]'s)
      parasitic_drag_max: [0.001, 0.001, 0.002]   # N s²/m², [declared] ½ ρ C_D A of the 3 x 5 cm body, rounded up ([rotorpy] c_D = 0)
      rotor_drag_max: 0.007                   # N s/(m √N), [declared] [rotorpy] k_d/√k_eta = 1.025e-6/√2.3e-8 = 0.0068, rounded up (its induced inflow k_z/√k_eta = 0.0050 is vertical)
      wind_max: 0.2                           # m/s, [declared] the draft of a motion-capture lab (mean and gust)
    trajectory:
      type: paper                             # the paper's Sec. 7 experiment: pd = (r cos ft, r sin ft, z_bar - r cos ft)
      frequency: 0.41887902047863906          # f = 2 pi / 15 rad/s (paper, Sec. 7)
      radius: 1.0                             # m (paper), not scaled: r f² = 0.18 m/s² (0.25 m/s² combined) is 4 % of the thrust margin (1.69 - 1) g = 6.7 m/s²; the 2 m circle fits a mocap lab
      z_bar: 1.5                              # m (paper, Sec. 7): z in [0.5, 2.5] m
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
