"""The links' sections: ``fcu`` (MAVLink to the flight controller), ``mocap`` (motion
capture in) and ``gripper`` (the gripper controller's serial link, with its pulse widths).

MAVLink URLs are ``<scheme>:<host>:<port>`` or ``serial:<device>:<baud>``;
``pymavlink_url`` gives pymavlink's spelling.
"""

from __future__ import annotations

import enum
import ipaddress
import math
from dataclasses import dataclass, field
from pathlib import Path

from sav_offboard.config.validate import Checks, Section

MAVLINK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin", "serial")


class Autopilot(enum.Enum):
    """Which flight stack the FCU runs."""

    AUTO = "auto"
    """Decide from the FCU's heartbeat."""
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


def mavlink_url_problem(url: str) -> str | None:
    """Why ``url`` is not a MAVLink connection URL, or None when it is one."""
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in MAVLINK_SCHEMES:
        return (f"{url!r}: expected <scheme>:..., scheme one of {', '.join(MAVLINK_SCHEMES)} "
                "(e.g. udpin:0.0.0.0:14540 or serial:/dev/ttyS1:921600)")
    if scheme == "serial":
        path, sep, baud = rest.rpartition(":")
        if sep and path.startswith("/") and baud.isdigit() and int(baud) > 0:
            return None
        return f"{url!r}: expected serial:<device path>:<baud>, e.g. serial:/dev/ttyS1:921600"
    host, sep, port = rest.rpartition(":")
    if sep and host and port.isdigit() and 1 <= int(port) <= 65535:
        return None
    return f"{url!r}: expected {scheme}:<host>:<port> with a port in 1..65535"


