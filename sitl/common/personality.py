"""What the simulator asks of a simulated autopilot: one protocol for PX4 and ArduCopter.

The simulator (``sitl.sim``) steps the plant and moves bytes; a personality is the
autopilot on the other side of the links: its flight controller (``fcu``: a control
step on the truth, the battery monitor's reading, its mode for the log), its MAVLink face
(``face``: messages in, messages out, time as an argument) and its parameter table.
``sitl.autopilots`` builds the one a run asks for; nothing else knows which it is.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from sitl.battery import BatteryState
from sitl.common.fmath import Quat, Vec3
from sitl.common.mavlink import Message
from sitl.common.signing import Signing

MotorCommands = tuple[float, float, float, float]
"""The four plant motor commands, 0..1, in the quad-X motor order (``sitl.common.mixer``)."""


class FlightState(NamedTuple):
    """What the log says of the flight controller: its mode (the autopilot's own name),
    whether it is armed and whether a failsafe is in force."""

    mode: str
    armed: bool
    failsafe: bool


class PersonalityError(RuntimeError):
    """A personality cannot be built (a parameter it does not have, a bad file)."""


class FlightController(Protocol):
    """A flight controller stepped on the plant's truth."""

    battery: BatteryState
    """The battery monitor's reading, set by the simulator before each control step."""

    def control_step(self, t_s: float, dt_s: float, p_ned: Vec3, v_ned: Vec3,
                     q_ned_frd: Quat, w_frd: Vec3,
                     specific_force_frd: Vec3, on_ground: bool = False) -> MotorCommands:
        """One control period at sim time ``t_s`` (s, lasting ``dt_s``) given the true
        position (m, NED), velocity (m/s, NED), attitude (FRD in NED), body rates
        (rad/s, FRD), specific force (m/s^2, FRD) and contact (resting on the floor or
        a surface); the plant's motor commands."""
        ...

    def flight_state(self) -> FlightState:
        """The mode, armed and failsafe state now."""
        ...


class Face(Protocol):
    """A flight controller's MAVLink protocol behaviour, without I/O."""

    clock_rate: float
    """FCU seconds per sim second in the time stamps it sends (1: a true clock)."""
    signing: Signing
    """Its MAVLink signing: key, storage, and the unsigned messages it takes per link."""

    @property
    def ids(self) -> tuple[int, int]:
        """(system id, component id) it speaks as."""
        ...

    def receive(self, link: int, msg: Message, t_s: float) -> None:
        """Handle one decoded message that arrived on ``link`` at sim time ``t_s``."""
        ...

    def poll(self, t_s: float, streams: bool = True) -> list[tuple[int, Message]]:
        """(link, message) to send now: replies, then (``streams``) what falls due."""
        ...

    def heartbeat(self, t_s: float) -> Message | None:
        """A HEARTBEAT as of ``t_s``."""
        ...


class Params(Protocol):
    """A parameter table, read by name or index."""

    def __len__(self) -> int: ...

    def get(self, name: str) -> float:
        """The current value of ``name``."""
        ...

    def get_int(self, name: str) -> int:
        """The current value of ``name`` as int."""
        ...

    def name_at(self, index: int) -> str | None:
        """The name at ``index`` in a full list, None out of range."""
        ...


class Personality(Protocol):
    """One simulated autopilot: parameters, flight controller, MAVLink face."""

    @property
    def params(self) -> Params: ...

    @property
    def fcu(self) -> FlightController: ...

    @property
    def face(self) -> Face: ...

    @property
    def boots_on_first_client(self) -> bool:
        """Whether, with a TCP link, it starts nothing (sim time included) until a first
        client connects, as ArduPilot SITL waits on its TCP port."""
        ...
