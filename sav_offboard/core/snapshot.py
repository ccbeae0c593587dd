"""What one control tick reads: every fact the flight core needs, already judged.

The links' side (``sav_offboard.daemon.inputs``) builds a ``TelemetrySnapshot`` at each
tick from the newest samples, saying what is fresh and what is not; the core
(``sav_offboard.core.flight``) never sees a link, a socket or a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from sav_offboard.control.observer import Measurement
from sav_offboard.frames import FloatArray


class AttitudeSource(Enum):
    """Whose attitude a snapshot's ``q_ned_frd`` is; the value is the flight log's name."""

    MOCAP = "mocap"
    FCU = "fcu"
    NONE = ""


@dataclass(frozen=True)
class TelemetrySnapshot:
    """The vehicle and its links as one tick sees them.

    p_ned (3,) m: the position in use (mocap's while fresh, else the FCU's estimate);
    v_ned (3,) m/s: the FCU's estimate; q_ned_frd (4,), w first: mocap's attitude while
    fresh (the FCU's tilt estimate can be degrees off), else the FCU's; q_source says
    which. Each None when there is no fresh one. q_fcu_ned_frd (4,): the FCU's own
    attitude estimate (None: not fresh), to measure its tilt error against mocap's.
    measurement: the samples new since the previous tick, for the observer (mocap
    position, FCU velocity, IMU a_frd).
    fcu_connected: heartbeats come, the link is not silent, and bring-up is done.
    armed, in_offboard, fcu_prearm_ok, landed (None: not reported): the FCU's word.
    spooling: armed, but the motors have not spun up yet. estimator_ok: the FCU's attitude
    and position estimates are fresh. mocap_age_s: age of the newest pose, s (inf: none).
    gripper_ok: its status is fresh; gripper_pressure_kpa (NaN: unknown);
    gripper_applied_us / gripper_failed_us: the gripper commander's outcome, us.
    shutdown_requested: SIGTERM. idle_thrust_norm: the autopilot's own idle thrust,
    normalised (None: the config's). fcu_land_mode_on_ground: the autopilot lands in its
    own land mode, not in the offboard one (``Flavour.land_mode_on_ground``). late_s: how
    late the tick came against its deadline, s (0 in lock-step); missed_ticks: whole
    periods the loop skipped before it.
    """

    p_ned: FloatArray | None
    v_ned: FloatArray | None
    q_ned_frd: FloatArray | None
    measurement: Measurement = field(default_factory=Measurement)
    fcu_connected: bool = True
    armed: bool = False
    in_offboard: bool = False
    fcu_prearm_ok: bool = True
    landed: bool | None = None
    spooling: bool = False
    estimator_ok: bool = True
    mocap_age_s: float = math.inf
    gripper_ok: bool = True
    gripper_pressure_kpa: float = math.nan
    gripper_applied_us: int | None = None
    gripper_failed_us: int | None = None
    shutdown_requested: bool = False
    idle_thrust_norm: float | None = None
    fcu_land_mode_on_ground: bool = False
    late_s: float = 0.0
    missed_ticks: int = 0
    q_source: AttitudeSource = AttitudeSource.NONE
    q_fcu_ned_frd: FloatArray | None = None
