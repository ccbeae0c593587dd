"""The FCU's tilt estimate against mocap's, and the command corrected for it.

The FCU holds its own attitude estimate at the setpoint: when that estimate is tilted off
the truth, so is the vehicle, by the same angle the other way. A real PX4 EKF2 on SIH was
about 2 degrees off in roll with external vision fused, a steady sideways push of about
0.3 m/s^2 that a controller flying on the true (mocap) attitude cannot see in its state
and an observer driven by that attitude cannot see in the dynamics. So the error is
measured where both are fresh, as the body-frame rotation from mocap's attitude to the
FCU's, low-passed (it varies over tens of seconds; the two samples are a few
milliseconds apart in time, which the filter averages out), and its tilt part is added
to every setpoint sent: the FCU then brings its estimate to the setpoint plus its own
error, and the vehicle to the setpoint.

Pure: time passes as ``dt_s``; no clock, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from sav_offboard.control.types import AttitudeThrustCommand
from sav_offboard.frames import FloatArray, quat_conjugate, quat_multiply, quat_to_euler

TAU_S = 2.0
"""Time constant of the error's low-pass, s: long against the few-ms misalignment of the
two samples in a manoeuvre, short against the error's own wander (tens of seconds)."""
LIMIT_RAD = math.radians(5.0)
"""Largest tilt error believed, per axis, rad: beyond it one of the two is wrong, and a
correction that large would be a command the controller did not choose."""


class FcuTiltError:
    """``update(dt_s, q_mocap, q_fcu)`` each tick, then ``correct(command)``.

    ``error_frd`` (2,) rad: the filtered tilt part (x, y) of the rotation vector of
    conj(q_mocap) * q_fcu, body FRD: the FCU's estimate is the truth turned by it.
    """

    def __init__(self, tau_s: float = TAU_S, limit_rad: float = LIMIT_RAD) -> None:
        self._tau_s = tau_s
        self._limit_rad = limit_rad
        self.error_frd: FloatArray = np.zeros(2)
        self._seen = False

    def update(self, dt_s: float, q_mocap: FloatArray | None, q_fcu: FloatArray | None) -> None:
        """One tick of ``dt_s`` s with mocap's and the FCU's attitude (4,), w first, FRD
        into NED, each None when not fresh: then the error is held."""
        if q_mocap is None or q_fcu is None:
            return
        q_err = quat_multiply(quat_conjugate(q_mocap), q_fcu)
        if q_err[0] < 0.0:
            q_err = -q_err  # the short way round
        # A rotation of a few degrees: twice the vector part is its rotation vector.
        raw = np.clip(2.0 * q_err[1:3], -self._limit_rad, self._limit_rad)
        if not self._seen:
            self.error_frd = raw
            self._seen = True
            return
        k = dt_s / (self._tau_s + dt_s)
        self.error_frd = self.error_frd + k * (raw - self.error_frd)

    def correct(self, command: AttitudeThrustCommand) -> AttitudeThrustCommand:
        """The command to send for ``command``: its attitude turned by the FCU's tilt
        error (body frame), thrust and the rest as they are."""
        ex, ey = float(self.error_frd[0]), float(self.error_frd[1])
        if ex == 0.0 and ey == 0.0:
            return command
        half = 0.5 * math.hypot(ex, ey)
        s = math.sin(half) / (2.0 * half)
        q_tilt = np.array([math.cos(half), ex * s, ey * s, 0.0])
        roll, pitch, yaw = quat_to_euler(quat_multiply(command.q_ned_frd, q_tilt))
        return AttitudeThrustCommand(
            roll, pitch, yaw, command.thrust_norm, command.thrust_acc_m_s2, command.status,
            command.solve_time_s, command.detail,
        )
