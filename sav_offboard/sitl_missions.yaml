# The mission that `sav-offboard --sitl --scenario NAME` flies in each shipped scenario:
# overlays on the daemon's packaged config (default_config.yaml). They say what an
# operator would configure for that world: where the object is, what to fly.
version: 1
hover:
  mission: {kind: hover, hover: {duration_s: 20.0}}
default:
  mission: {kind: hover, hover: {duration_s: 20.0}}
circle-257g:
  mission:
    kind: trajectory
    # The observer test compares controllers on the same path: an NMPC that sags under
    # the unknown load still flies the circle (the paper's flew it ~0.5 m low).
    tolerance: {position_m: 1.2}
    reference: {circle_center_ne_m: [0.0, 0.0], circle_radius_m: 1.8, circle_speed_m_s: 2.0,
                circle_altitude_m: 1.0, circle_laps: 3.0}
payload-634g:
  mission: {kind: hover, hover: {duration_s: 70.0}}
grasp-tube:
  mission:
    kind: grasp
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4156, dropoff_ne_m: [3.5, 0.0]}
grasp-sphere:
  mission:
    kind: grasp
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4166, dropoff_ne_m: [3.5, 0.0]}
grasp-bottle:
  mission:
    kind: grasp
    grasp: {object_ne_m: [1.5, 0.0], grasp_altitude_m: 0.4141, dropoff_ne_m: [3.5, 0.0]}