def _is_ip_address(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def _check_url(c: Checks, key: str, url: str) -> None:
    problem = mavlink_url_problem(url)
    c.that(problem is None, key, problem or "")


def _pymavlink_url(url: str) -> str:
    """pymavlink's spelling of ``url``: serial ports are ``<path>,<baud>``."""
    scheme, _, rest = url.partition(":")
    if scheme == "serial":
        path, _, baud = rest.rpartition(":")
        return f"{path},{baud}"
    return url


@dataclass(frozen=True)
class SigningConfig(Section):
    """MAVLink 2 signing of a link (``sav_offboard.links.signing``): everything sent is
    signed, and only signed messages are taken (RADIO_STATUS excepted); the others are
    dropped and counted (``signature_rejected``)."""

    key_file: Path | None = None
    """The 32-byte secret (``sav-offboard keys generate FILE``), mode 0600 and owned by
    the user running the daemon; null: the link is not signed."""
    link_id: int = 1
    """Our signing link id, 0..255 (each sender's stream is its system, component and
    link id)."""
    timestamp_file: Path | None = None
    """Where the signing timestamp is kept across restarts (written every 10 s and at
    exit), e.g. /var/lib/sav-offboard/fcu-signing.timestamp; required with
    ``key_file``."""

    def check(self, c: Checks) -> None:
        c.that(0 <= self.link_id <= 255, "link_id", "must be a signing link id 0..255")
        c.that(self.key_file is None or self.timestamp_file is not None, "timestamp_file",
               "required with key_file: the signing timestamp must never go back, across "
               "restarts too")
        c.that(self.key_file is None or self.timestamp_file != self.key_file,
               "timestamp_file", "must not be the key file")

    @property
    def enabled(self) -> bool:
        """Whether the link is signed."""
        return self.key_file is not None


@dataclass(frozen=True)
class FcuConfig(Section):
    """The MAVLink link to the flight controller."""

    url: str = "udpin:0.0.0.0:14540"
    """Connection: ``udpin:<host>:<port>`` (PX4 SITL's onboard link sends to 14540),
    ``udpout:``, ``udp:``, ``tcp:<host>:<port>`` (ArduPilot SITL: tcp:127.0.0.1:5760),
    ``tcpin:``, or ``serial:<device>:<baud>`` (e.g. serial:/dev/ttyS1:921600)."""
    sysid: int = 1
    """Our MAVLink system id: the vehicle's (PX4 ignores onboard heartbeats otherwise)."""
    compid: int = 191
    """Our MAVLink component id (MAV_COMP_ID_ONBOARD_COMPUTER)."""
    target_sysid: int = 1
    """The flight controller's system id."""
    autopilot: Autopilot = Autopilot.AUTO
    """auto | px4 | ardupilot."""
    hover_thrust: float | str = "from_fcu"
    """Normalised hover thrust (0.05..0.95), or ``from_fcu``: read MPC_THR_HOVER (PX4) or
    MOT_THST_HOVER (ArduPilot) at start-up."""
    hover_thrust_fallback: float = 0.31
    """Used with ``from_fcu`` when the parameter cannot be read, normalised 0..1."""
    heartbeat_timeout_s: float = 3.5
    """No heartbeat for this long: the FCU link is lost, s. Three heartbeats missed at the
    FCU's 1 Hz (the MAVLink heartbeat protocol: on radio links 4 or 5 missed): one lost
    datagram must not end a flight (at 1.5 s, 10 % of the link lost for 5 s did, 4 trials
    in 5 of the fault campaign). A cut is caught sooner: nothing at all for 0.3 s."""
    heartbeat_wait_s: float = 30.0
    """How long start-up waits for the first heartbeat, and then for the flight controller
    to get ready, before the daemon gives up (exit 3), s."""
    ekf_origin_deg_m: tuple[float, float, float] = (22.3045, 114.1794, 10.0)
    """Latitude, longitude (WGS84, deg) and altitude (AMSL, m) of the local NED origin,
    sent as SET_GPS_GLOBAL_ORIGIN to an autopilot whose EKF needs it to use the mocap
    without GPS (ArduPilot). Only ground stations' maps show it."""
    signing: SigningConfig = field(default_factory=SigningConfig)
    """MAVLink 2 signing with the flight controller (its key provisioned with
    ``sav-offboard keys provision``)."""

    def check(self, c: Checks) -> None:
        _check_url(c, "url", self.url)
        lat, lon, alt = self.ekf_origin_deg_m
        c.that(-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt) and abs(alt) < 1e4,
               "ekf_origin_deg_m", "expected [latitude -90..90, longitude -180..180, altitude m]")
        for key in ("sysid", "target_sysid"):
            c.that(1 <= getattr(self, key) <= 255, key, "must be a MAVLink system id 1..255")
        c.that(1 <= self.compid <= 255, "compid", "must be a MAVLink component id 1..255")
        h = self.hover_thrust
        if isinstance(h, str):
            c.that(h == "from_fcu", "hover_thrust", f'expected a number or "from_fcu", got {h!r}')
        else:
            c.that(math.isfinite(h) and 0.05 <= h <= 0.95, "hover_thrust",
                   "must be in [0.05, 0.95] (normalised thrust)")
        c.that(0.05 <= self.hover_thrust_fallback <= 0.95, "hover_thrust_fallback",
               "must be in [0.05, 0.95] (normalised thrust)")
        c.positive("heartbeat_timeout_s", "heartbeat_wait_s")

    @property
    def pymavlink_url(self) -> str:
        """The connection string for ``pymavlink.mavutil.mavlink_connection``."""
        return _pymavlink_url(self.url)

    @property
    def hover_thrust_from_fcu(self) -> bool:
        """True when the hover thrust is read from the FCU's parameter."""
        return isinstance(self.hover_thrust, str)

    @property
    def hover_thrust_norm(self) -> float:
        """The configured hover thrust, or the fallback with ``from_fcu``, normalised."""
        h = self.hover_thrust
        return self.hover_thrust_fallback if isinstance(h, str) else float(h)


