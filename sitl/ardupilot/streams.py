"""ArduPilot's message scheduling per link: nothing but the heartbeat unless asked.

Each serial port (SERIAL0 = the TCP link, and the UDP links) has its own intervals.
MAV_CMD_SET_MESSAGE_INTERVAL takes any message ArduPilot can send: the interval is
truncated to whole milliseconds (a rate is then exact in sim time), -1 stops it, 0 goes
back to the default (off, for all but the heartbeat). A MAVLink id ArduPilot has no
message for is refused (DENIED, "No ap_message for mavlink id (N)" in SITL).
REQUEST_DATA_STREAM sets whole groups at a rate in Hz (ArduPilot's SRn_ stream groups).
TIMESYNC is not a stream: ArduPilot sends a request every 10 s on its own.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

from sitl.px4.streams import StreamTable


class ApMsg(enum.IntEnum):
    """MAVLink ids this ArduCopter builds."""

    HEARTBEAT = 0
    SYS_STATUS = 1
    SYSTEM_TIME = 2
    ATTITUDE = 30
    ATTITUDE_QUATERNION = 31
    LOCAL_POSITION_NED = 32
    GLOBAL_POSITION_INT = 33
    SERVO_OUTPUT_RAW = 36
    GPS_GLOBAL_ORIGIN = 49
    VFR_HUD = 74
    ATTITUDE_TARGET = 83
    POSITION_TARGET_LOCAL_NED = 85
    HIGHRES_IMU = 105
    SCALED_PRESSURE = 29
    BATTERY_STATUS = 147
    AUTOPILOT_VERSION = 148
    EKF_STATUS_REPORT = 193
    HOME_POSITION = 242
    EXTENDED_SYS_STATE = 245


KNOWN_SILENT: frozenset[int] = frozenset({
    24,   # GPS_RAW_INT: no receiver fitted
    26, 27, 116, 129,   # SCALED_IMU, RAW_IMU, SCALED_IMU2/3
    62,   # NAV_CONTROLLER_OUTPUT
    65,   # RC_CHANNELS
    125,  # POWER_STATUS
    132,  # DISTANCE_SENSOR
    152,  # MEMINFO (ardupilotmega)
    163, 178,  # AHRS, AHRS2 (ardupilotmega)
    241,  # VIBRATION
})
"""Ids ArduPilot takes in SET_MESSAGE_INTERVAL that this simulator does not produce:
accepted, and nothing is sent (as a real one sends no RANGEFINDER without a sensor)."""

STREAMABLE: frozenset[int] = frozenset(int(m) for m in ApMsg) | KNOWN_SILENT

DEFAULT_RATES_HZ: Mapping[int, float] = {ApMsg.HEARTBEAT: 1.0}


class DataStream(enum.IntEnum):
    """MAV_DATA_STREAM groups of REQUEST_DATA_STREAM."""

    ALL = 0
    RAW_SENSORS = 1
    EXTENDED_STATUS = 2
    RC_CHANNELS = 3
    RAW_CONTROLLER = 4
    POSITION = 6
    EXTRA1 = 10
    EXTRA2 = 11
    EXTRA3 = 12


GROUPS: Mapping[int, tuple[int, ...]] = {
    DataStream.RAW_SENSORS: (ApMsg.SCALED_PRESSURE,),
    DataStream.EXTENDED_STATUS: (ApMsg.SYS_STATUS,),
    DataStream.RC_CHANNELS: (ApMsg.SERVO_OUTPUT_RAW,),
    DataStream.RAW_CONTROLLER: (),
    DataStream.POSITION: (ApMsg.GLOBAL_POSITION_INT, ApMsg.LOCAL_POSITION_NED),
    DataStream.EXTRA1: (ApMsg.ATTITUDE,),
    DataStream.EXTRA2: (ApMsg.VFR_HUD,),
    DataStream.EXTRA3: (ApMsg.SYSTEM_TIME, ApMsg.BATTERY_STATUS, ApMsg.EKF_STATUS_REPORT),
}
"""What ArduCopter puts in each group (GCS_MAVLink_Copter's stream entries), limited to
the messages built here."""

SR_GROUP_PARAMS: Mapping[int, str] = {
    DataStream.RAW_SENSORS: "RAW_SENS",
    DataStream.EXTENDED_STATUS: "EXT_STAT",
    DataStream.RC_CHANNELS: "RC_CHAN",
    DataStream.RAW_CONTROLLER: "RAW_CTRL",
    DataStream.POSITION: "POSITION",
    DataStream.EXTRA1: "EXTRA1",
    DataStream.EXTRA2: "EXTRA2",
    DataStream.EXTRA3: "EXTRA3",
}
"""The SRn_ parameter suffix of each group."""

TIMESYNC_PERIOD_S = 10.0


def new_table() -> StreamTable:
    """A link's table at boot: the heartbeat at 1 Hz, everything else off."""
    return StreamTable(None, rates_hz=DEFAULT_RATES_HZ, ids=sorted(STREAMABLE),
                       fixed_heartbeat=False)


def truncated_interval_us(interval_us: float) -> float:
    """ArduPilot keeps intervals in whole ms (at least 1 ms, at most 60 s)."""
    if interval_us < 0.5:
        return interval_us  # -1 off, 0 default
    ms = min(max(int(interval_us // 1000), 1), 60000)
    return ms * 1000.0


def group_members(stream_id: int) -> tuple[int, ...]:
    """Message ids of a MAV_DATA_STREAM group (ALL: every group); empty if unknown."""
    if stream_id == DataStream.ALL:
        return tuple(m for g in GROUPS.values() for m in g)
    return GROUPS.get(stream_id, ())
