# Hover with a vehicle 23 % heavier than the flight controller believes (a bigger battery,
# a camera nobody told the parameters about): the true hover command is about 0.60 while
# MPC_THR_HOVER (and so the daemon's hover thrust, read from it) stays 0.50, 20 % low.
# The take-off must find the thrust that lifts it, the landing must not drop it.
version: 1
extends: hover
description: "Hover; the vehicle 1.237 kg, true hover thrust 0.60 vs MPC_THR_HOVER 0.50"

vehicle:
  mass_kg: 1.237                       # 1.002 * 0.60 / 0.486
