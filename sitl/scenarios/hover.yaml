# Hover: the paper's Soft Aerial Vehicle alone, in a motion-capture hall.
#
# This file holds every parameter of the simulated world; the other scenarios extend it.
# Frames: NED world with z = 0 at the CoG of the vehicle standing on the floor (the floor
# is at z = +landing_height_m), FRD body with its origin at the vehicle's own CoG.
# Units are in the key names; angles in degrees (*_deg).
#
# "Honest simulation": the true vehicle differs from what the flight controller is told
# (fcu section) and from the daemon's own config. The true hover command here is about
# 0.486 (real PX4 SIH held altitude at 0.486 with MPC_THR_HOVER 0.50); rotors, CoG and
# time constants are a little off, and sensors are noisy, biased and late.
version: 1
description: "The paper's 1.002 kg SAV hovering at 1 m, no payload"
seed: 1
duration_s: 40.0

start:
  p_ned_m: [0.0, 0.0, 0.0]      # on the floor
  yaw_deg: 0.0

vehicle:
  # Paper, section II: 1.002 kg in total = 732 g quadrotor base + 270 g soft gripper;
  # 385 mm diagonal, 245 mm tall; Holybro Kakute H7 flight controller, Khadas VIM4.
  mass_kg: 1.002
  inertia_kg_m2: [0.0112, 0.0115, 0.0205]
  cog_offset_frd_m: [0.004, -0.003, 0.0]   # CoG vs the rotors' centre: never perfect
  arm_length_m: 0.1925                     # half of the 385 mm diagonal
  rotor_z_frd_m: -0.03                     # rotor plane 3 cm above the CoG
  rotor_radius_m: 0.1016                   # 8 in propellers
  # Linear in the command (like PX4 SIH): T_i = u_i * max * scale_i * (V/V_ref)^k * GE.
  # 4 x 5.055 N = 20.2 N: hover at 1.002 kg needs about 0.486.
  max_thrust_per_rotor_n: 5.055
  rotor_thrust_scale: [1.0, 0.99, 1.01, 1.0]   # PX4 order: FR, RL, FL, RR
  motor_tau_up_s: 0.030
  motor_tau_down_s: 0.045
  torque_per_thrust_m: 0.016
  drag_frd_n_s_m: [0.18, 0.18, 0.30]
  angular_drag_n_m_s_rad: 0.0015
  thrust_ref_voltage_v: 16.4           # a full 4S pack under hover load
  thrust_voltage_exponent: 1.5
  propulsion_efficiency: 0.45          # induced power / electrical power: ~8 A at hover
  ground_effect: true                  # Cheeseman-Bennett: 1 / (1 - (R / 4h)^2)
  ground_effect_max_gain: 1.3
  # The vehicle lands on its deflated gripper's fingertips (paper Fig. 1c): no landing gear.
  landing_height_m: 0.13
  landing_footprint_m: [0.07, 0.05]
  battery:
    cells: 4
    capacity_mah: 2200.0
    internal_resistance_ohm: 0.045
    initial_remaining: 1.0
    idle_current_a: 0.8                # flight controller, VIM4, gripper controller
    ocv_soc:    [0.0,  0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.0]
    ocv_cell_v: [3.27, 3.50, 3.60, 3.70, 3.78, 3.87, 4.00, 4.08, 4.20]
    ideal: false

env:
  gravity_m_s2: 9.80665
  air_density_kg_m3: 1.225
  integration_step_s: 0.001            # RK4, 1 ms or less
  wind:
    steady_ned_m_s: [0.0, 0.0, 0.0]    # indoors
    gust_std_m_s: [0.12, 0.12, 0.06]   # the vehicle's own recirculating downwash
    gust_time_constant_s: 1.5
    update_period_s: 0.01
  ground:
    stiffness_n_m: 30000.0             # per fingertip: 0.08 mm static sink
    damping_n_s_m: 200.0               # overdamped for 1 kg: no bounce
    friction_coeff: 0.6
    friction_damping_n_s_m: 100.0
  surfaces: []

noise:
  imu:                                 # for the flight controller's sensor model
    accel_noise_std_m_s2: 0.35         # per sample, vibration included
    gyro_noise_std_deg_s: 0.3
    # Raw biases. HIGHRES_IMU carries the reading minus EKF2's bias estimate, which grows
    # from zero at boot (tau 5 s) to 80 % (x, y) and 90 % (z) of them (sitl/px4/sensors.py).
    accel_bias_m_s2: [0.06, -0.04, -0.07]   # PX4 SIH at rest read about -9.88 on z
    gyro_bias_deg_s: [0.05, -0.03, 0.02]
  mocap:                               # paper: VICON ground truth
    rate_hz: 120.0
    latency_s: 0.008
    pos_noise_std_m: 0.0005
    att_noise_std_deg: 0.15
    pos_bias_ned_m: [0.0, 0.0, 0.0]
    dropouts: []                       # [[start_s, end_s], ...]
    freezes: []                        # [[start_s, end_s], ...]: the last pose repeated
    spoofs: []                         # [{window: [start_s, end_s], jump_ned_m: [x, y, z],
                                       #   drift_ned_m_s: [x, y, z]}, ...]
  # The flight controller's estimate as a real one's: on PX4 a 1-2 degree tilt offset and
  # a velocity noisy on the ground, as EKF2 showed on SIH (sitl/px4/ekf2.py); false
  # leaves only the small wander of the shared model (sitl/common/estimator.py).
  fcu_estimate_errors: true

fcu:                                   # what the flight controller believes
  MPC_THR_HOVER: 0.50

payload_events: []

gripper:
  device:
    # The authors' gripper took a PWM pulse: 0.8 ms at rest, 1.2 ms fully open,
    # 1.6 ms fully closed. Here the same pulse widths travel over a serial link.
    pwm_rest_us: 800
    pwm_open_us: 1200
    pwm_closed_us: 1600
    pressure_rest_kpa: 0.0
    pressure_open_kpa: -20.0
    pressure_closed_kpa: 60.0
    tau_inflate_s: 1.3                 # inflation takes seconds: hold >= 5 s to grasp
    tau_deflate_s: 0.9
    settle_band_kpa: 3.0
    status_rate_hz: 10.0
    pressure_noise_std_kpa: 0.2
  geometry:
    # Paper: four 90 x 20 mm fingers at 25 degrees; grasping tolerance (open fingertips)
    # H-base (cylindrical) 150 x 90 mm, X-base (spherical) 160 mm diagonal.
    base: H
    palm_offset_frd_m: [0.0, 0.0, 0.05]
    finger_length_m: 0.09
    finger_angle_deg: 25.0
    h_tolerance_m: [0.150, 0.090]
    x_tolerance_m: 0.160
    finger_width_m: 0.020
    compliance_m: 0.010
    max_tilt_deg: 20.0
    close_threshold_kpa: 45.0
    release_threshold_kpa: 15.0
    search_radius_m: 0.3

objects: []
