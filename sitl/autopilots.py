"""The simulated autopilots by name, and the one place that builds the one a run asks for.

``build_personality`` turns the CLI's or the test's choice ("px4", "ardupilot") and the
scenario into a ``sitl.common.personality.Personality``; the simulator then talks to it
through that protocol only. The links the simulator opens are, in order: onboard UDP,
ground-station UDP, and TCP when there is one; each personality gives them its own
meaning (PX4: a MAVLink instance mode per link; ArduCopter: the serial port number).
"""

from __future__ import annotations

from collections.abc import Sequence

from sitl.ardupilot.vehicle import build_ardupilot
from sitl.common.personality import Personality
from sitl.common.sensors import SensorNoise
from sitl.px4.params import PX4_PARAMS
from sitl.px4.streams import LinkMode
from sitl.px4.vehicle import build_px4
from sitl.scenario import Scenario

AUTOPILOTS = ("px4", "ardupilot")

_PX4_LINKS = (LinkMode.ONBOARD, LinkMode.NORMAL)
_PX4_TCP_LINK = LinkMode.NORMAL
_ARDUPILOT_SERIALS = (2, 1)
"""ArduPilot SITL's ports: SERIAL2 the companion's (onboard), SERIAL1 the ground station's."""
_ARDUPILOT_TCP_SERIAL = 0
"""ArduPilot SITL serves SERIAL0 on TCP."""


def sensor_noise_of(scenario: Scenario) -> SensorNoise:
    """The flight controller's sensor errors from the scenario's IMU noise section."""
    imu = scenario.noise.imu
    return SensorNoise(
        accel_noise_m_s2=imu.accel_noise_std_m_s2,
        gyro_noise_rad_s=imu.gyro_noise_std_rad_s,
        accel_bias_frd_m_s2=tuple(imu.accel_bias_m_s2),  # type: ignore[arg-type]
        gyro_bias_frd_rad_s=tuple(imu.gyro_bias_rad_s),  # type: ignore[arg-type]
    )


def build_personality(autopilot: str, scenario: Scenario, tcp_link: bool,
                      first_heartbeat_s: float = 0.0,
                      defaults: Sequence[str] = ()) -> Personality:
    """The ``autopilot`` ("px4" or "ardupilot") for ``scenario``, with a TCP link after
    the two UDP ones if ``tcp_link``. ``first_heartbeat_s`` (s, PX4) delays its streams;
    ``defaults`` are .parm files (ArduPilot). ValueError for an unknown name;
    PersonalityError when it cannot be built."""
    sc = scenario
    p0 = tuple(float(x) for x in sc.start_p_ned)
    noise = sensor_noise_of(sc)
    if autopilot == "px4":
        links = (*_PX4_LINKS, _PX4_TCP_LINK) if tcp_link else _PX4_LINKS
        return build_px4(sc.fcu, sc.rng("fcu"), noise, p0,  # type: ignore[arg-type]
                         sc.start_yaw_rad, links, first_heartbeat_s,
                         estimate_errors=sc.noise.fcu_estimate_errors)
    if autopilot == "ardupilot":
        serials = (*_ARDUPILOT_SERIALS, _ARDUPILOT_TCP_SERIAL) if tcp_link \
            else _ARDUPILOT_SERIALS
        return build_ardupilot(sc.fcu, sc.rng("fcu"), noise, p0,  # type: ignore[arg-type]
                               sc.start_yaw_rad, serials, defaults,
                               frozenset(d.name for d in PX4_PARAMS))
    raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
