"""The SITL's flight controller: a PX4 personality.

Pure parts (no sockets, no clocks; time is an argument): ``modes`` (PX4 custom-mode
encoding), ``params`` (the parameter table and its bytewise wire encoding), ``streams``
(message intervals per link), ``estimator`` (an EKF2-like position/attitude estimate),
``attitude_control`` and ``position_control`` (PX4-like cascaded controllers),
``land_detector``, ``commander`` (arming, modes, failsafes), ``fcu`` (all of these wired
into one flight controller) and ``face`` (the MAVLink protocol logic, fed decoded
messages and time, giving back messages to send). ``sitl.sim`` adds the sockets.
"""
