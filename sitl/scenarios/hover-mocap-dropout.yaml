# Hover with a short motion-capture dropout: the cameras lose the vehicle for 1 s
# mid-hover (a person walking through the volume, markers occluded), shorter than the
# daemon's failsafe.mocap_hold_s (2 s). The daemon holds on the FCU's own estimate and
# resumes the hover when mocap is back. The mission (sav_offboard/harness/missions.yaml)
# reaches the hover at about 16.5 s of simulated time (the FCU's pre-arm checks pass at
# about 3 s; the take-off ramps the thrust until lift-off, then climbs at 0.3 m/s at most).
version: 1
extends: hover
description: "Hover; mocap drops out for 1 s at t = 19 s"

noise:
  mocap:
    dropouts: [[19.0, 20.0]]
