"""Message streams per link: PX4's default rates and MAV_CMD_SET_MESSAGE_INTERVAL.

Each link has its own table (PX4 configures streams per MAVLink instance). Rates are in
sim time; a stream whose interval is 0 is off. Due times advance by whole intervals so
the average rate is exact even though messages leave on the caller's tick.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping


class MsgId(enum.IntEnum):
    """MAVLink message ids the flight controller can send."""

    HEARTBEAT = 0
    SYS_STATUS = 1
    ATTITUDE = 30
    ATTITUDE_QUATERNION = 31
    LOCAL_POSITION_NED = 32
    GLOBAL_POSITION_INT = 33
    VFR_HUD = 74
    ATTITUDE_TARGET = 83
    HIGHRES_IMU = 105
    TIMESYNC = 111
    ALTITUDE = 141
    BATTERY_STATUS = 147
    AUTOPILOT_VERSION = 148
    HOME_POSITION = 242
    EXTENDED_SYS_STATE = 245
    ODOMETRY = 331


class LinkMode(enum.Enum):
    """PX4 MAVLink instance modes this FCU offers (MAV_x_MODE)."""

    NORMAL = "normal"
    ONBOARD = "onboard"


ONBOARD_RATES_HZ: Mapping[MsgId, float] = {
    MsgId.HEARTBEAT: 1.0,
    MsgId.TIMESYNC: 10.0,
    MsgId.HIGHRES_IMU: 50.0,
    MsgId.LOCAL_POSITION_NED: 30.0,
    MsgId.ATTITUDE: 100.0,
    MsgId.ALTITUDE: 10.0,
    MsgId.ODOMETRY: 30.0,
    MsgId.ATTITUDE_QUATERNION: 50.0,
    MsgId.ATTITUDE_TARGET: 10.0,
    MsgId.BATTERY_STATUS: 0.5,
    MsgId.EXTENDED_SYS_STATE: 5.0,
    MsgId.GLOBAL_POSITION_INT: 50.0,
    MsgId.HOME_POSITION: 0.5,
    MsgId.SYS_STATUS: 5.0,
    MsgId.VFR_HUD: 10.0,
}
"""PX4's MAVLINK_MODE_ONBOARD defaults (mavlink_main.cpp), for the streams offered here."""

NORMAL_RATES_HZ: Mapping[MsgId, float] = {
    MsgId.HEARTBEAT: 1.0,
    MsgId.ALTITUDE: 1.0,
    MsgId.ATTITUDE: 15.0,
    MsgId.ATTITUDE_QUATERNION: 10.0,
    MsgId.ATTITUDE_TARGET: 2.0,
    MsgId.BATTERY_STATUS: 0.5,
    MsgId.EXTENDED_SYS_STATE: 1.0,
    MsgId.GLOBAL_POSITION_INT: 5.0,
    MsgId.HOME_POSITION: 0.5,
    MsgId.LOCAL_POSITION_NED: 1.0,
    MsgId.SYS_STATUS: 1.0,
    MsgId.VFR_HUD: 4.0,
}
"""PX4's MAVLINK_MODE_NORMAL defaults (the ground-station link of PX4 SITL)."""

DEFAULTS: Mapping[LinkMode, Mapping[MsgId, float]] = {
    LinkMode.ONBOARD: ONBOARD_RATES_HZ,
    LinkMode.NORMAL: NORMAL_RATES_HZ,
}


class IntervalResult(enum.Enum):
    """Outcome of a SET_MESSAGE_INTERVAL; values read as messages."""

    OK = "interval set"
    HEARTBEAT = "the heartbeat rate cannot be changed"
    UNKNOWN = "no such stream"


class StreamTable:
    """Intervals (s; 0 = off) and due times of one link's streams.

    ``mode`` picks PX4's defaults for the streams of ``MsgId``. Another autopilot passes
    its own ``rates_hz`` (message id -> default rate, Hz; ids absent are off) and the
    ``ids`` it can stream; ``fixed_heartbeat`` False lets SET_MESSAGE_INTERVAL change the
    heartbeat too (ArduPilot allows it, PX4 does not).
    """

    def __init__(
        self,
        mode: LinkMode | None = LinkMode.ONBOARD,
        rates_hz: Mapping[int, float] | None = None,
        ids: Iterable[int] | None = None,
        fixed_heartbeat: bool = True,
    ) -> None:
        self.mode = mode
        defaults: Mapping[int, float] = (
            rates_hz if rates_hz is not None
            else {int(k): v for k, v in DEFAULTS[mode or LinkMode.ONBOARD].items()})
        self._defaults = defaults
        self._fixed_heartbeat = fixed_heartbeat
        self._interval: dict[int, float] = {}
        self._next: dict[int, float] = {}
        for mid in (ids if ids is not None else MsgId):
            self._set_rate(int(mid), defaults.get(mid, 0.0), 0.0)
        self._next_min = min(self._next.values(), default=float("inf"))

    def _set_rate(self, mid: int, rate_hz: float, t_s: float) -> None:
        if rate_hz > 0.0:
            self._interval[mid] = 1.0 / rate_hz
            self._next[mid] = t_s
        else:
            self._interval[mid] = 0.0
            self._next.pop(mid, None)

    @property
    def next_due_s(self) -> float:
        """Sim time of the next stream due (inf if all are off)."""
        return self._next_min

    def interval_s(self, msg_id: int) -> float | None:
        """The interval of ``msg_id`` (0.0: off), None if not a stream here."""
        return self._interval.get(msg_id)

    def set_interval(self, msg_id: int, interval_us: float, t_s: float) -> IntervalResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default rate, > 0 interval in us."""
        if msg_id == MsgId.HEARTBEAT and self._fixed_heartbeat:
            return IntervalResult.HEARTBEAT
        if msg_id not in self._interval:
            return IntervalResult.UNKNOWN
        if interval_us < -0.5:
            rate = 0.0
        elif interval_us < 0.5:
            rate = self._defaults.get(msg_id, 0.0)
        else:
            rate = 1e6 / interval_us
        self._set_rate(msg_id, rate, t_s)
        self._next_min = min(self._next.values(), default=float("inf"))
        return IntervalResult.OK

    def due(self, t_s: float) -> list[int]:
        """Message ids due at ``t_s``, in id order; their next due times advance."""
        if t_s < self._next_min - 1e-9:  # the same tolerance as each stream's own test
            return []
        out = []
        nexts = self._next
        soonest = math.inf
        for mid, nxt in nexts.items():
            if t_s >= nxt - 1e-9:
                out.append(mid)
                iv = self._interval[mid]
                nxt += iv
                if nxt <= t_s - iv:
                    # Far behind (time jumped): restart instead of sending a burst.
                    nxt = t_s + iv
                nexts[mid] = nxt
            if nxt < soonest:
                soonest = nxt
        self._next_min = soonest
        out.sort()
        return out
