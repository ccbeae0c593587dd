# Hover with a short motion-capture dropout: the cameras lose the vehicle for 1 s
# mid-hover (a person walking through the volume, markers occluded), shorter than the
# daemon's failsafe.mocap_hold_s (2 s). The daemon holds on the FCU's own estimate and
# resumes the hover when mocap is back. The mission (sitl_missions.yaml) reaches the
# hover at about 7.3 s of simulated time.
version: 1
extends: hover
description: "Hover; mocap drops out for 1 s at t = 10 s"

noise:
  mocap:
    dropouts: [[10.0, 11.0]]
