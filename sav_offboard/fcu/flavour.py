"""What differs between autopilots, behind one interface.

The link (``sav_offboard.fcu.link``) speaks MAVLink; a flavour knows how this autopilot
encodes its modes, which parameter holds the hover thrust, and how it packs integer
parameters. The daemon asks the flavour, never ``if ardupilot:``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

from sav_offboard.params.encoding import ParamEncoding, decode, encode, param_type_of

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12


@dataclass(frozen=True)
class ModeCommand:
    """MAV_CMD_DO_SET_MODE's three parameters (base mode, custom main, custom sub)."""

    param1: float
    param2: float
    param3: float


class Flavour(Protocol):
    """One autopilot's conventions."""

    name: str
    hover_thrust_param: str
    force_disarm_magic: float

    def is_offboard(self, custom_mode: int) -> bool:
        """True when the heartbeat's custom mode is the one the daemon flies in."""
        ...

    def offboard_mode(self) -> ModeCommand:
        """The DO_SET_MODE that enters the offboard (attitude control) mode."""
        ...

    def mode_name(self, custom_mode: int) -> str:
        """A readable name of a heartbeat custom mode."""
        ...

    def decode_param(self, value: float, param_type: int) -> float:
        """The parameter's value from a PARAM_VALUE's float field and type."""
        ...

    def encode_param(self, value: float, param_type: int) -> float:
        """The float field of a PARAM_SET carrying ``value`` of ``param_type``."""
        ...


class Px4Flavour:
    """PX4: modes in custom_mode bits 16-23 (main) and 24-31 (sub); integer
    parameters travel bytewise in the float field (``PARAM_ENCODE_BYTEWISE``)."""

    name = "px4"
    hover_thrust_param = "MPC_THR_HOVER"
    force_disarm_magic = 21196.0
    MAIN_OFFBOARD = 6
    _MAIN: ClassVar[dict[int, str]] = {
        1: "MANUAL",
        2: "ALTCTL",
        3: "POSCTL",
        4: "AUTO",
        5: "ACRO",
        6: "OFFBOARD",
        7: "STABILIZED",
        8: "RATTITUDE",
    }
    _AUTO_SUB: ClassVar[dict[int, str]] = {
        1: "READY",
        2: "TAKEOFF",
        3: "LOITER",
        4: "MISSION",
        5: "RTL",
        6: "LAND",
        8: "FOLLOW_TARGET",
        9: "PRECLAND",
    }

    def is_offboard(self, custom_mode: int) -> bool:
        return (custom_mode >> 16) & 0xFF == self.MAIN_OFFBOARD

    def offboard_mode(self) -> ModeCommand:
        return ModeCommand(float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(self.MAIN_OFFBOARD), 0.0)

    def mode_name(self, custom_mode: int) -> str:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = self._MAIN.get(main, f"MAIN{main}")
        if main == 4:
            return f"AUTO.{self._AUTO_SUB.get(sub, f'SUB{sub}')}"
        return name

    def decode_param(self, value: float, param_type: int) -> float:
        return float(decode(value, param_type_of(param_type), ParamEncoding.BYTEWISE))

    def encode_param(self, value: float, param_type: int) -> float:
        return encode(value, param_type_of(param_type), ParamEncoding.BYTEWISE)


def flavour_for(autopilot: int) -> Flavour:
    """The flavour of a heartbeat's ``autopilot`` field; raises ValueError if unsupported."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return Px4Flavour()
    raise ValueError(f"autopilot {autopilot} is not supported (PX4 is {MAV_AUTOPILOT_PX4})")
