# Hover with a vehicle 18 % lighter than the flight controller believes (the gripper off,
# a smaller battery): the true hover command is about 0.40 while MPC_THR_HOVER (and so the
# daemon's hover thrust, read from it) stays 0.50, 20 % high. The take-off must not jump
# off the floor, the landing must come down.
version: 1
extends: hover
description: "Hover; the vehicle 0.825 kg, true hover thrust 0.40 vs MPC_THR_HOVER 0.50"

vehicle:
  mass_kg: 0.825                       # 1.002 * 0.40 / 0.486
