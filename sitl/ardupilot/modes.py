"""ArduCopter flight modes: HEARTBEAT.custom_mode carries the mode number itself.

The numbers are ArduCopter's (``mode.h``); this simulator flies the ones listed in
``CopterMode``. A number ArduCopter does not have (or this simulator does not fly) is
refused like ArduCopter refuses an unknown one: "No such mode N", MAV_RESULT_FAILED.
"""

from __future__ import annotations

import enum


class CopterMode(enum.IntEnum):
    """ArduCopter mode numbers (custom_mode)."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    GUIDED_NOGPS = 20

    @property
    def requires_position(self) -> bool:
        """The mode needs a position estimate (ArduCopter's requires_GPS())."""
        return self in _NEEDS_POSITION

    @property
    def has_manual_throttle(self) -> bool:
        """The pilot's throttle stick drives the motors directly."""
        return self is CopterMode.STABILIZE

    @property
    def is_guided(self) -> bool:
        """SET_ATTITUDE_TARGET and SET_POSITION_TARGET are taken (in_guided_mode())."""
        return self in (CopterMode.GUIDED, CopterMode.GUIDED_NOGPS)

    @property
    def label(self) -> str:
        """The name ArduCopter prints (``Mode::name()``)."""
        return _NAMES[self]


_NEEDS_POSITION = frozenset(
    {CopterMode.AUTO, CopterMode.GUIDED, CopterMode.LOITER, CopterMode.RTL, CopterMode.BRAKE}
)

_NAMES = {
    CopterMode.STABILIZE: "STABILIZE",
    CopterMode.ALT_HOLD: "ALT_HOLD",
    CopterMode.AUTO: "AUTO",
    CopterMode.GUIDED: "GUIDED",
    CopterMode.LOITER: "LOITER",
    CopterMode.RTL: "RTL",
    CopterMode.LAND: "LAND",
    CopterMode.BRAKE: "BRAKE",
    CopterMode.GUIDED_NOGPS: "GUIDED_NOGPS",
}


def mode_of(number: int) -> CopterMode | None:
    """The CopterMode of a custom_mode number, or None."""
    try:
        return CopterMode(int(number))
    except ValueError:
        return None
