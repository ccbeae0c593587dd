# Hover with a motion-capture loss that does not end: the mocap source stops mid-hover
# (a crashed bridge, a dead switch) and never comes back. After failsafe.mocap_hold_s
# the daemon lands on the FCU's own estimate and disarms.
version: 1
extends: hover
description: "Hover; mocap lost for good at t = 19 s"

noise:
  mocap:
    dropouts: [[19.0, 100000.0]]
