"""The commander: arming, mode switching, failsafes and auto-disarm as a pure state machine.

Behaviour follows a real PX4 (main, late 2024) seen from MAVLink:

- Arming is refused (TEMPORARILY_REJECTED plus a STATUSTEXT reason) while the
  estimator is not ready, in a mode whose requirements are not met (position modes need
  a local position, OFFBOARD needs a live offboard signal, stick modes need manual
  control, which this vehicle never has), and always runs these checks, forced or not.
- Any mode can be selected while disarmed (the heartbeat shows it even if arming there
  would fail); while armed, a mode whose requirements are not met is refused.
- The offboard signal is present while a setpoint arrived within the last 0.5 s, and
  is lost COM_OF_LOSS_T after that. Losing it in OFFBOARD while armed triggers the
  COM_OBL_RC_ACT failsafe at once (PX4 only delays failsafes with COM_FAIL_ACT_T when a
  pilot could take over; offboard loss is not such a failsafe), falling back like PX4
  when the chosen mode cannot run (Position -> Altitude -> Stabilized -> Hold -> Return
  -> Land -> Terminate). The failsafe stays until the user changes mode or disarms.
- The battery failsafe (PX4's battery module, ``Battery::determineWarning``, and
  ``Failsafe::checkStateAndMode`` with ``fromBatteryWarningActParam``): the warning level
  from the remaining charge (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR) only ever rises;
  armed, a rise to critical runs COM_LOW_BAT_ACT (0 warn, 2 Land, 3 Return), a rise to
  emergency lands unless it is 0; low only warns. Like offboard loss, not delayed.
- Auto-disarm: COM_DISARM_LAND after landing, COM_DISARM_PRFLT after arming if the
  vehicle never took off. Disarming while not landed needs the force value 21196.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from sitl.common.mavlink import MavResult, Severity
from sitl.px4.modes import MANUAL_INPUT_MODES, POSITION_MODES, NavState
from sitl.px4.params import ParamTable

OFFBOARD_RECENT_S = 0.5
"""A setpoint younger than this counts as a live offboard signal (PX4: at least 2 Hz)."""


class Reason(enum.Enum):
    """Why the commander refused or did something; values are the STATUSTEXT it sends."""

    HEALTH = "Arming denied: Resolve system health failures first"
    NO_LOCAL_POSITION = "Arming denied: no valid local position"
    NO_OFFBOARD_SIGNAL = "Arming denied: No offboard signal"
    NO_MANUAL_CONTROL = "Arming denied: manual control lost"
    NOT_LANDED = "Disarming denied: not landed"
    MODE_NO_POSITION = "Switching to mode is currently not possible: no local position"
    MODE_NO_OFFBOARD = "Switching to Offboard is currently not possible: No offboard signal"
    MODE_NO_MANUAL = "Switching to mode is currently not possible: No manual control input"
    UNKNOWN_MODE = "Unknown mode requested"
    FAILSAFE = "Failsafe activated"
    ARMED = "Armed by external command"
    DISARMED = "Disarmed by external command"
    DISARMED_LANDED = "Disarmed by landing"
    DISARMED_PREFLIGHT = "Disarmed by auto preflight disarming"
    DISARMED_FAILSAFE = "Disarmed by failsafe"
    BATTERY_LOW = "Low battery level"
    BATTERY_CRITICAL = "Critical battery level: failsafe"
    BATTERY_EMERGENCY = "Emergency battery level: landing"
    BATTERY_WARNING = "Critical battery level"


class BatteryWarning(enum.IntEnum):
    """PX4's battery_status warning levels (uORB battery_status.msg)."""

    NONE = 0
    LOW = 1
    CRITICAL = 2
    EMERGENCY = 3


def battery_warning(remaining: float, params: ParamTable) -> BatteryWarning:
    """The warning level of a pack with ``remaining`` (0..1) charge (PX4
    ``Battery::determineWarning``: at or below each threshold)."""
    if remaining <= params.get("BAT_EMERGEN_THR"):
        return BatteryWarning.EMERGENCY
    if remaining <= params.get("BAT_CRIT_THR"):
        return BatteryWarning.CRITICAL
    if remaining <= params.get("BAT_LOW_THR"):
        return BatteryWarning.LOW
    return BatteryWarning.NONE


@dataclass(frozen=True)
class Notice:
    """A message for the ground station: severity and reason."""

    severity: Severity
    reason: Reason


@dataclass(frozen=True)
class Health:
    """What the estimator can do now (the inputs of PX4's mode requirements)."""

    attitude_valid: bool
    local_position_valid: bool
    local_altitude_valid: bool
    estimator_ready: bool


