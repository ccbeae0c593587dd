"""A command that contradicts the reference: the controller is stuck, get it out.

A vehicle below its reference by ``BELOW_M`` or more, not climbing, that its controller
commands with less than ``LOW_THRUST_G`` of the thrust that would hold it, for
``HOLD_S``, is not being flown: the controller believes something pushes it up hard (an
observer that learnt the floor's reaction as a disturbance, a solver in a bad iterate).
Such a state was seen on an overloaded vehicle: zero thrust at 45 degrees of tilt with
the reference a metre above, until the FCU disarmed it on the floor. ``StuckDetector``
says when to start the observer and the controller afresh (once per episode; the
episode ends when the command is sane again).

Pure: time in, booleans out.
"""

from __future__ import annotations

from dataclasses import dataclass

from sav_offboard.frames import GRAVITY_M_S2

BELOW_M = 0.3
"""The reference above the vehicle by at least this, m."""
CLIMB_M_S = 0.2
"""Climbing faster than this (m/s, up) is getting there: not stuck."""
LOW_THRUST_G = 0.5
"""A command of less than this share of g (mass-normalised thrust) holds nothing up."""
HOLD_S = 0.2
"""For this long, s."""


FULL_THRUST_NORM = 0.99
"""A command at or above this (normalised) is at full thrust."""


def at_thrust_limit(thrust_norm: float, height_below_ref_m: float) -> bool:
    """A command at full thrust (thrust_norm, 0..1) with the vehicle still BELOW_M or more
    below its reference (height_below_ref_m, m, > 0 below): the opposite of stuck, the
    vehicle asked for everything it has; if it lasts, more than it can lift."""
    return thrust_norm >= FULL_THRUST_NORM and height_below_ref_m >= BELOW_M


@dataclass
class StuckDetector:
    """``step`` once per tracked tick; True at the tick the controller is found stuck."""

    gravity_m_s2: float = GRAVITY_M_S2
    _since_s: float | None = None
    _fired: bool = False
    episodes: int = 0

    def step(self, t_s: float, height_below_ref_m: float, climb_m_s: float,
             thrust_acc_m_s2: float) -> bool:
        """t_s the tick's time (s); height_below_ref_m the reference's height above the
        vehicle (m, > 0: the vehicle is below); climb_m_s the vertical speed up (m/s);
        thrust_acc_m_s2 the command's mass-normalised thrust (m/s^2)."""
        contradicts = (height_below_ref_m >= BELOW_M and climb_m_s <= CLIMB_M_S
                       and thrust_acc_m_s2 < LOW_THRUST_G * self.gravity_m_s2)
        if not contradicts:
            self._since_s, self._fired = None, False
            return False
        if self._since_s is None:
            self._since_s = t_s
        if self._fired or t_s - self._since_s < HOLD_S:
            return False
        self._fired = True
        self.episodes += 1
        return True

    def clear(self) -> None:
        """Forget the current episode (the vehicle left the tracked modes)."""
        self._since_s, self._fired = None, False
