# The observer test (circle-257g) on an airframe with heavy linear drag, as PX4's SIH
# quadrotor has: SIH_KDV = 1.0 N/(m/s), the force -KDV * v on the air-relative velocity in
# the world frame, the same on every axis (PX4-Autopilot src/modules/simulation/
# simulator_sih/sih.cpp, Sih::generate_force_and_torques: _Fa_E = -_KDV * _R_N2E *
# _v_apparent_N; sih_params.c: SIH_KDV 1.0). Isotropic, so it is the same per FRD axis.
# At 2 m/s on 1.26 kg it is 1.6 m/s^2, turning with the velocity around the circle: a
# model without drag that holds the disturbance constant over its horizon flew a real SIH
# about 0.3 m inside the circle and 0.24 s late.
version: 1
extends: circle-257g
description: "circle-257g on a draggy airframe: linear drag 1.0 N/(m/s) per axis (PX4 SIH)"

vehicle:
  drag_frd_n_s_m: [1.0, 1.0, 1.0]
