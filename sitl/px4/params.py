"""The flight controller's parameter table, with PX4's types, defaults and ranges.

PX4 keeps INT32 and REAL32 parameters. On the wire (PARAM_VALUE / PARAM_SET) it uses the
bytewise encoding it announces with MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE: an
INT32 travels as its four bytes in the float field. A value outside a parameter's range
is stored as sent, as PX4 does over MAVLink (its range is metadata for ground stations);
``ParamDef.in_range`` tells whether a value is within it.

Defaults and ranges are PX4's (module yaml files of PX4 main, late 2024). Where the
vehicle differs from PX4's default (the SIH quadrotor airframe, the scenario's FCU
settings), ``ParamTable`` takes overrides; the defaults stay PX4's.
"""

from __future__ import annotations

import enum
import math
import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from sitl.common.indexed_params import IndexedParams, ParamTableError, to_float32
from sitl.common.mavlink import mavlink

HASH_CHECK_NAME = "_HASH_CHECK"
"""The pseudo-parameter PX4 sends first in a full list (UINT32, index 65535)."""


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE values PX4 uses."""

    UINT32 = mavlink.MAV_PARAM_TYPE_UINT32
    INT32 = mavlink.MAV_PARAM_TYPE_INT32
    REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


class ParamError(ParamTableError):
    """An unknown parameter name or a value of the wrong type."""


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), type, PX4 default, range (None: unbounded)."""

    name: str
    type: ParamType
    default: float
    min: float | None = None
    max: float | None = None
    unit: str = ""

    def in_range(self, value: float) -> bool:
        """True if ``value`` lies within [min, max] (open ends when None)."""
        if self.min is not None and value < self.min:
            return False
        return not (self.max is not None and value > self.max)


I, F = ParamType.INT32, ParamType.REAL32  # noqa: E741 (short names keep the table legible)

