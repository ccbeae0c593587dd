"""ArduCopter's land detector (``land_detector.cpp``), plain floats, time as an argument.

Landed -> flying: the throttle the mixer gets rises above half the hover throttle (the
"non-takeoff throttle") with the motors' lower limit off, or a mode clears the flag
itself when it takes off. Flying -> landed: for LAND_DETECTOR_TRIGGER_SEC (1 s)
together, the motors at their lower limit with a descent (or zero throttle) asked for,
the earth-frame acceleration (1 Hz filtered, gravity removed) at most 1 m/s^2 and the
vertical speed under 1 m/s. "Maybe landed" after 0.2 s of the same. Disarmed is always
landed.
"""

from __future__ import annotations

import math

TRIGGER_S = 1.0
MAYBE_TRIGGER_S = 0.2
ACCEL_MAX_M_S2 = 1.0
VZ_MAX_M_S = 1.0
ACCEL_FILTER_HZ = 1.0


class CopterLandDetector:
    """``update(...)`` each control period; read ``land_complete`` and ``maybe``."""

    def __init__(self) -> None:
        self.land_complete = True
        self.maybe = True
        self._held_s = 0.0
        self._accel_ef = [0.0, 0.0, 0.0]

    def set_land_complete(self, landed: bool) -> None:
        """Force the flag (a mode taking off, disarming)."""
        if landed != self.land_complete:
            self._held_s = 0.0
        self.land_complete = landed
        self.maybe = landed

    def update(
        self,
        dt_s: float,
        armed: bool,
        throttle: float,
        hover: float,
        limit_lower: bool,
        descent_wanted: bool,
        accel_ned_m_s2: tuple[float, float, float],
        vz_ned_m_s: float,
    ) -> bool:
        """Advance by ``dt_s``. accel_ned_m_s2: kinematic acceleration (gravity removed),
        NED. Returns ``land_complete``."""
        f = self._accel_ef
        if dt_s > 0.0:
            rc = 1.0 / (2.0 * math.pi * ACCEL_FILTER_HZ)
            k = dt_s / (rc + dt_s)
            for i in range(3):
                f[i] += (accel_ned_m_s2[i] - f[i]) * k
        if not armed:
            self.set_land_complete(True)
            self.maybe = True
            return True
        if self.land_complete:
            if throttle > 0.5 * hover and not limit_lower:
                self.set_land_complete(False)
                self.maybe = False
            return self.land_complete
        stationary = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) <= ACCEL_MAX_M_S2
        if limit_lower and descent_wanted and stationary and abs(vz_ned_m_s) < VZ_MAX_M_S:
            self._held_s += dt_s
            if self._held_s >= TRIGGER_S - 1e-9:
                self.set_land_complete(True)
        else:
            self._held_s = 0.0
        self.maybe = self.land_complete or self._held_s >= MAYBE_TRIGGER_S - 1e-9
        return self.land_complete
