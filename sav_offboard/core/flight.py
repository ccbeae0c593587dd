"""The flight core: one control tick as a pure function of time and telemetry.

``FlightCore(control, mission, hover_thrust_norm).step(now_s, TelemetrySnapshot) ->
TickOutput``. Per tick: observer step -> mission step -> controller -> what to send:
the attitude and thrust command (or none), the FCU requests due now (offboard, arm,
disarm, land, as data; each resent at most once a second while the mission wants it),
the gripper's pulse width, the flight-log record and the status. The core owns the
observer, the mission, the controller and the flight statistics; it has no socket, no
clock and no event loop: the drivers (``sav_offboard.daemon``) pass the time in and send
what comes out, in real time or in lock-step. (The ``timer`` it is given only measures
how long the observer and the mission took, for the log's ``*_time_s`` columns.)
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sav_offboard.config.control import ControlConfig
from sav_offboard.config.mission import MissionConfig
from sav_offboard.control.factory import feeds_disturbance, make_controller
from sav_offboard.control.observer import DisturbanceObserver, ObserverEstimate
from sav_offboard.control.types import (
    AttitudeThrustCommand,
    CommandStatus,
    ReferenceSample,
    VehicleState,
)
from sav_offboard.core.fcu_tilt import FcuTiltError
from sav_offboard.core.hover import hover_disturbance_ned, hover_thrust_of, liftoff_hover_thrust
from sav_offboard.core.restart import FOUND_ARMED, GuardStep, StartGuard
from sav_offboard.core.snapshot import AttitudeSource, TelemetrySnapshot
from sav_offboard.core.stats import FlightStats
from sav_offboard.core.stuck import StuckDetector, at_thrust_limit
from sav_offboard.frames import GRAVITY_M_S2, FloatArray, quat_to_euler, quat_to_rotmat
from sav_offboard.logs.flightlog import ControllerRecord
from sav_offboard.mission.machine import Mission
from sav_offboard.mission.types import (
    CommandMode,
    MissionInputs,
    MissionOutput,
    MissionState,
)

log = logging.getLogger(__name__)

_TRACKING_STATES = frozenset(
    {MissionState.HOVER, MissionState.TRAJECTORY, MissionState.GOTO_OBJECT,
     MissionState.TRANSPORT, MissionState.RETURN, MissionState.GOTO_START}
)  # fmt: skip
_ON_THE_FLOOR = frozenset({MissionState.PREFLIGHT, MissionState.ARMING})
"""Before the take-off: no hover thrust measured on this flight."""
REQUEST_RETRY_S = 1.0
"""A request the mission still wants is sent again after this long, s."""


class FcuRequest(enum.Enum):
    """What the mission asks of the FCU (the flavour says how: ``links.flavour``)."""

    OFFBOARD = "offboard"
    ARM = "arm"
    DISARM = "disarm"
    FORCE_DISARM = "force disarm"
    LAND = "land"


# A forced disarm is the disarm insisted on: paced as one with it.
_PACED_AS = {FcuRequest.FORCE_DISARM: FcuRequest.DISARM}


@dataclass(frozen=True)
class FlightStatus:
    """The flight at a tick, for the service status and the operator.

    text: the mission's status line. mission_state: its state's name. error_m: distance
    of the estimate from the reference, m (NaN: none). d_ned (3,) m/s^2: the disturbance
    fed to the controller. solve_time_s: the newest command's compute time, s (NaN: none).
    """

    text: str
    mission_state: str
    error_m: float
    d_ned: FloatArray
    solve_time_s: float

    def line(self, t_s: float) -> str:
        """One operator line at ``t_s`` (s since the flight began)."""
        d, err, solve_ms = self.d_ned, self.error_m, self.solve_time_s * 1e3
        return (
            f"t={t_s:6.1f}s {self.mission_state:<11} err {err * 100:5.1f} cm "
            f"d_W ({d[0]:+.2f} {d[1]:+.2f} {d[2]:+.2f}) m/s2 solve {solve_ms:4.2f} ms"
            f" | {self.text}"
        )


@dataclass(frozen=True)
class TickOutput:
    """What the drivers do after a tick.

    command: the SET_ATTITUDE_TARGET to send (None: send none). requests: the FCU
    requests to send now. gripper_pwm_us: the pulse width wanted of the gripper, us
    (None: leave it as it is).
    record: the flight-log row (None: nothing commanded or no estimate). status: the
    flight for the status line. done: the mission has finished.
    """

    command: AttitudeThrustCommand | None
    requests: tuple[FcuRequest, ...]
    gripper_pwm_us: int | None
    record: ControllerRecord | None
    status: FlightStatus
    done: bool


class FlightCore:
    """Observer, mission, controller and statistics, stepped once per control tick.

    control: the loop's rate, controller kind, idle thrust and the controllers' and
    observer's settings; mission: the mission; hover_thrust_norm: the hover thrust,
    normalised (``retune`` takes the FCU's once read). timer: a monotonic counter in ns
    that times the observer's and the mission's step for the log (its readings reach
    nothing but the ``*_time_s`` columns).
    """

    def __init__(
        self,
        control: ControlConfig,
        mission: MissionConfig,
        hover_thrust_norm: float,
        timer: Callable[[], int] = time.perf_counter_ns,
    ) -> None:
        self._control = control
        self._timer = timer
        self._mission_config = mission
        self.period_s = control.dt_s
        self.stats = FlightStats()
        self.grasped = False
        """A grasp passed its checks (added mass), not pressure alone."""
        self._last_tick_s = -math.inf
        self._observer_was_on = False
        # the disturbance in use while the observer is off in the air (from the lift-off's
        # hover thrust, then the observer's last), and where it starts when it comes on
        self._held_d_ned: FloatArray | None = None
        self.hover_estimate_norm = math.nan
        """The hover thrust as measured (normalised): at lift-off, then by the observer
        (NaN: not airborne yet)."""
        self.liftoff_hover_norm = math.nan
        """The newest lift-off's hover thrust (normalised; NaN: none yet), for the summary."""
        self.learnt_hover_norm = math.nan
        """The observer's newest hover thrust, payload included (normalised; NaN: none)."""
        self._stuck = StuckDetector()
        self._at_thrust_limit = False
        self._last_command: AttitudeThrustCommand | None = None
        self._trouble: CommandStatus | None = None
        self._trouble_ticks = 0
        self._tracked_thrust_norm = math.nan  # the last tracked command's, for the ramp
        self._request_sent_s: dict[FcuRequest, float] = {}
        self._unlogged_failsafes: list[str] = []  # raised at steps that wrote no row
        self.fcu_tilt = FcuTiltError()
        """The FCU's tilt estimate against mocap's, added to the setpoints sent."""
        self.start_guard = StartGuard()
        """A vehicle found armed at start (``core.restart``): then the mission is not run."""
        self.retune(hover_thrust_norm)

    @property
    def final_state(self) -> str:
        """The mission's state's name, or FOUND_ARMED for a vehicle found armed at start."""
        return FOUND_ARMED if self.start_guard.found else self.mission.state.name

    def retune(self, hover_thrust_norm: float) -> None:
        """Build the observer, controller and mission afresh for this hover thrust
        (normalised). Called once bring-up has read the FCU's, while the mission still
        waits in its preflight checks."""
        self.hover_thrust_norm = hover_thrust_norm
        core = self._control.core.with_hover_thrust(hover_thrust_norm)
        kind = self._control.controller
        self.observer = DisturbanceObserver(core.observer)
        self.controller = make_controller(kind, core)
        self._feed_d = feeds_disturbance(kind)
        self.mission = Mission(self._mission_config)

    def _log_command_status(self, status: CommandStatus, detail: str) -> None:
        """A controller's trouble once per episode (it may last hundreds of ticks at
        100 Hz): when it starts or changes, and when it ends with its length in ticks."""
        if status is CommandStatus.OK:
            if self._trouble is not None:
                log.warning("controller: ok again after %d ticks of %s", self._trouble_ticks,
                            self._trouble.value)  # fmt: skip
                self._trouble = None
            return
        if status is not self._trouble:
            log.warning("controller: %s %s (logged once until it ends)", status.value, detail)
            self._trouble, self._trouble_ticks = status, 0
        self._trouble_ticks += 1

    def step(self, now_s: float, snap: TelemetrySnapshot) -> TickOutput:
        """One control tick at ``now_s`` (s, the loop's clock, non-decreasing)."""
        self.stats.deadline_misses += snap.missed_ticks
        guard = self.start_guard.step(snap, self.mission.state)
        if guard is not None:
            return self._found_armed(now_s, snap, guard)
        v_ned = snap.v_ned
        if v_ned is None and snap.p_ned is not None:
            # No velocity from the FCU but a position (fresh mocap): the observer's
            # velocity, which mocap drives; a vehicle seen by mocap is not landed for want
            # of the FCU's estimate.
            v_ned = self.observer.state[3:6]
            snap = dataclasses.replace(snap, v_ned=v_ned)
        state = None
        if snap.p_ned is not None and v_ned is not None and snap.q_ned_frd is not None:
            state = VehicleState(p_ned=snap.p_ned, v_ned=v_ned, q_ned_frd=snap.q_ned_frd)
        t0_ns = self._timer()
        est = self._observe(now_s, state, snap)
        t1_ns = self._timer()
        out = self.mission.step(now_s, self._mission_inputs(snap, est))
        t2_ns = self._timer()
        if out.state in _ON_THE_FLOOR or out.command_mode is CommandMode.LIFTOFF:
            # nothing measured yet on this flight (the mission's state, not the FCU's
            # armed flag: a replayed flight has no such flag)
            self._held_d_ned = None
            self.hover_estimate_norm = math.nan
        if out.lifted_off:
            self._lifted_off()
        # The observer learns only while on. Whenever it comes on (clear of the ground,
        # in whichever state), it starts afresh from the disturbance in use: ground
        # contact is no disturbance to carry into the air.
        switched_on = out.observer_on and not self._observer_was_on
        self._observer_was_on = out.observer_on
        if switched_on and state is not None:
            d0_ned = self._held_d_ned if self._held_d_ned is not None else np.zeros(3)
            d0_frd = quat_to_rotmat(state.q_ned_frd).T @ d0_ned
            self.observer.reset(state.p_ned, state.v_ned, d0_frd)
            est = None
        apply_d = self._feed_d and out.observer_on and est is not None
        d_ned = np.zeros(3)
        if apply_d and est is not None:
            d_ned = est.d_ned
            self._held_d_ned = d_ned
            self.hover_estimate_norm = hover_thrust_of(float(d_ned[2]), self.hover_thrust_norm)
            self.learnt_hover_norm = self.hover_estimate_norm
        elif self._feed_d and self._held_d_ned is not None:
            # Off in the air (near the ground, in ground contact): what the observer knew
            # above (a payload, the hover-thrust error) still holds; the floor's reaction
            # is not learnt.
            d_ned = self._held_d_ned
        cmd, ref_sample = self._command(out, state, d_ned, snap.idle_thrust_norm)
        if self._stuck_now(now_s, out, state, ref_sample, cmd):
            # start the observer and the controller afresh, and command again from there
            if state is not None:
                self.observer.reset(state.p_ned, state.v_ned)
            self.controller.reset()
            self._held_d_ned = None
            d_ned = np.zeros(3)
            cmd, ref_sample = self._command(out, state, d_ned, snap.idle_thrust_norm)
        self._last_command = cmd if cmd is not None else self._last_command
        sent, tilt_frd = cmd, (0.0, 0.0)
        if snap.q_source is AttitudeSource.MOCAP:
            # Flying on mocap's attitude: the FCU holds its own estimate at the setpoint,
            # so the setpoint carries that estimate's error (core/fcu_tilt.py).
            self.fcu_tilt.update(self.period_s, snap.q_ned_frd, snap.q_fcu_ned_frd)
            if cmd is not None:
                sent = self.fcu_tilt.correct(cmd)
                tilt_frd = (float(self.fcu_tilt.error_frd[0]), float(self.fcu_tilt.error_frd[1]))
        if out.failsafe is not None:
            log.warning("failsafe: %s", out.failsafe.value)
            self.stats.add_failsafe(out.failsafe.name)
            self._unlogged_failsafes.append(out.failsafe.name)
        if self.mission.grasp_confirmed:
            self.grasped = True
        tracked = out.command_mode is CommandMode.TRACK
        self.stats.add_step(
            p_ned=state.p_ned if state is not None else np.full(3, math.nan),
            ref_p_ned=ref_sample.p_ned if ref_sample is not None else None,
            tracking=out.state in _TRACKING_STATES and state is not None,
            solve_time_s=cmd.solve_time_s if tracked and cmd is not None else None,
            jitter_s=snap.late_s,
            state=out.state.name,
        )
        record = None
        if state is not None and cmd is not None:
            if ref_sample is None:
                ref_sample = ReferenceSample(now_s, state.p_ned, np.zeros(3), np.zeros(3))
            record = ControllerRecord(
                t_s=now_s, state=state, reference=ref_sample,
                d_ned=d_ned, command=cmd, observer_on=bool(apply_d),
                mission_state=out.state.name,
                failsafe=";".join(self._unlogged_failsafes),
                att_source=snap.q_source.value, fcu_tilt_frd=tilt_frd,
                gripper_pwm_us=float(out.gripper_pwm_us),
                gripper_p_kpa=snap.gripper_pressure_kpa,
                observer_time_s=(t1_ns - t0_ns) * 1e-9, mission_time_s=(t2_ns - t1_ns) * 1e-9,
            )  # fmt: skip
            # The column says when a failsafe was raised, once; the active one is in
            # mission_state's consequences and in the status line.
            self._unlogged_failsafes = []
        if cmd is not None:
            self._log_command_status(cmd.status, cmd.detail)
        error_m = (
            float(np.linalg.norm(state.p_ned - ref_sample.p_ned))
            if state is not None and ref_sample is not None
            else math.nan
        )
        last = self._last_command
        status = FlightStatus(
            out.status_text, out.state.name, error_m, d_ned,
            last.solve_time_s if last is not None else math.nan,
        )  # fmt: skip
        return TickOutput(
            sent, self._requests(now_s, out), out.gripper_pwm_us, record, status, out.done
        )

    def _stuck_now(self, now_s: float, out: MissionOutput, state: VehicleState | None,
                   ref: ReferenceSample | None, cmd: AttitudeThrustCommand | None) -> bool:
        """Is the tracking controller found stuck at this tick (``core/stuck.py``)?"""
        if out.command_mode is not CommandMode.TRACK or state is None or ref is None \
                or cmd is None:
            self._stuck.clear()
            self._at_thrust_limit = False
            return False
        below_m = float(state.p_ned[2] - ref.p_ned[2])  # NED: the reference higher
        self._at_thrust_limit = at_thrust_limit(cmd.thrust_norm, below_m)
        stuck = self._stuck.step(now_s, below_m, -float(state.v_ned[2]), cmd.thrust_acc_m_s2)
        if stuck:
            log.warning("controller stuck at %.2f m below its reference with %.1f m/s^2 of "
                        "thrust: observer and controller started afresh (episode %d)",
                        below_m, cmd.thrust_acc_m_s2, self._stuck.episodes)
        return stuck

    def _lifted_off(self) -> None:
        """The take-off's lift-off: the ramp's thrust now, less its rise since it passed
        the weight, is the hover thrust; the controllers carry it as a vertical
        disturbance until the observer, clear of the ground, takes over from it."""
        tk = self._mission_config.takeoff
        thrust = self._last_command.thrust_norm if self._last_command else math.nan
        if not math.isfinite(thrust):
            return
        rate = tk.liftoff_rate_s * self.hover_thrust_norm
        self.hover_estimate_norm = liftoff_hover_thrust(thrust, rate, tk.liftoff_height_m)
        self.liftoff_hover_norm = self.hover_estimate_norm
        self._held_d_ned = hover_disturbance_ned(self.hover_estimate_norm,
                                                 self.hover_thrust_norm)  # fmt: skip
        log.info("lift-off at thrust %.3f: hover thrust %.3f (configured %.3f)", thrust,
                 self.hover_estimate_norm, self.hover_thrust_norm)  # fmt: skip

    def _found_armed(self, now_s: float, snap: TelemetrySnapshot, guard: GuardStep) -> TickOutput:
        """A tick of a vehicle found armed at start: no setpoint, no arming, the gripper
        left as it is (it may hold a payload); the FCU's land only if it asks for one."""
        p_ned = snap.p_ned if snap.p_ned is not None else np.full(3, math.nan)
        self.stats.add_step(p_ned=p_ned, ref_p_ned=None, tracking=False, solve_time_s=None,
                            jitter_s=snap.late_s, state=FOUND_ARMED)  # fmt: skip
        requests: tuple[FcuRequest, ...] = ()
        sent_s = self._request_sent_s.get(FcuRequest.LAND, -math.inf)
        if guard.land and now_s - sent_s >= REQUEST_RETRY_S:
            self._request_sent_s[FcuRequest.LAND] = now_s
            requests = (FcuRequest.LAND,)
        status = FlightStatus(guard.text, FOUND_ARMED, math.nan, np.zeros(3), math.nan)
        return TickOutput(None, requests, None, None, status, guard.done)

    def _observe(
        self, now_s: float, state: VehicleState | None, snap: TelemetrySnapshot
    ) -> ObserverEstimate | None:
        """The observer stepped over the time since the previous tick (None: no attitude)."""
        est = None
        if state is not None:
            thrust_norm = self._last_command.thrust_norm if self._last_command else 0.0
            # The time since the last step, not the nominal period: ticks jitter.
            dt = min(max(now_s - self._last_tick_s, 0.5 * self.period_s), 5 * self.period_s)
            est = self.observer.step(dt, state.q_ned_frd, thrust_norm, snap.measurement)
        self._last_tick_s = now_s
        return est

    def _mission_inputs(
        self, snap: TelemetrySnapshot, est: ObserverEstimate | None
    ) -> MissionInputs:
        q = snap.q_ned_frd
        last = self._last_command
        return MissionInputs(
            p_ned=snap.p_ned if snap.p_ned is not None else np.full(3, math.nan),
            v_ned=snap.v_ned if snap.v_ned is not None else np.full(3, math.nan),
            fcu_connected=snap.fcu_connected,
            armed=snap.armed,
            in_offboard=snap.in_offboard,
            mocap_age_s=snap.mocap_age_s,
            estimator_ok=snap.estimator_ok,
            gripper_ok=snap.gripper_ok,
            gripper_pressure_kpa=snap.gripper_pressure_kpa,
            gripper_applied_us=snap.gripper_applied_us,
            gripper_failed_us=snap.gripper_failed_us,
            solver_ok=last is None or last.ok,
            at_thrust_limit=self._at_thrust_limit,
            d_ned=est.d_ned if est is not None else None,
            landed=snap.landed,
            shutdown_requested=snap.shutdown_requested,
            yaw_rad=quat_to_euler(q)[2] if q is not None else math.nan,
            fcu_prearm_ok=snap.fcu_prearm_ok,
            spooling=snap.spooling,
            fcu_land_mode_on_ground=snap.fcu_land_mode_on_ground,
        )

    def _command(
        self,
        out: MissionOutput,
        state: VehicleState | None,
        d_ned: FloatArray,
        fcu_idle_thrust_norm: float | None,
    ) -> tuple[AttitudeThrustCommand | None, ReferenceSample | None]:
        """The command of the mission's mode, and the reference sample it tracks."""
        mode = out.command_mode
        if mode is CommandMode.NONE:
            return None, None
        yaw = quat_to_euler(state.q_ned_frd)[2] if state is not None else 0.0
        if mode is CommandMode.LIFTOFF:
            tk = self._mission_config.takeoff
            ramp_s = out.liftoff_s if math.isfinite(out.liftoff_s) else 0.0
            fraction = min(tk.liftoff_start + tk.liftoff_rate_s * ramp_s, tk.liftoff_max)
            thrust = min(max(fraction * self.hover_thrust_norm, 0.0), 1.0)
            acc = thrust / self.hover_thrust_norm * GRAVITY_M_S2
            return AttitudeThrustCommand(0.0, 0.0, yaw, thrust, acc), None
        if mode is CommandMode.IDLE:
            idle_norm = self._control.idle_thrust_norm
            if fcu_idle_thrust_norm is not None:
                idle_norm = fcu_idle_thrust_norm
            start = self._tracked_thrust_norm
            if out.idle_fraction < 1.0 and math.isfinite(start):
                # the ramp after ground contact: from the thrust that held the vehicle
                idle_norm = start + (idle_norm - start) * max(out.idle_fraction, 0.0)
            acc = idle_norm / self.hover_thrust_norm * GRAVITY_M_S2
            return AttitudeThrustCommand(0.0, 0.0, yaw, idle_norm, acc), None
        if out.reference is None or state is None:
            # Tracking but blind (no estimate): level at hover thrust, never idle in the
            # air; the mission lands (or hands the landing to the FCU) from here.
            level = AttitudeThrustCommand(
                0.0, 0.0, yaw, self.hover_thrust_norm, GRAVITY_M_S2,
                CommandStatus.BAD_INPUT, detail="no vehicle estimate",
            )  # fmt: skip
            return level, None
        cmd = self.controller.command(state, out.reference, out.t_s, d_ned)
        fault_s = self._control.solver_fault_from_s
        if fault_s is not None and 0.0 <= out.t_s - fault_s < self._control.solver_fault_for_s:
            # the fault-injection hook (config control.solver_fault_from_s): what a failed
            # solve gives (control.nmpc), the safe level command at hover thrust
            cmd = AttitudeThrustCommand(
                0.0, 0.0, yaw, self.hover_thrust_norm, GRAVITY_M_S2,
                CommandStatus.SOLVER_FAILED, detail="injected (control.solver_fault_from_s)",
            )  # fmt: skip
        self._tracked_thrust_norm = cmd.thrust_norm
        return cmd, out.reference.sample(out.t_s)

    def _requests(self, now_s: float, out: MissionOutput) -> tuple[FcuRequest, ...]:
        """The requests the mission wants that were not sent in the last second."""
        wanted = []
        if out.request_offboard:
            wanted.append(FcuRequest.OFFBOARD)
        if out.request_arm:
            wanted.append(FcuRequest.ARM)
        if out.request_disarm:
            wanted.append(FcuRequest.FORCE_DISARM if out.force_disarm else FcuRequest.DISARM)
        if out.request_land_fcu:
            wanted.append(FcuRequest.LAND)
        due = []
        for request in wanted:
            key = _PACED_AS.get(request, request)
            if now_s - self._request_sent_s.get(key, -math.inf) < REQUEST_RETRY_S:
                continue
            self._request_sent_s[key] = now_s
            due.append(request)
        return tuple(due)
