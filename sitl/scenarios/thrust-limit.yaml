# Close to the thrust limit, in a world the daemon was not told about: the airframe is
# 148 g heavier than the config's 1.002 kg, the battery is tired (35 % left), a steady
# 1.3 m/s wind with gusts blows, and 450 g are hung under the vehicle while it hovers
# low (0.5 m). The hover thrust then needs about nine tenths of full thrust: the
# vehicle sinks at the attach and may touch the floor before it climbs back. The daemon
# must finish its mission, or land the vehicle itself: never be disarmed on the floor by
# the FCU.
version: 1
extends: hover
description: "Heavier airframe, tired battery, wind, 450 g hung at 0.5 m: near full thrust"
duration_s: 100.0

vehicle:
  mass_kg: 1.15
  battery:
    initial_remaining: 0.35

env:
  wind:
    steady_ned_m_s: [1.2, 0.5, 0.0]
    gust_std_m_s: [0.4, 0.4, 0.1]

payload_events:
  - t_s: 40.0
    action: attach
    name: weight-450g
    mass_kg: 0.45
    offset_frd_m: [0.0, 0.0, 0.15]       # hung under the CoG
    inertia_kg_m2: [0.0002, 0.0002, 0.0001]
