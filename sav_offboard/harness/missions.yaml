# The mission that `sav-offboard --sitl --scenario NAME` flies in each shipped scenario:
# overlays on the daemon's packaged config (default_config.yaml). They say what an
# operator would configure for that world: where the object is, what to fly. This file is
# the one place a shipped scenario's mission is written: the simulator's scenario files
# (sitl/scenarios/NAME.yaml) describe the world and the vehicle, never the mission.
#
# The observer's covariances are tuned for the simulated vehicle's sensors in every
# scenario (the paper's remain the built-in defaults). With the paper's values the
# accelerometer (R std 7 mm/s^2) outweighs mocap and velocity by about 10^4 to 1, so
# d_W is the low-passed accelerometer and every error of its frame goes into d_W one to
# one: the residual bias of EKF2's estimate (about 0.01 m/s^2) and the FCU's attitude
# error (g x 3 mrad = 0.03 m/s^2) became steady offsets of 1-4 cm that nothing corrected
# (4.3 cm in y hovering with seed 2). Here R_a = dt^0.6/0.6 = 0.10 (std 0.32 m/s^2: the
# SITL's IMU has 0.35, a multirotor in flight about that), Q_v = dt^3/3 (the unmodelled
# acceleration belongs in d, not in a velocity random walk), so mocap and velocity fix
# d_W at low frequency; Q_d is raised by about 0.9 decades to keep the paper's response
# to a grasped payload. Hover RMSE (x, y, z) went from (1.2, 1.5, 1.4) cm to
# (0.7, 0.9, 0.2) cm (seed 1) and from (1.1, 4.3, 0.8) to (0.6, 0.6, 0.2) cm (seed 2).
version: 1
hover:
  control:
    observer: &sitl_observer {r_a_exp: 0.6, q_v_exp: 3.0, q_d_exp: [3.3, 3.3, 2.6]}
  mission: {kind: hover, hover: {duration_s: 20.0}}
default:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 20.0}}
# Fault scenarios on the hover: a short hover keeps the flights short.
hover-mocap-dropout:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 8.0}}
hover-mocap-loss:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 8.0}}
hover-offboard-loss:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 20.0}}
circle-257g:
  control: {observer: *sitl_observer}
  mission: &circle_257g_mission
    kind: trajectory
    # The observer test compares controllers on the same path: an NMPC that sags under
    # the unknown load still flies the circle (the paper's flew it ~0.5 m low).
    tolerance: {position_m: 1.2}
    reference: {circle_center_ne_m: [0.0, 0.0], circle_radius_m: 1.8, circle_speed_m_s: 2.0,
                circle_altitude_m: 1.0, circle_laps: 3.0}
# The same circle on a draggy airframe (PX4 SIH's 1.0 N/(m/s)); the drag is not configured
# here: an operator who has identified it sets control.vehicle.drag_n_s_m (docs/config.md).
circle-257g-drag:
  control: {observer: *sitl_observer}
  mission: *circle_257g_mission
payload-634g:
  # 337 g + 257 g on a 1.002 kg vehicle. The observer's model has the vehicle's mass m, so
  # it settles at g * dm / m = 5.8 m/s^2 for the 594 g (not g * dm / (m + dm) = 3.7), plus
  # the thrust model's error at 60 % more thrust: past the authors' 4 m/s^2 clamp (the
  # clamp is now the thrust margin, g / hover - g: 9.8 m/s^2 at the FCU's 0.50).
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 70.0}}
thrust-limit:
  # a hover low over the floor, the load hung in it (at 40 s: in the hover on both
  # autopilots, ArduCopter arming some 15 s later than PX4)
  control: {observer: *sitl_observer}
  mission: {kind: hover, takeoff: {altitude_m: 0.5}, hover: {duration_s: 45.0}}
grasp-tube:
  control: {observer: *sitl_observer}
  mission:
    kind: grasp
    # the grasp altitude puts the tube centred between the fingertips, mid-window
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4156, dropoff_ne_m: [3.5, 0.0]}
grasp-sphere:
  control: {observer: *sitl_observer}
  mission:
    kind: grasp
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4166, dropoff_ne_m: [3.5, 0.0]}
grasp-bottle:
  control: {observer: *sitl_observer}
  mission:
    kind: grasp
    # The paper lifted the bottle to 0.6 m first, to settle the grip on the sloshing water.
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4141, lift_altitude_m: 0.6,
            dropoff_ne_m: [3.5, 0.0]}
# Hover thrust 20 % off the truth, both ways (the FCU's and so the daemon's stays 0.50).
hover-heavy:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 8.0}}
hover-light:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 8.0}}
# A heavier vehicle than configured, in wind: the take-off must lift it.
hover-330g-wind:
  control: {observer: *sitl_observer}
  mission: {kind: hover, hover: {duration_s: 8.0}}
