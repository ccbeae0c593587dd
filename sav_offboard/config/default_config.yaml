# sav-offboard: the packaged default configuration, for the built-in SITL.
# Every key is described in docs/config.md. Units are in the key names; angles in degrees.
# Positions are absolute in the mocap / FCU local NED frame: an altitude a means z = -a.
version: 1

fcu:
  url: udpin:0.0.0.0:14540      # PX4 (and the SITL) send the onboard link to 14540
  sysid: 1                      # the vehicle's system id (PX4 ignores other onboard ids)
  compid: 191                   # MAV_COMP_ID_ONBOARD_COMPUTER
  target_sysid: 1
  autopilot: auto               # auto | px4 | ardupilot
  hover_thrust: from_fcu        # read MPC_THR_HOVER / MOT_THST_HOVER, or a number 0.05..0.95
  hover_thrust_fallback: 0.31
  heartbeat_timeout_s: 3.5       # three 1 Hz heartbeats missed: the FCU link is lost
  heartbeat_wait_s: 30.0        # start-up gives up without a heartbeat by then (exit 3)
  ekf_origin_deg_m: [22.3045, 114.1794, 10.0]   # lat, lon, alt of NED 0 (ArduPilot's EKF)

mocap:
  url: udpin:0.0.0.0:14560      # the mocap bridge (the SITL's mocap source) sends here
  stale_s: 0.5                  # older pose: mocap lost (hold, then land)
  forward_to_fcu: true          # also feed it to the FCU's EKF as vision
  allow_senders: []             # IP addresses taken (the bridge's); empty: any
  allow_ids: []                 # [sysid, compid] pairs taken, e.g. [[1, 197]]; empty: any
  max_speed_m_s: 10.0           # a pose further than this allows since the last is rejected
  jump_margin_m: 0.05           # noise on top of that motion
  frozen_count: 25              # identical poses in a row: frozen, rejected (0: never)
  stamp_jump_s: 0.5             # stamps running ahead of our clock by more: rejected
  reject_lost_s: 0.3            # rejected this long, none taken: mocap lost
  innovation_gate_m: 0.02       # further from the IMU's prediction: rejected (0: no gate)
  innovation_walk_m_s1_5: 0.06  # the gate widens by this * t^1.5 while none is taken

gripper:
  port: /tmp/sav-gripper        # the SITL's pty symlink
  baud: 115200
  timeout_s: 0.5
  status_stale_s: 1.0
  pwm: {rest_us: 800, open_us: 1200, closed_us: 1600}

control:
  controller: dompc             # dompc | nmpc | pid
  rate_hz: 100
  idle_thrust_norm: 0.05
  vehicle: {mass_kg: 1.002}
  observer: {}                  # the paper's covariances (docs/design.md)
  nmpc: {backend: acados}       # acados | casadi
  pid: {}

mission:
  kind: hover                   # grasp | hover | trajectory (the SITL's default scenario hovers)
  reference:
    transit_speed_m_s: 0.5      # average speed of point-to-point moves
    yaw_deg: 0.0
    circle_center_ne_m: [0.0, 0.0]
    circle_radius_m: 1.8        # the paper's observer test: r 1.8 m, 2 m/s, 1 m
    circle_speed_m_s: 2.0
    circle_altitude_m: 1.0
    circle_ramp_s: 3.0
    circle_laps: 3.0
  tolerance: {position_m: 0.15, speed_m_s: 0.2, settle_timeout_s: 15.0}
  preflight: {settle_s: 1.0, timeout_s: 120.0}
  arming: {stream_lead_s: 0.5, timeout_s: 15.0}
  takeoff: {altitude_m: 1.0, speed_m_s: 0.3, observer_height_m: 0.1}
  hover: {duration_s: 20.0}     # at takeoff.altitude_m above the take-off point
  trajectory: {shape: circle}
  grasp:
    object_ne_m: [1.5, 0.0]       # the SITL's grasp-* scenarios: on a 0.40 m table
    approach_altitude_m: 1.0
    grasp_altitude_m: 0.415
    descend_speed_m_s: 0.2
    hold_s: 5.0                 # at least 5 s: inflation takes seconds
    ack_timeout_s: 3.0
    confirm_pressure_kpa: 45.0  # the fingers grip firmly from about 45 kPa
    # Pressure is high whether or not an object is held: the grasp counts only when the
    # observer's d_ned z (down) rose by this between hovering above the object and the
    # lift, m/s^2. 110-161 g add about 1.0-1.4; with nothing held it moves 0.02-0.15.
    confirm_added_mass_m_s2: 0.5
    confirm_window_s: 1.0       # averaging window of each of those two d_ned z values
    confirm_timeout_s: 5.0
    lift_altitude_m: 1.0
    dropoff_ne_m: [3.5, 0.0]
    release_altitude_m: 1.0
    release_hold_s: 3.0
    after_release: return              # or land: at the drop-off point
  return_to: {ne_m: null, altitude_m: 1.0}   # null: back above the take-off point
  land:
    speed_m_s: 0.3
    final_height_m: 0.25        # the last of the descent at final_speed_m_s
    final_speed_m_s: 0.15
    sink_m: 0.2
    touchdown_height_m: 0.1     # on the ground (mocap): this low ...
    touchdown_speed_m_s: 0.05   # ... and this slow
    contact_s: 0.2              # ground contact: then thrust ramps to idle
    ramp_s: 1.0
    touchdown_s: 1.0            # and the FCU reports landed: disarm
    timeout_s: 10.0
  disarm: {timeout_s: 3.0}  # asked for once the FCU reports landed
  failsafe:
    mocap_hold_s: 2.0
    mocap_recover_s: 0.5
    solver_fail_max_s: 0.5
    thrust_limit_s: 2.0         # at full thrust this long, below the reference: land

log:
  dir: logs
  enabled: true