_OBL_ACTIONS: dict[int, NavState | str] = {
    0: NavState.POSCTL,
    1: NavState.ALTCTL,
    2: NavState.STABILIZED,
    3: NavState.AUTO_RTL,
    4: NavState.AUTO_LAND,
    5: NavState.AUTO_LOITER,
    6: "terminate",
    7: "disarm",
}

_FALLBACK_CHAIN = (
    NavState.POSCTL,
    NavState.ALTCTL,
    NavState.STABILIZED,
    NavState.AUTO_LOITER,
    NavState.AUTO_RTL,
    NavState.AUTO_LAND,
)


class Commander:
    """State: ``armed``, ``nav_state`` (what runs), ``user_nav_state``, ``failsafe``."""

    def __init__(self, params: ParamTable) -> None:
        self.params = params
        self.armed = False
        self.nav_state = NavState.AUTO_LOITER
        self.user_nav_state = NavState.AUTO_LOITER
        self.failsafe = False
        self.terminated = False
        self.have_taken_off = False
        self._last_offboard_s: float | None = None
        self._landed_since_s: float | None = None
        self._was_landed = True
        self.battery_warning = BatteryWarning.NONE
        self.notices: list[Notice] = []

    # -- inputs -------------------------------------------------------------------------

    def on_offboard_setpoint(self, t_s: float) -> None:
        """An offboard setpoint (attitude or rates) arrived: proof of life."""
        self._last_offboard_s = t_s

    def offboard_signal(self, t_s: float) -> bool:
        """Whether the offboard signal counts as present at ``t_s`` (with PX4's hysteresis)."""
        if self._last_offboard_s is None:
            return False
        loss = max(self.params.get("COM_OF_LOSS_T"), 0.0)
        return t_s - self._last_offboard_s < OFFBOARD_RECENT_S + loss

    def _can_run(self, nav: NavState, t_s: float, health: Health) -> bool:
        if nav in POSITION_MODES and not health.local_position_valid:
            return False
        if nav is NavState.ALTCTL and not health.local_altitude_valid:
            return False
        if nav is NavState.OFFBOARD and not self.offboard_signal(t_s):
            return False
        return health.attitude_valid

    def _mode_refusal(self, nav: NavState, t_s: float, health: Health) -> Reason | None:
        if nav in MANUAL_INPUT_MODES:
            return Reason.MODE_NO_MANUAL
        if nav in POSITION_MODES and not health.local_position_valid:
            return Reason.MODE_NO_POSITION
        if nav is NavState.OFFBOARD and not self.offboard_signal(t_s):
            return Reason.MODE_NO_OFFBOARD
        return None

    # -- commands -----------------------------------------------------------------------

    def request_mode(self, nav: NavState, t_s: float, health: Health) -> MavResult:
        """A mode switch (DO_SET_MODE, NAV_LAND, ...). Accepted while disarmed regardless."""
        if self.terminated:
            return MavResult.TEMPORARILY_REJECTED
        if self.armed:
            why = self._mode_refusal(nav, t_s, health)
            if why is not None:
                self._notice(Severity.CRITICAL, why)
                return MavResult.TEMPORARILY_REJECTED
        self.user_nav_state = nav
        self.nav_state = nav
        self.failsafe = False
        return MavResult.ACCEPTED

    def arm_check(self, t_s: float, health: Health) -> Reason | None:
        """Why arming would be refused now (None: it would be accepted)."""
        nav = self.user_nav_state
        if not health.estimator_ready or not health.attitude_valid:
            return Reason.HEALTH
        if nav in MANUAL_INPUT_MODES:
            return Reason.NO_MANUAL_CONTROL
        if nav in POSITION_MODES and not health.local_position_valid:
            return Reason.NO_LOCAL_POSITION
        if nav is NavState.OFFBOARD and not self.offboard_signal(t_s):
            return Reason.NO_OFFBOARD_SIGNAL
        return None

    def request_arm(self, t_s: float, health: Health, forced: bool) -> MavResult:
        """COMPONENT_ARM_DISARM param1 = 1. Checks run even when forced (MAVLink)."""
        if self.armed:
            return MavResult.ACCEPTED
        why = self.arm_check(t_s, health)
        if why is not None:
            self._notice(Severity.CRITICAL, why)
            return MavResult.TEMPORARILY_REJECTED
        self.armed = True
        self.terminated = False
        self.failsafe = False
        self.nav_state = self.user_nav_state
        self.have_taken_off = False
        self._landed_since_s = t_s
        self._was_landed = True
        self._notice(Severity.INFO, Reason.ARMED)
        return MavResult.ACCEPTED

    def request_disarm(self, t_s: float, landed: bool, forced: bool) -> MavResult:
        """COMPONENT_ARM_DISARM param1 = 0: refused while flying unless forced."""
        if not self.armed:
            return MavResult.ACCEPTED
        if not landed and not forced:
            self._notice(Severity.CRITICAL, Reason.NOT_LANDED)
            return MavResult.TEMPORARILY_REJECTED
        self._disarm(Reason.DISARMED)
        return MavResult.ACCEPTED

    def takeoff_done(self) -> None:
        """The FCU reached the take-off altitude: PX4 then holds (AUTO.LOITER)."""
        if self.nav_state is NavState.AUTO_TAKEOFF:
            self.nav_state = self.user_nav_state = NavState.AUTO_LOITER

    # -- periodic -----------------------------------------------------------------------

    def update(self, t_s: float, health: Health, landed: bool,
               battery_remaining: float = 1.0) -> None:
        """Run failsafe checks and auto-disarm at ``t_s`` (``battery_remaining``: the
        battery monitor's charge, 0..1)."""
        warning = battery_warning(battery_remaining, self.params)
        risen = warning > self.battery_warning
        if risen:
            self.battery_warning = warning  # PX4 latches the worst level seen
        if not self.armed:
            self._was_landed = True
            return
        if not landed and self._was_landed:
            self.have_taken_off = True
        if landed and not self._was_landed:
            self._landed_since_s = t_s
        self._was_landed = landed

        if (
            self.user_nav_state is NavState.OFFBOARD
            and not self.failsafe
            and not self.offboard_signal(t_s)
        ):
            self._enter_failsafe(t_s, health)
            if not self.armed:
                return
        if risen and not landed:
            self._battery_failsafe(t_s, health, warning)

        if landed and self._landed_since_s is not None:
            if self.have_taken_off:
                timeout = self.params.get("COM_DISARM_LAND")
                reason = Reason.DISARMED_LANDED
            else:
                timeout = self.params.get("COM_DISARM_PRFLT")
                reason = Reason.DISARMED_PREFLIGHT
            if timeout > 0.0 and t_s - self._landed_since_s >= timeout:
                self._disarm(reason)

    def _battery_failsafe(self, t_s: float, health: Health, warning: BatteryWarning) -> None:
        act = self.params.get_int("COM_LOW_BAT_ACT")
        if warning is BatteryWarning.LOW or act == 0:
            self._notice(Severity.WARNING, Reason.BATTERY_LOW if warning is BatteryWarning.LOW
                         else Reason.BATTERY_WARNING)  # fmt: skip
            return
        nav = NavState.AUTO_RTL if warning is BatteryWarning.CRITICAL and act in (1, 3) \
            else NavState.AUTO_LAND
        if self.nav_state in (nav, NavState.AUTO_LAND):
            return
        self._notice(Severity.CRITICAL, Reason.BATTERY_CRITICAL if warning is
                     BatteryWarning.CRITICAL else Reason.BATTERY_EMERGENCY)  # fmt: skip
        chain = _FALLBACK_CHAIN[_FALLBACK_CHAIN.index(nav):]
        for fallback in chain:
            if self._can_run(fallback, t_s, health):
                self.nav_state = self.user_nav_state = fallback
                self.failsafe = True
                return

    def _enter_failsafe(self, t_s: float, health: Health) -> None:
        action = _OBL_ACTIONS.get(self.params.get_int("COM_OBL_RC_ACT"), NavState.POSCTL)
        self._notice(Severity.CRITICAL, Reason.FAILSAFE)
        if action == "disarm":
            self._disarm(Reason.DISARMED_FAILSAFE)
            return
        if action == "terminate":
            self.failsafe = True
            self.terminated = True
            self.nav_state = NavState.TERMINATION
            return
        assert isinstance(action, NavState)
        chain = _FALLBACK_CHAIN[_FALLBACK_CHAIN.index(action):]
        for nav in chain:
            if self._can_run(nav, t_s, health):
                # The fallback becomes the mode the vehicle is in until the user picks another.
                self.nav_state = self.user_nav_state = nav
                break
        else:
            self.terminated = True
            self.nav_state = NavState.TERMINATION
        self.failsafe = True

    def _disarm(self, reason: Reason) -> None:
        self.armed = False
        self.failsafe = False
        self._landed_since_s = None
        if self.nav_state is NavState.TERMINATION:
            self.nav_state = self.user_nav_state
        self._notice(Severity.INFO if reason is Reason.DISARMED else Severity.NOTICE, reason)

    def _notice(self, severity: Severity, reason: Reason) -> None:
        self.notices.append(Notice(severity, reason))

    def drain_notices(self) -> list[Notice]:
        """Take the notices queued since the last call."""
        out, self.notices = self.notices, []
        return out