PX4_PARAMS: tuple[ParamDef, ...] = (
    # Battery (battery/module.yaml)
    ParamDef("BAT1_N_CELLS", I, 0, 1, 16),
    ParamDef("BAT1_V_CHARGED", F, 4.05, None, None, "V"),
    ParamDef("BAT1_V_EMPTY", F, 3.6, None, None, "V"),
    ParamDef("BAT_CRIT_THR", F, 0.07, 0.05, 0.5),
    ParamDef("BAT_EMERGEN_THR", F, 0.05, 0.03, 0.5),
    ParamDef("BAT_LOW_THR", F, 0.15, 0.12, 0.5),
    # Control allocation
    ParamDef("CA_AIRFRAME", I, 0, 0, 14),
    ParamDef("CA_ROTOR_COUNT", I, 0, 0, 12),
    # Circuit breakers
    ParamDef("CBRK_SUPPLY_CHK", I, 0, 0, 894281),
    ParamDef("CBRK_USB_CHK", I, 197848, 0, 197848),
    # Commander
    ParamDef("COM_ARM_WO_GPS", I, 1, 0, 2),
    ParamDef("COM_DISARM_LAND", F, 2.0, -1.0, 20.0, "s"),
    ParamDef("COM_DISARM_PRFLT", F, 10.0, -1.0, 20.0, "s"),
    ParamDef("COM_FAIL_ACT_T", F, 5.0, 0.0, 25.0, "s"),
    ParamDef("COM_LOW_BAT_ACT", I, 0, 0, 3),
    ParamDef("COM_OBL_RC_ACT", I, 0, 0, 7),
    ParamDef("COM_OF_LOSS_T", F, 1.0, 0.0, 60.0, "s"),
    ParamDef("COM_RC_IN_MODE", I, 3, 0, 4),
    # EKF2
    ParamDef("EKF2_BARO_CTRL", I, 1, 0, 1),
    ParamDef("EKF2_EVA_NOISE", F, 0.1, 0.05, None, "rad"),
    ParamDef("EKF2_EVP_NOISE", F, 0.1, 0.01, None, "m"),
    ParamDef("EKF2_EVV_NOISE", F, 0.1, 0.01, None, "m/s"),
    ParamDef("EKF2_EV_CTRL", I, 0, 0, 15),
    ParamDef("EKF2_EV_DELAY", F, 0.0, 0.0, 300.0, "ms"),
    ParamDef("EKF2_GPS_CTRL", I, 7, 0, 15),
    ParamDef("EKF2_HGT_REF", I, 1, 0, 3),
    ParamDef("EKF2_MAG_TYPE", I, 0, 0, 6),
    # Geofence
    ParamDef("GF_ACTION", I, 2, 0, 5),
    # Land detector
    ParamDef("LNDMC_ROT_MAX", F, 20.0, 5.0, 30.0, "deg/s"),
    ParamDef("LNDMC_TRIG_TIME", F, 1.0, 0.1, 10.0, "s"),
    ParamDef("LNDMC_XY_VEL_MAX", F, 1.5, 0.0, 10.0, "m/s"),
    ParamDef("LNDMC_Z_VEL_MAX", F, 0.25, 0.1, 10.0, "m/s"),
    # MAVLink
    ParamDef("MAV_1_CONFIG", I, 0),
    ParamDef("MAV_1_MODE", I, 2, 0, 13),
    ParamDef("MAV_1_RATE", I, 0, 0, None, "B/s"),
    ParamDef("MAV_FWDEXTSP", I, 1, 0, 1),
    ParamDef("MAV_SIGN_CFG", I, 0, 0, 2),
    ParamDef("MAV_SYS_ID", I, 1, 1, 250),
    # Multicopter attitude and rate control
    ParamDef("MC_PITCHRATE_D", F, 0.003, 0.0, None),
    ParamDef("MC_PITCHRATE_I", F, 0.2, 0.0, None),
    ParamDef("MC_PITCHRATE_MAX", F, 220.0, 0.0, 1800.0, "deg/s"),
    ParamDef("MC_PITCHRATE_P", F, 0.15, 0.01, 0.6),
    ParamDef("MC_PITCH_P", F, 6.5, 0.0, 12.0, "1/s"),
    ParamDef("MC_ROLLRATE_D", F, 0.003, 0.0, None),
    ParamDef("MC_ROLLRATE_I", F, 0.2, 0.0, None),
    ParamDef("MC_ROLLRATE_MAX", F, 220.0, 0.0, 1800.0, "deg/s"),
    ParamDef("MC_ROLLRATE_P", F, 0.15, 0.01, 0.5),
    ParamDef("MC_ROLL_P", F, 6.5, 0.0, 12.0, "1/s"),
    ParamDef("MC_YAWRATE_I", F, 0.1, 0.0, None),
    ParamDef("MC_YAWRATE_MAX", F, 200.0, 0.0, 1800.0, "deg/s"),
    ParamDef("MC_YAWRATE_P", F, 0.2, 0.0, 0.6),
    ParamDef("MC_YAW_P", F, 2.8, 0.0, 5.0, "1/s"),
    ParamDef("MC_YAW_WEIGHT", F, 0.4, 0.0, 1.0),
    # Mission
    ParamDef("MIS_TAKEOFF_ALT", F, 2.5, 0.0, 80.0, "m"),
    # Multicopter position control
    ParamDef("MPC_LAND_CRWL", F, 0.3, 0.1, None, "m/s"),
    ParamDef("MPC_LAND_SPEED", F, 0.7, 0.6, None, "m/s"),
    ParamDef("MPC_MANTHR_MIN", F, 0.08, 0.0, 1.0),
    ParamDef("MPC_THR_HOVER", F, 0.5, 0.1, 0.8),
    ParamDef("MPC_THR_MAX", F, 1.0, 0.0, 1.0),
    ParamDef("MPC_THR_MIN", F, 0.12, 0.05, 0.5),
    ParamDef("MPC_TILTMAX_AIR", F, 45.0, 20.0, 89.0, "deg"),
    ParamDef("MPC_TKO_SPEED", F, 1.5, 1.0, 5.0, "m/s"),
    ParamDef("MPC_XY_CRUISE", F, 5.0, 3.0, 20.0, "m/s"),
    ParamDef("MPC_XY_VEL_MAX", F, 12.0, 0.0, 20.0, "m/s"),
    ParamDef("MPC_Z_VEL_MAX_DN", F, 1.5, 0.5, 4.0, "m/s"),
    ParamDef("MPC_Z_VEL_MAX_UP", F, 3.0, 0.5, 8.0, "m/s"),
    # Navigator
    ParamDef("NAV_DLL_ACT", I, 0, 0, 6),
    ParamDef("NAV_RCL_ACT", I, 2, 0, 6),
    # Logger
    ParamDef("SDLOG_MODE", I, 0, -1, 4),
    # Serial
    ParamDef("SER_TEL2_BAUD", I, 921600, 0, 3000000, "bit/s"),
    # System
    ParamDef("SYS_AUTOSTART", I, 0, 0, 9999999),
    ParamDef("SYS_HAS_BARO", I, 1, 0, 1),
    ParamDef("SYS_HAS_GPS", I, 1, 0, 1),
    ParamDef("SYS_HAS_MAG", I, 1, 0, 4),
    # Thrust model
    ParamDef("THR_MDL_FAC", F, 0.0, 0.0, 1.0),
)