@dataclass(frozen=True)
class MocapConfig(Section):
    """Motion capture: a bridge sending ATT_POS_MOCAP / ODOMETRY over MAVLink."""

    url: str = "udpin:0.0.0.0:14560"
    """Where mocap arrives (same URL forms as ``fcu.url``)."""
    stale_s: float = 0.5
    """A pose older than this means mocap is lost, s (the failsafe's threshold)."""
    forward_to_fcu: bool = True
    """Forward each pose to the FCU as vision (VISION_POSITION_ESTIMATE) for its EKF."""
    allow_senders: tuple[str, ...] = ()
    """IP addresses mocap is taken from (the bridge's); empty: any. Others are dropped
    and counted (``foreign``)."""
    allow_ids: tuple[tuple[int, int], ...] = ()
    """MAVLink [system id, component id] pairs mocap is taken from; empty: any."""
    max_speed_m_s: float = 10.0
    """The fastest the vehicle moves: a pose further from the last one than this allows
    since then (plus ``jump_margin_m``) is rejected, m/s."""
    jump_margin_m: float = 0.05
    """Noise allowed on top of the motion between two poses, m."""
    frozen_count: int = 25
    """This many identical poses in a row (bit for bit, fresh stamps) are frozen and
    rejected from then on (0: never)."""
    stamp_jump_s: float = 0.5
    """A bridge's stamps may run ahead of our clock by this much between two of its
    samples; further, or going back (by less than 1 s, a restart), is rejected, s."""
    reject_lost_s: float = 0.3
    """Rejections for this long with none accepted: the mocap counts as lost (the
    mocap-lost failsafe: hold, then land), s."""
    innovation_gate_m: float = 0.02
    """A pose further than this from where the FCU's IMU says the vehicle is (the IMU's
    prediction, corrected by the poses taken) is rejected, m (0: no such gate)."""
    innovation_walk_m_s1_5: float = 0.06
    """While no pose is taken the innovation gate widens by this times t^1.5 after t s
    (the IMU's prediction running on its own: its noise integrated twice), m/s^1.5."""
    signing: SigningConfig = field(default_factory=SigningConfig)
    """MAVLink 2 signing, when the bridge signs: unsigned poses are then dropped and
    counted."""

    def check(self, c: Checks) -> None:
        _check_url(c, "url", self.url)
        c.positive("stale_s", "max_speed_m_s", "stamp_jump_s", "reject_lost_s")
        c.non_negative("jump_margin_m", "innovation_gate_m", "innovation_walk_m_s1_5")
        c.that(self.frozen_count >= 0, "frozen_count", "must be >= 0")
        for address in self.allow_senders:
            c.that(_is_ip_address(address), "allow_senders",
                   f"{address!r} is not an IP address")
        for sysid, compid in self.allow_ids:
            c.that(1 <= sysid <= 255 and 0 <= compid <= 255, "allow_ids",
                   f"[{sysid}, {compid}]: expected [system id 1..255, component id 0..255]")

    @property
    def pymavlink_url(self) -> str:
        """The connection string for pymavlink."""
        return _pymavlink_url(self.url)


@dataclass(frozen=True)
class GripperPwmConfig(Section):
    """Pulse widths the gripper's controller takes, us."""

    rest_us: int = 800
    """Valves idle (the gripper's rest state), us."""
    open_us: int = 1200
    """Fully open: fingers deflated, us."""
    closed_us: int = 1600
    """Fully closed: fingers inflated, us."""

    def check(self, c: Checks) -> None:
        for key in ("rest_us", "open_us", "closed_us"):
            c.that(500 <= getattr(self, key) <= 2500, key,
                   "must be a pulse width in [500, 2500] us")
        c.that(len({self.rest_us, self.open_us, self.closed_us}) == 3, "closed_us",
               "rest, open and closed pulse widths must differ")


@dataclass(frozen=True)
class GripperConfig(Section):
    """The serial link to the gripper's controller (docs/gripper-protocol.md)."""

    port: str = "/tmp/sav-gripper"
    """Serial device path (the SITL's pty symlink, or e.g. /dev/serial/by-id/...)."""
    baud: int = 115200
    """Bits per second."""
    timeout_s: float = 0.5
    """A command not answered by then has failed, s."""
    status_stale_s: float = 1.0
    """No status line for this long: the gripper counts as lost, s (status at 10 Hz)."""
    pwm: GripperPwmConfig = field(default_factory=GripperPwmConfig)
    """Pulse widths for rest, open and closed, us."""

    def check(self, c: Checks) -> None:
        c.that(self.port.startswith("/"), "port", "must be an absolute device path")
        c.that(self.baud > 0, "baud", "must be > 0")
        c.positive("timeout_s", "status_stale_s")
