# Hover with 330 g fixed under the vehicle before take-off (nobody told the parameters)
# and a steady 1.4 m/s wind: the true hover command is about 0.65 against MPC_THR_HOVER
# 0.50. A take-off that trusts the configured hover thrust ends a few centimetres off the
# floor; one that ramps the thrust until mocap sees the lift-off climbs.
version: 1
extends: hover
description: "Hover; 330 g attached before take-off, 1.4 m/s steady wind"

env:
  wind:
    steady_ned_m_s: [1.4, 0.0, 0.0]

payload_events:
  - t_s: 0.0
    action: attach
    name: load-330g
    mass_kg: 0.330
    offset_frd_m: [0.0, 0.0, 0.05]       # under the CoG, between the fingers
    inertia_kg_m2: [0.0002, 0.0002, 0.0002]