SIH_QUADX_AIRFRAME: Mapping[str, float] = {
    "SYS_AUTOSTART": 10040,
    "CA_ROTOR_COUNT": 4,
    "BAT1_N_CELLS": 4,
    "COM_RC_IN_MODE": 1,
}
"""What PX4's SIH quadrotor airframe (10040_sihsim_quadx) sets over the defaults."""


def encode_int32(value: int) -> float:
    """Bytewise encoding: the float whose 4 bytes are ``value`` as a little-endian int32.

    Python floats are doubles, so the few int32 values whose pattern is a float32
    signalling NaN (|value| > 2.1e9) come back with the quiet bit set; no PX4 parameter
    takes such values.
    """
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def decode_int32(wire: float) -> int:
    """Inverse of :func:`encode_int32`: the int32 held in the float's 4 bytes."""
    return int(struct.unpack("<i", struct.pack("<f", wire))[0])


def encode_uint32(value: int) -> float:
    """Bytewise encoding of an unsigned 32-bit value (for ``_HASH_CHECK``)."""
    return float(struct.unpack("<f", struct.pack("<I", int(value) & 0xFFFFFFFF))[0])


def decode_uint32(wire: float) -> int:
    """Inverse of :func:`encode_uint32`."""
    return int(struct.unpack("<I", struct.pack("<f", wire))[0])


class ParamTable(IndexedParams[ParamDef]):
    """The parameter values of one flight controller, indexed like PX4 (sorted by name).

    ``overrides`` sets initial values different from PX4's defaults (an airframe, a
    scenario); unknown names in it raise ParamError.
    """

    _error = ParamError

    def __init__(
        self,
        defs: Iterable[ParamDef] = PX4_PARAMS,
        overrides: Mapping[str, float] | None = None,
    ) -> None:
        super().__init__()
        self._defs = {d.name: d for d in sorted(defs, key=lambda d: d.name)}
        self._index_names()
        for d in self._defs.values():
            self._values[d.name] = self._coerce(d, d.default)
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @staticmethod
    def _coerce(d: ParamDef, value: float) -> float:
        if d.type is ParamType.INT32:
            return float(int(value))
        return to_float32(float(value))

    def set(self, name: str, value: float) -> float:
        """Store ``value`` (rounded to the type: int32 or float32); returns what is stored.

        Out-of-range values are stored as PX4 does. Non-finite floats raise ParamError.
        """
        d = self.definition(name)
        if not math.isfinite(value):
            raise ParamError(f"{name}: non-finite value {value!r}")
        stored = self._coerce(d, value)
        self._values[name] = stored
        return stored

    def wire(self, name: str) -> tuple[float, ParamType]:
        """(wire value, type) for PARAM_VALUE with bytewise integer encoding."""
        d = self.definition(name)
        v = self._values[name]
        if d.type is ParamType.INT32:
            return encode_int32(int(v)), d.type
        return v, d.type

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> float:
        """Apply a PARAM_SET: ParamError when the name is unknown or the type differs.

        The value is decoded bytewise for INT32 (PX4 takes the float's 4 bytes as int32).
        """
        d = self.definition(name)
        if int(wire_type) != int(d.type):
            raise ParamError(f"{name}: type {wire_type} sent, parameter is {d.type.name}")
        if d.type is ParamType.INT32:
            return self.set(name, decode_int32(wire_value))
        return self.set(name, wire_value)

    def hash_check(self) -> int:
        """CRC32 over names and value bytes (a stand-in for PX4's param_hash_check)."""
        crc = 0
        for name in self._names:
            d = self._defs[name]
            v = self._values[name]
            raw = struct.pack("<i", int(v)) if d.type is ParamType.INT32 else struct.pack("<f", v)
            crc = zlib.crc32(name.encode("ascii"), crc)
            crc = zlib.crc32(raw, crc)
        return crc & 0xFFFFFFFF
