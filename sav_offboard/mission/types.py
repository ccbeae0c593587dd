"""What the mission state machine is given each step and returns, and its states.

The machine itself is in ``sav_offboard.mission.machine``, its configuration in
``sav_offboard.config.mission``. Everything here is plain data: frozen dataclasses (units
in the field docstrings) and enums. Positions are absolute in the world NED frame the
vehicle estimate uses (mocap / FCU local frame).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from sav_offboard.control.reference import Reference
from sav_offboard.frames import FloatArray


class MissionState(enum.Enum):
    """States of the grasp state machine (paper, Fig. 3) plus failsafe states."""

    PREFLIGHT = "preflight checks"
    ARMING = "arming in offboard"
    TAKEOFF = "taking off"
    GOTO_OBJECT = "flying to the object"
    DESCEND = "descending onto the object"
    GRASP = "grasping"
    LIFT = "lifting the object"
    TRANSPORT = "transporting the object"
    RELEASE = "releasing the object"
    HOVER = "hovering"
    GOTO_START = "flying to the trajectory start"
    TRAJECTORY = "flying the trajectory"
    RETURN = "returning"
    HOLD = "holding on the FCU's estimate"
    LAND = "landing"
    TOUCHDOWN = "on the ground: thrust to idle, confirming touchdown"
    FCU_LAND = "landing by the FCU"
    DISARM = "disarming"
    DONE = "done"
    ABORTED = "aborted: not commanding"


class FailsafeReason(enum.Enum):
    """Why the mission left its plan; values read as messages."""

    PREFLIGHT_TIMEOUT = "preflight checks did not pass in time: mission not started"
    ARMING_FAILED = "not armed in offboard in time: disarming"
    CHECK_LOST_ON_GROUND = "a preflight check failed before take-off: disarming"
    FCU_LINK_LOST = "FCU link lost: commanding stopped, the FCU's own failsafe acts"
    LEFT_OFFBOARD = "vehicle left offboard (pilot or FCU failsafe): commanding stopped"
    DISARMED_IN_FLIGHT = "vehicle disarmed in flight: commanding stopped"
    SHUTDOWN = "shutdown requested: landing and finishing"
    SOLVER_FAILED = "controller failed: safe command, then landing"
    SOLVER_FAILED_PERSISTENT = "controller kept failing: landing handed to the FCU"
    ESTIMATOR_LOST = "FCU estimator unhealthy: landing"
    MOCAP_LOST = "mocap lost: holding on the FCU's estimate"
    MOCAP_TIMEOUT = "mocap did not come back: landing on the FCU's estimate"
    TARGET_NOT_REACHED = "target not reached in time: landing"
    THRUST_LIMIT = "at full thrust and still below the reference: more than it can lift, landing"
    LAND_NOT_DETECTED = "touchdown not detected in time: landing handed to the FCU"
    FCU_NOT_LANDED = "the FCU does not report landed at idle: landing handed to the FCU"
    DISARM_FORCED = "disarm refused after touchdown: forcing it"
    GRIPPER_LOST = "gripper link lost: grasp abandoned"
    GRIPPER_FAILED = "gripper command failed or unanswered: grasp abandoned"
    GRASP_NOT_CONFIRMED = "grasp not confirmed (pressure / added mass): grasp abandoned"
    LIFTOFF_NOT_SEEN = "no lift-off at the take-off's highest thrust: disarming"


class CommandMode(enum.Enum):
    """What the daemon sends to the FCU this step."""

    NONE = "send nothing"
    """No setpoints (before arming, after finishing, when never fighting the pilot)."""
    IDLE = "level attitude at idle thrust"
    """A level attitude at the idle thrust: keeps the offboard stream alive on the ground."""
    TRACK = "run the controller on the reference"
    """Solve the controller on ``reference``; on a failed solve it gives its safe command."""
    LIFTOFF = "level attitude, thrust ramping up until lift-off"
    """A level attitude at a thrust rising with ``MissionOutput.liftoff_s`` (the take-off's
    ramp, ``takeoff.liftoff_*``): the thrust that lifts the vehicle is found, not assumed."""


# --- per step --------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionInputs:
    """What the daemon knows at a step.

    p_ned (3,) m and v_ned (3,) m/s: the vehicle estimate in use (mocap-based, or the FCU's
    own when mocap is lost). yaw_rad: its heading (NaN: unknown).
    mocap_age_s: age of the newest mocap sample, s (inf: none yet).
    estimator_ok: the FCU reports a valid local position estimate.
    gripper_ok: the gripper link is up and its status fresh.
    gripper_pressure_kpa: newest gripper pressure, kPa (NaN: unknown).
    gripper_applied_us: pulse width of the newest command the gripper acknowledged.
    gripper_failed_us: pulse width of the newest command that failed (ERR or no answer),
    None once a later command succeeded.
    solver_ok: the controller's last solve succeeded.
    at_thrust_limit: the last command was at full thrust with the vehicle below its
    reference (``core/stuck.py``'s ``at_thrust_limit``).
    d_ned: the observer's disturbance estimate (3,), m/s^2, NED (None: no observer).
    landed: the FCU's landed state (None: not reported).
    shutdown_requested: SIGTERM (or the operator) asks the mission to land and finish.
    fcu_prearm_ok: the FCU's own pre-arm checks pass (SYS_STATUS; True when not reported).
    spooling: armed, but the motors have not spun up yet (ArduPilot idles them for 2 s
    after arming): no thrust answers a command until then.
    fcu_land_mode_on_ground: the FCU's land detector cannot be relied on in the offboard
    mode (ArduCopter in GUIDED_NOGPS with thrust): once on the ground at idle, the vehicle
    is handed to the FCU's own land mode, which lands it.
    """

    p_ned: FloatArray
    v_ned: FloatArray
    fcu_connected: bool
    armed: bool
    in_offboard: bool
    mocap_age_s: float
    estimator_ok: bool = True
    gripper_ok: bool = True
    gripper_pressure_kpa: float = math.nan
    gripper_applied_us: int | None = None
    gripper_failed_us: int | None = None
    solver_ok: bool = True
    at_thrust_limit: bool = False
    d_ned: FloatArray | None = None
    landed: bool | None = None
    shutdown_requested: bool = False
    yaw_rad: float = math.nan
    fcu_prearm_ok: bool = True
    spooling: bool = False
    fcu_land_mode_on_ground: bool = False


@dataclass(frozen=True)
class MissionOutput:
    """What the daemon does this step.

    reference: the trajectory to fly, on the mission's clock (sample it at t_s, or over the
    horizon from t_s); None when nothing is commanded. command_mode: NONE / IDLE / TRACK.
    observer_on: apply the observer's d_ned (off on the ground, in take-off and landing).
    gripper_pwm_us: pulse width wanted from the gripper, us.
    request_*: levels, true while the mission wants the FCU to do it and it has not
    happened yet; the FCU link decides how often to resend. force_disarm: disarm even
    though the FCU thinks it is airborne.
    failsafe: the reason raised at this step (each occurrence once), else None.
    active_failsafe: the newest reason raised so far (it stays).
    waiting_for: the preflight checks still failing (names), for the status line.
    idle_fraction: in IDLE, how far the thrust has come from the last tracked command's
    to idle (0..1; 1: at idle), for the ramp after ground contact.
    liftoff_s: in LIFTOFF, the time since the thrust ramp began, s. lifted_off: the
    mocap saw the lift-off at this step (the thrust now gives the hover thrust's estimate).
    """

    t_s: float
    state: MissionState
    reference: Reference | None
    command_mode: CommandMode
    observer_on: bool
    gripper_pwm_us: int
    request_offboard: bool = False
    request_arm: bool = False
    request_disarm: bool = False
    force_disarm: bool = False
    request_land_fcu: bool = False
    failsafe: FailsafeReason | None = None
    active_failsafe: FailsafeReason | None = None
    waiting_for: tuple[str, ...] = ()
    done: bool = False
    idle_fraction: float = 1.0
    liftoff_s: float = math.nan
    lifted_off: bool = False

    @property
    def status_text(self) -> str:
        """One line for the service status and the operator."""
        text = self.state.value
        if self.waiting_for:
            text += " (waiting for " + ", ".join(self.waiting_for) + ")"
        if self.active_failsafe is not None:
            text += "; " + self.active_failsafe.value
        return text
