"""The grasp mission as a pure transition function (no clock, no I/O).

``Mission(config).step(t_s, inputs) -> MissionOutput``: the daemon passes its time and
what it knows (estimate, link and health facts, gripper acknowledgements), and gets the
reference to fly, what to command, the gripper pulse width, requests to the FCU and the
failsafe raised, if any. The types are in ``sav_offboard.mission.types``.

Plan (kind ``grasp``, paper section IV-A3): PREFLIGHT -> ARMING -> TAKEOFF ->
GOTO_OBJECT (then, with the added-mass check, hover above the object for the observer's
baseline) -> DESCEND -> GRASP (inflate, hold >= 5 s, confirm by pressure) -> LIFT
(confirm by the added mass: the rise of the observer's d_ned z since the baseline) ->
TRANSPORT -> RELEASE -> RETURN -> LAND -> TOUCHDOWN -> DISARM -> DONE. The pressure shows that the
fingers closed, not that they hold something; only the added mass does. A grasp not
confirmed is abandoned (gripper open, RETURN); ``grasp_confirmed`` tells whether one was.
Kind ``hover``: TAKEOFF -> HOVER -> LAND; kind ``trajectory``: TAKEOFF -> GOTO_START ->
TRAJECTORY -> RETURN -> LAND. The observer's output is not applied on the ground, nor
below ``takeoff.observer_height_m`` in any state (ground contact, ground effect).

Take-off (from the floor): a level attitude at a thrust that ramps up
(``CommandMode.LIFTOFF``, ``takeoff.liftoff_*``) until the mocap height is
``liftoff_height_m`` above the take-off point (``MissionOutput.lifted_off``: the core takes
the thrust then as the hover thrust), then a minimum-jerk climb from there; no lift-off
by ``liftoff_timeout_s``: LIFTOFF_NOT_SEEN, DISARM.

Landing (every kind): LAND descends (slower over its last ``land.final_height_m``) to a
reference below the ground; ground contact is the mocap height at the take-off height
and its vertical speed nil, through a hysteresis (``mission.touchdown``). TOUCHDOWN then
ramps the thrust down to idle so that the FCU's own land detector fires (PX4 needs the
thrust under MPC_MANTHR_MIN + 0.01 in offboard attitude, ArduCopter zero), and confirms
touchdown by mocap and the FCU's landed state before DISARM asks for a disarm, which the
FCU then accepts. An FCU whose land detector cannot be relied on in the offboard mode
(``fcu_land_mode_on_ground``: ArduCopter in GUIDED_NOGPS with thrust) is handed to its
own land mode once on the ground at idle; it lands there, and disarms.

Failsafes, checked every step before the state's own logic, first match wins:
FCU link lost -> ABORTED (stop commanding; the FCU's own failsafe acts). Disarmed in the
air -> ABORTED. Left offboard -> ABORTED (never fight the pilot). Shutdown -> LAND. Solver
failed -> LAND on the controller's safe command; still failing after
``solver_fail_max_s`` -> FCU_LAND. FCU estimator lost -> LAND. Mocap older than
``mocap_stale_s`` -> HOLD on the FCU's estimate, resume the interrupted state when it is
back for ``mocap_recover_s``, land after ``mocap_hold_s``. Gripper lost before the grasp
is made -> the grasp is abandoned (gripper open, RETURN). LAND itself carries on through
mocap, estimator and gripper losses.

Each reason is raised once per mission (MOCAP_LOST: once per loss), in
``MissionOutput.failsafe`` on the step it acts.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable

import numpy as np

from sav_offboard.config.mission import MissionConfig, MissionKind
from sav_offboard.control.reference import (
    Circle,
    Hold,
    Line,
    MinJerk,
    Reference,
    Sequence,
    circle_from_config,
)
from sav_offboard.frames import FloatArray
from sav_offboard.mission.touchdown import IMPACT_BAND_M, GroundLimits, GroundWatch
from sav_offboard.mission.types import (
    CommandMode,
    FailsafeReason,
    MissionInputs,
    MissionOutput,
    MissionState,
)

S = MissionState

_AIRBORNE = frozenset({
    S.TAKEOFF, S.GOTO_OBJECT, S.DESCEND, S.GRASP, S.LIFT, S.TRANSPORT, S.RELEASE, S.HOVER,
    S.GOTO_START, S.TRAJECTORY, S.RETURN, S.HOLD, S.LAND,
})  # fmt: skip
_OBSERVER_ON = frozenset({
    S.GOTO_OBJECT, S.DESCEND, S.GRASP, S.LIFT, S.TRANSPORT, S.RELEASE, S.HOVER,
    S.GOTO_START, S.TRAJECTORY, S.RETURN,
})  # fmt: skip
_BEFORE_GRASP = frozenset({S.GOTO_OBJECT, S.DESCEND, S.GRASP})
_CARRYING = frozenset({S.LIFT, S.TRANSPORT, S.RELEASE})
_TERMINAL = frozenset({S.DONE, S.ABORTED})
_PER_EPISODE = frozenset({FailsafeReason.MOCAP_LOST})

_MIN_MOVE_M = 1e-3
"""Moves shorter than this are a hold (a MinJerk needs two distinct points)."""
_MIN_JERK_PEAK = 15.0 / 8.0
"""A minimum-jerk leg's top speed over its average speed."""
_ABOVE_GROUND_RAMP = 0.2
"""The thrust ramp's pace while still above the ground's height (ground effect)."""
_BRAKE = 0.15
"""Idle fraction given back per ``land.final_speed_m_s`` of descent in the ramp."""


class Mission:
    """The mission state machine. Call ``step`` at every control tick."""

    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        cfg = config
        self._yaw_rad = cfg.reference.yaw_rad
        self._circle: Circle | None = (
            circle_from_config(cfg.reference) if cfg.kind is MissionKind.TRAJECTORY else None
        )
        self._state = S.PREFLIGHT
        self._t_s = math.nan
        self._entered_t_s = math.nan
        self._started_t_s = math.nan
        self._in: MissionInputs | None = None
        self._ref: Reference | None = None
        self._target: FloatArray | None = None
        self._move_end_t_s = math.nan
        self._home_p_ned: FloatArray | None = None
        self._last_good_p_ned: FloatArray | None = None
        self._gripper_us = (
            cfg.gripper_pwm.open_us if cfg.kind is MissionKind.GRASP else cfg.gripper_pwm.rest_us
        )
        self._since_t_s: float | None = None  # the current state's "condition holds" timer
        self._ack_t_s: float | None = None
        self._arrived_t_s: float | None = None
        # the observer's d_ned z (t_s, m/s^2): above the object, then at the lift altitude
        self._baseline_d_z: deque[tuple[float, float]] = deque()
        self._lifted_d_z: deque[tuple[float, float]] = deque()
        self._confirmed = False
        self._offboard_seen = False
        self._solver_bad_since_t_s: float | None = None
        self._thrust_limit_since_t_s: float | None = None
        self._resume: MissionState | None = None
        self._abandoned = False
        self._reported: set[FailsafeReason] = set()
        self._events: list[FailsafeReason] = []
        self._active: FailsafeReason | None = None
        self._waiting: tuple[str, ...] = ()
        self._requests: dict[str, bool] = {}
        self._ground: GroundWatch | None = None
        self._handed_over = False  # to the FCU's land mode, on the ground (not a failsafe)
        self._idle_fraction = self._ramp_fraction = 1.0
        self._lifting = False  # in TAKEOFF: the thrust ramp, before the lift-off is seen
        self._lifted_off = False  # the lift-off was seen at this step
        self._ramp_t_s = math.nan
        self.touchdown_speed_m_s = math.nan
        """The fastest mocap descent just above the ground (``touchdown.IMPACT_BAND_M``)
        in the landing, m/s (NaN: not seen)."""
        self._handlers: dict[MissionState, Callable[[MissionInputs], None]] = {
            S.PREFLIGHT: self._preflight, S.ARMING: self._arming, S.TAKEOFF: self._takeoff,
            S.GOTO_OBJECT: self._goto_object, S.DESCEND: self._descend, S.GRASP: self._grasp,
            S.LIFT: self._lift, S.TRANSPORT: self._transport, S.RELEASE: self._release,
            S.HOVER: self._hover, S.GOTO_START: self._goto_start,
            S.TRAJECTORY: self._trajectory, S.RETURN: self._return, S.HOLD: self._hold,
            S.LAND: self._land, S.TOUCHDOWN: self._touchdown, S.FCU_LAND: self._fcu_land,
            S.DISARM: self._disarm,
            S.DONE: self._nothing, S.ABORTED: self._nothing,
        }  # fmt: skip

    @property
    def state(self) -> MissionState:
        """The current state."""
        return self._state

    @property
    def grasp_confirmed(self) -> bool:
        """Whether a grasp passed every configured check (pressure, added mass): set on
        entering TRANSPORT and kept for the rest of the mission."""
        return self._confirmed

    def step(self, t_s: float, inputs: MissionInputs) -> MissionOutput:
        """Advance the mission to time ``t_s`` (s, non-decreasing) with ``inputs``."""
        self._t_s = float(t_s)
        if math.isnan(self._started_t_s):
            self._started_t_s = self._t_s
            self._entered_t_s = self._t_s
        inputs = self._sanitize(inputs)
        self._in = inputs
        self._events = []
        self._lifted_off = False
        self._requests = {}
        self._waiting = ()
        self._failsafes(inputs)
        self._handlers[self._state](inputs)
        return self._output(inputs)

    def _sanitize(self, inp: MissionInputs) -> MissionInputs:
        """A non-finite estimate is an unhealthy estimator; plan from the last good one."""
        p = np.asarray(inp.p_ned, dtype=np.float64)
        v = np.asarray(inp.v_ned, dtype=np.float64)
        if p.shape == (3,) and v.shape == (3,) and np.all(np.isfinite(p)) and np.all(
            np.isfinite(v)
        ):
            self._last_good_p_ned = p.copy()
            return inp
        p_good = self._last_good_p_ned
        if p_good is None:
            p_good = np.zeros(3) if self._ref is None else self._ref.sample(self._t_s).p_ned
        return dataclasses.replace(inp, p_ned=p_good.copy(), v_ned=np.zeros(3),
                                   estimator_ok=False)

    # --- transitions and references --------------------------------------------------

    def _raise(self, reason: FailsafeReason) -> None:
        if reason in self._reported and reason not in _PER_EPISODE:
            return
        self._reported.add(reason)
        self._events.append(reason)
        self._active = reason

    def _enter(self, state: MissionState) -> None:
        assert self._in is not None
        inp = self._in
        cfg = self.config
        previous = self._state
        self._state = state
        self._lifting = False
        self._entered_t_s = self._t_s
        self._since_t_s = None
        self._ack_t_s = None
        self._arrived_t_s = None
        p_est = np.asarray(inp.p_ned, dtype=np.float64)
        home = self._home_p_ned if self._home_p_ned is not None else p_est
        g = cfg.grasp
        obj_n, obj_e = g.object_ne_m
        if state is S.ARMING:
            self._home_p_ned = p_est.copy()
            self._hold_at(p_est)
        elif state is S.TAKEOFF:
            start = self._from()
            if previous is S.HOLD and home[2] - start[2] >= cfg.takeoff.liftoff_height_m:
                # resumed after a hold in the air: on from the hold, not from the floor
                self._climb(start)
            else:
                # on the floor: ramp the thrust until mocap sees the lift-off (no climb
                # that relies on a hover thrust nobody has measured yet)
                self._lifting = True
                self._hold_at(home)
                self._ground = GroundWatch(float(home[2]), GroundLimits(
                    cfg.land.touchdown_height_m, cfg.land.touchdown_speed_m_s))
        elif state is S.GOTO_OBJECT:
            self._baseline_d_z.clear()
            self._move([np.array([obj_n, obj_e, -g.approach_altitude_m])], self._transit)
        elif state is S.DESCEND:
            self._move([np.array([obj_n, obj_e, -g.grasp_altitude_m])], g.descend_speed_m_s)
        elif state is S.GRASP:
            self._gripper_us = cfg.gripper_pwm.closed_us
            self._move([np.array([obj_n, obj_e, -g.grasp_altitude_m])], g.descend_speed_m_s)
        elif state is S.LIFT:
            self._lifted_d_z.clear()
            self._move([np.array([obj_n, obj_e, -g.lift_altitude_m])], self._transit)
        elif state is S.TRANSPORT:
            self._confirmed = True
            n, e = g.dropoff_ne_m
            self._move([np.array([n, e, -g.release_altitude_m])], self._transit)
        elif state is S.RELEASE:
            self._gripper_us = cfg.gripper_pwm.open_us
            n, e = g.dropoff_ne_m
            self._move([np.array([n, e, -g.release_altitude_m])], self._transit)
        elif state is S.HOVER:
            self._move([np.array([home[0], home[1], -cfg.takeoff.altitude_m])], self._transit)
        elif state is S.GOTO_START:
            assert self._circle is not None
            self._move([self._circle.start_p_ned], self._transit)
        elif state is S.TRAJECTORY:
            assert self._circle is not None
            self._ref = self._circle.starting_at(self._t_s)
            self._target = self._circle.end_p_ned
            self._move_end_t_s = self._ref.duration_s
        elif state is S.RETURN:
            n, e = cfg.return_to.ne_m if cfg.return_to.ne_m is not None else (home[0], home[1])
            z = -cfg.return_to.altitude_m
            start = self._from()
            legs = []
            if start[2] > z + cfg.tolerance.position_m:
                legs.append(np.array([start[0], start[1], z]))  # climb clear first
            legs.append(np.array([n, e, z]))
            self._move(legs, self._transit)
        elif state is S.HOLD:
            self._hold_at(p_est)
        elif state is S.LAND:
            self._descend_to_ground(home)
        elif state is S.TOUCHDOWN:
            self._target = p_est.copy()
            self._idle_fraction = self._ramp_fraction = 0.0  # from the controller's thrust
            self._ramp_t_s = math.nan
        elif state is S.FCU_LAND:
            self._hold_at(self._from())
        elif state is S.DISARM:
            self._gripper_us = cfg.gripper_pwm.rest_us
            self._hold_at(p_est)
        elif state is S.DONE:
            self._gripper_us = cfg.gripper_pwm.rest_us
            self._ref = None
        elif state is S.ABORTED:
            self._ref = None  # the gripper keeps its state: never drop a carried object

    def _climb(self, start: FloatArray) -> None:
        """TAKEOFF's climb from ``start`` (3,) m NED: up to the take-off altitude above
        the take-off point, a minimum-jerk leg whose top speed is ``takeoff.speed_m_s``
        (a reference that starts at rest: the vehicle just off the floor is not made to
        catch up with one already moving), then hold there."""
        assert self._home_p_ned is not None
        home, tk = self._home_p_ned, self.config.takeoff
        target = np.array([home[0], home[1], -tk.altitude_m])
        p0 = np.array([home[0], home[1], start[2]])
        assert self._in is not None
        yaw0 = self._in.yaw_rad if math.isfinite(self._in.yaw_rad) else self._yaw_rad
        self._move([target], tk.speed_m_s / _MIN_JERK_PEAK, start=p0, yaw0_rad=yaw0)

    def _descend_to_ground(self, home: FloatArray) -> None:
        """LAND's reference: down at ``speed_m_s``, the last ``final_height_m`` at
        ``final_speed_m_s``, to ``sink_m`` below the take-off height, then hold there."""
        land = self.config.land
        start = self._from()
        bottom = np.array([start[0], start[1], home[2] + land.sink_m])
        slow = np.array([start[0], start[1], min(home[2] - land.final_height_m, bottom[2])])
        pieces: list[Reference] = []
        duration = 0.0
        p = start
        for end, speed in ((slow, land.speed_m_s), (bottom, land.final_speed_m_s)):
            if end[2] - p[2] > _MIN_MOVE_M:
                line = Line(p, end, speed, self._yaw_rad)
                pieces.append(line)
                duration += line.duration_s
                p = end
        pieces.append(Hold(p, self._yaw_rad))
        self._ref = Sequence(pieces).starting_at(self._t_s)
        self._move_end_t_s = self._t_s + duration
        self._target = bottom
        self._ground = GroundWatch(float(home[2]), GroundLimits(
            land.touchdown_height_m, land.touchdown_speed_m_s))

    @property
    def _transit(self) -> float:
        return self.config.reference.transit_speed_m_s

    def _from(self) -> FloatArray:
        """Where the current reference is now (continuity), else the estimate."""
        assert self._in is not None
        if self._ref is not None:
            return self._ref.sample(self._t_s).p_ned
        return np.asarray(self._in.p_ned, dtype=np.float64).copy()

    def _hold_at(self, p_ned: FloatArray) -> None:
        self._ref = Hold(p_ned, self._yaw_rad)
        self._target = np.asarray(p_ned, dtype=np.float64).copy()
        self._move_end_t_s = self._t_s

    def _move(
        self,
        waypoints: list[FloatArray],
        speed_m_s: float,
        start: FloatArray | None = None,
        yaw0_rad: float | None = None,
    ) -> None:
        """Minimum-jerk legs through ``waypoints`` (each (3,), m, NED), then hold the last."""
        p = self._from() if start is None else np.asarray(start, dtype=np.float64)
        yaw = self._yaw_rad if yaw0_rad is None else yaw0_rad
        pieces: list[Reference] = []
        duration = 0.0
        for w in waypoints:
            if float(np.linalg.norm(w - p)) > _MIN_MOVE_M:
                leg = MinJerk.at_speed(p, w, speed_m_s, yaw, self._yaw_rad)
                pieces.append(leg)
                duration += leg.duration_s
                p = w
            yaw = self._yaw_rad
        pieces.append(Hold(p, self._yaw_rad))
        self._ref = Sequence(pieces).starting_at(self._t_s)
        self._target = p.copy()
        self._move_end_t_s = self._t_s + duration

    def _arrived(self, inp: MissionInputs) -> bool:
        assert self._target is not None
        tol = self.config.tolerance
        return (
            self._t_s >= self._move_end_t_s
            and float(np.linalg.norm(np.asarray(inp.p_ned) - self._target)) <= tol.position_m
            and float(np.linalg.norm(inp.v_ned)) <= tol.speed_m_s
        )

    def _land_if_late(self) -> None:
        """A move that has not arrived by its settle timeout: land where it is."""
        if self._t_s > self._move_end_t_s + self.config.tolerance.settle_timeout_s:
            self._raise(FailsafeReason.TARGET_NOT_REACHED)
            self._enter(S.LAND)

    def _moving_to(self, inp: MissionInputs, next_state: MissionState) -> None:
        """Common logic of a move: on arrival go on; too late: land where it is."""
        if self._arrived(inp):
            self._enter(next_state)
        else:
            self._land_if_late()

    def _arrival_kept(self, inp: MissionInputs) -> bool:
        """True from the first arrival of the move on (its time in ``_arrived_t_s``);
        too late: land where it is."""
        if self._arrived_t_s is None:
            if not self._arrived(inp):
                self._land_if_late()
                return False
            self._arrived_t_s = self._t_s
        return True

    def _abandon_grasp(self, reason: FailsafeReason) -> None:
        self._raise(reason)
        self._abandoned = True
        self._gripper_us = self.config.gripper_pwm.open_us
        self._enter(S.RETURN)

    # --- failsafes -------------------------------------------------------------------

    def _mocap_fresh(self, inp: MissionInputs) -> bool:
        return inp.mocap_age_s <= self.config.failsafe.mocap_stale_s

    def _failsafes(self, inp: MissionInputs) -> None:
        s = self._state
        if s in _TERMINAL:
            return
        if s is S.PREFLIGHT:
            if inp.shutdown_requested:
                self._raise(FailsafeReason.SHUTDOWN)
                self._enter(S.DONE)
            return
        if not inp.fcu_connected:
            self._raise(FailsafeReason.FCU_LINK_LOST)
            self._enter(S.ABORTED)
            return
        if s is S.ARMING:
            if inp.shutdown_requested:
                self._raise(FailsafeReason.SHUTDOWN)
                self._enter(S.DISARM)
            return
        if not inp.armed:
            if s in (S.LAND, S.TOUCHDOWN, S.DISARM, S.FCU_LAND):
                self._enter(S.DONE)  # on the ground (or the FCU landed): finished
            else:
                self._raise(FailsafeReason.DISARMED_IN_FLIGHT)
                self._enter(S.ABORTED)
            return
        if s is S.FCU_LAND:
            return
        if not inp.in_offboard and not self._handed_over:
            self._raise(FailsafeReason.LEFT_OFFBOARD)
            self._enter(S.ABORTED)
            return
        if s in (S.TOUCHDOWN, S.DISARM):
            return  # on the ground: nothing but the FCU link and the pilot counts
        fs = self.config.failsafe
        if inp.shutdown_requested and FailsafeReason.SHUTDOWN not in self._reported:
            self._raise(FailsafeReason.SHUTDOWN)
            if s is not S.LAND:
                self._enter(S.LAND)
                return
        if not inp.solver_ok:
            if self._solver_bad_since_t_s is None:
                self._solver_bad_since_t_s = self._t_s
            if self._t_s - self._solver_bad_since_t_s >= fs.solver_fail_max_s:
                self._raise(FailsafeReason.SOLVER_FAILED_PERSISTENT)
                self._enter(S.FCU_LAND)
                return
            if FailsafeReason.SOLVER_FAILED not in self._reported:
                self._raise(FailsafeReason.SOLVER_FAILED)
                if s is not S.LAND:
                    self._enter(S.LAND)
                    return
        else:
            self._solver_bad_since_t_s = None
        if s is S.LAND:
            return
        if inp.at_thrust_limit:
            if self._thrust_limit_since_t_s is None:
                self._thrust_limit_since_t_s = self._t_s
            if self._t_s - self._thrust_limit_since_t_s >= fs.thrust_limit_s:
                self._raise(FailsafeReason.THRUST_LIMIT)
                self._enter(S.LAND)
                return
        else:
            self._thrust_limit_since_t_s = None
        if not inp.estimator_ok:
            self._raise(FailsafeReason.ESTIMATOR_LOST)
            self._enter(S.LAND)
            return
        if s is not S.HOLD and not self._mocap_fresh(inp):
            self._raise(FailsafeReason.MOCAP_LOST)
            self._resume = s
            self._enter(S.HOLD)
            return
        if self.config.kind is MissionKind.GRASP and not inp.gripper_ok:
            if s in _BEFORE_GRASP and not self._abandoned:
                self._abandon_grasp(FailsafeReason.GRIPPER_LOST)
            elif s in _CARRYING:
                self._raise(FailsafeReason.GRIPPER_LOST)  # carry on: it keeps its state

    # --- state handlers ----------------------------------------------------------------

    def _checks(self, inp: MissionInputs) -> list[str]:
        waiting = []
        if not inp.fcu_connected:
            waiting.append("FCU link")
        if not self._mocap_fresh(inp):
            waiting.append("mocap")
        if not inp.estimator_ok:
            waiting.append("FCU estimator")
        if self.config.kind is MissionKind.GRASP:
            if not inp.gripper_ok:
                waiting.append("gripper link")
            elif inp.gripper_applied_us != self.config.gripper_pwm.open_us:
                waiting.append("gripper open")
        return waiting

    def _preflight(self, inp: MissionInputs) -> None:
        waiting = self._checks(inp)
        if inp.armed:
            waiting.append("disarmed vehicle")
        if not inp.fcu_prearm_ok:
            waiting.append("FCU pre-arm checks")
        self._waiting = tuple(waiting)
        pf = self.config.preflight
        if waiting:
            self._since_t_s = None
            if self._t_s - self._started_t_s >= pf.timeout_s:
                self._raise(FailsafeReason.PREFLIGHT_TIMEOUT)
                self._enter(S.ABORTED)
            return
        if self._since_t_s is None:
            self._since_t_s = self._t_s
        if self._t_s - self._since_t_s >= pf.settle_s:
            self._enter(S.ARMING)

    def _arming(self, inp: MissionInputs) -> None:
        if self._checks(inp):
            self._raise(FailsafeReason.CHECK_LOST_ON_GROUND)
            self._enter(S.DISARM)
            return
        if inp.in_offboard:
            self._offboard_seen = True
        elif self._offboard_seen:
            self._raise(FailsafeReason.LEFT_OFFBOARD)
            self._enter(S.ABORTED)
            return
        if inp.armed and inp.in_offboard and not inp.spooling:
            self._enter(S.TAKEOFF)
            return
        elapsed = self._t_s - self._entered_t_s
        if elapsed >= self.config.arming.timeout_s:
            self._raise(FailsafeReason.ARMING_FAILED)
            self._enter(S.DISARM)
            return
        if elapsed >= self.config.arming.stream_lead_s and not inp.in_offboard:
            self._requests["offboard"] = True
        if inp.in_offboard and not inp.armed:
            self._requests["arm"] = True

    def _takeoff(self, inp: MissionInputs) -> None:
        if self._lifting:
            self._lift_off(inp)
            return
        nxt = {
            MissionKind.GRASP: S.GOTO_OBJECT,
            MissionKind.HOVER: S.HOVER,
            MissionKind.TRAJECTORY: S.GOTO_START,
        }[self.config.kind]
        self._moving_to(inp, nxt)

    def _lift_off(self, inp: MissionInputs) -> None:
        """The take-off's ramp: lift-off is the mocap height ``liftoff_height_m`` above
        the take-off point; then the climb from where the vehicle is."""
        tk = self.config.takeoff
        ground = self._watch_ground(inp)
        if math.isfinite(ground.height_m) and ground.height_m >= tk.liftoff_height_m:
            self._lifting = False
            self._lifted_off = True
            self._climb(np.asarray(inp.p_ned, dtype=np.float64))
        elif self._t_s - self._entered_t_s >= tk.liftoff_timeout_s:
            self._lifting = False
            self._raise(FailsafeReason.LIFTOFF_NOT_SEEN)
            self._enter(S.DISARM)

    def _goto_object(self, inp: MissionInputs) -> None:
        g = self.config.grasp
        if g.confirm_added_mass_m_s2 is None:
            self._moving_to(inp, S.DESCEND)
            return
        if not self._arrival_kept(inp):
            return
        assert self._arrived_t_s is not None
        # Hover above the object: the observer's baseline, clear of the surface's
        # ground effect, at the height the lift comes back to.
        self._sample_d_z(inp, self._baseline_d_z)
        if self._t_s - self._arrived_t_s >= g.confirm_window_s:
            self._enter(S.DESCEND)

    def _sample_d_z(self, inp: MissionInputs, window: deque[tuple[float, float]]) -> None:
        """Keep the observer's finite d_ned z samples of the last ``confirm_window_s``."""
        d_z = math.nan if inp.d_ned is None else float(inp.d_ned[2])
        if math.isfinite(d_z):
            window.append((self._t_s, d_z))
        while window and window[0][0] < self._t_s - self.config.grasp.confirm_window_s:
            window.popleft()

    @staticmethod
    def _mean_d_z(window: deque[tuple[float, float]]) -> float:
        return sum(d for _, d in window) / len(window) if window else math.nan

    def _descend(self, inp: MissionInputs) -> None:
        self._moving_to(inp, S.GRASP)

    def _wait_ack(self, inp: MissionInputs, on_failure: Callable[[], None]) -> bool:
        """Track the gripper's acknowledgement of the wanted pulse width; True once acked."""
        if self._ack_t_s is None and inp.gripper_applied_us == self._gripper_us:
            self._ack_t_s = self._t_s
        if self._ack_t_s is not None:
            return True
        timed_out = self._t_s - self._entered_t_s >= self.config.grasp.ack_timeout_s
        if inp.gripper_failed_us == self._gripper_us or timed_out:
            on_failure()
        return False

    def _grasp(self, inp: MissionInputs) -> None:
        g = self.config.grasp
        if not self._wait_ack(inp, lambda: self._abandon_grasp(FailsafeReason.GRIPPER_FAILED)):
            return
        assert self._ack_t_s is not None
        held_s = self._t_s - self._ack_t_s
        if held_s < g.hold_s:
            return
        p = inp.gripper_pressure_kpa
        inflated = g.confirm_pressure_kpa is None or (
            math.isfinite(p) and p >= g.confirm_pressure_kpa
        )
        if inflated and self._arrived(inp):
            self._enter(S.LIFT)
        elif held_s >= g.hold_s + g.confirm_timeout_s:
            self._abandon_grasp(FailsafeReason.GRASP_NOT_CONFIRMED)

    def _lift(self, inp: MissionInputs) -> None:
        g = self.config.grasp
        if not self._arrival_kept(inp):
            return
        assert self._arrived_t_s is not None
        if g.confirm_added_mass_m_s2 is None:
            self._enter(S.TRANSPORT)
            return
        self._sample_d_z(inp, self._lifted_d_z)
        held_s = self._t_s - self._arrived_t_s
        # NaN (no observer, no baseline) never passes: the grasp is then abandoned
        added = self._mean_d_z(self._lifted_d_z) - self._mean_d_z(self._baseline_d_z)
        if held_s >= g.confirm_window_s and added >= g.confirm_added_mass_m_s2:
            self._enter(S.TRANSPORT)
        elif held_s >= g.confirm_timeout_s:
            self._abandon_grasp(FailsafeReason.GRASP_NOT_CONFIRMED)

    def _transport(self, inp: MissionInputs) -> None:
        self._moving_to(inp, S.RELEASE)

    def _release(self, inp: MissionInputs) -> None:
        def failed() -> None:
            self._raise(FailsafeReason.GRIPPER_FAILED)
            self._enter(S.RETURN)

        if not self._wait_ack(inp, failed):
            return
        assert self._ack_t_s is not None
        g = self.config.grasp
        if self._t_s - self._ack_t_s >= g.release_hold_s:
            self._enter(S.LAND if g.after_release == "land" else S.RETURN)

    def _hover(self, inp: MissionInputs) -> None:
        if self._t_s - self._entered_t_s >= self.config.hover.duration_s:
            self._enter(S.LAND)

    def _goto_start(self, inp: MissionInputs) -> None:
        self._moving_to(inp, S.TRAJECTORY)

    def _trajectory(self, inp: MissionInputs) -> None:
        if self._t_s >= self._move_end_t_s:
            self._enter(S.RETURN)

    def _return(self, inp: MissionInputs) -> None:
        self._moving_to(inp, S.LAND)

    def _hold(self, inp: MissionInputs) -> None:
        fs = self.config.failsafe
        if self._mocap_fresh(inp):
            if self._since_t_s is None:
                self._since_t_s = self._t_s
            if self._t_s - self._since_t_s >= fs.mocap_recover_s:
                resume = self._resume or S.RETURN
                self._resume = None
                # a trajectory cut short is not resumed half-way: go home
                self._enter(S.RETURN if resume is S.TRAJECTORY else resume)
            return
        self._since_t_s = None
        if self._t_s - self._entered_t_s >= fs.mocap_hold_s:
            self._raise(FailsafeReason.MOCAP_TIMEOUT)
            self._enter(S.LAND)

    def _watch_ground(self, inp: MissionInputs) -> GroundWatch:
        """The ground watch stepped with the position in use (mocap's while fresh)."""
        assert self._ground is not None
        self._ground.update(self._t_s, float(inp.p_ned[2]))
        if self._state is not S.TAKEOFF:
            self.touchdown_speed_m_s = self._ground.touchdown_speed_m_s
        return self._ground

    def _land(self, inp: MissionInputs) -> None:
        land = self.config.land
        ground = self._watch_ground(inp)
        if ground.held_s >= land.contact_s:
            self._enter(S.TOUCHDOWN)
            return
        if self._t_s > self._move_end_t_s + land.timeout_s:
            self._raise(FailsafeReason.LAND_NOT_DETECTED)
            self._enter(S.FCU_LAND)

    def _touchdown(self, inp: MissionInputs) -> None:
        land = self.config.land
        ground = self._watch_ground(inp)
        elapsed_s = self._t_s - self._entered_t_s
        self._ramp_to_idle(ground)
        at_idle = self._idle_fraction >= 1.0
        if at_idle and inp.fcu_land_mode_on_ground and inp.in_offboard:
            self._requests["land_fcu"] = True
            self._handed_over = True
        # None: the FCU does not report a landed state, mocap alone decides
        fcu_landed = inp.landed is not False
        if at_idle and fcu_landed and ground.held_s >= land.touchdown_s:
            self._enter(S.DISARM)
        elif elapsed_s > land.ramp_s + land.timeout_s:
            self._raise(FailsafeReason.FCU_NOT_LANDED)
            self._enter(S.FCU_LAND)

    def _ramp_to_idle(self, ground: GroundWatch) -> None:
        """Bring the thrust down to idle over ``ramp_s`` once at the ground's height,
        five times slower above it (held up by ground effect a few centimetres up), with
        a brake: a sinking vehicle gets thrust back in proportion to its descent speed
        (``_BRAKE`` of the idle fraction at ``final_speed_m_s``), or a ramp that began
        in ground effect would drop it."""
        land = self.config.land
        if land.ramp_s <= 0.0:
            self._idle_fraction = 1.0
            return
        dt = 0.0 if math.isnan(self._ramp_t_s) else self._t_s - self._ramp_t_s
        self._ramp_t_s = self._t_s
        rate = 1.0 / land.ramp_s
        if not (ground.on_ground and ground.height_m <= IMPACT_BAND_M):
            rate *= _ABOVE_GROUND_RAMP  # not sitting at the ground's height yet
        self._ramp_fraction = min(self._ramp_fraction + rate * dt, 1.0)
        vz = ground.vz_ned_m_s if math.isfinite(ground.vz_ned_m_s) else 0.0
        brake = _BRAKE * max(vz, 0.0) / land.final_speed_m_s
        self._idle_fraction = min(max(self._ramp_fraction - brake, 0.0), 1.0)

    def _fcu_land(self, inp: MissionInputs) -> None:
        if inp.in_offboard:
            self._requests["land_fcu"] = True

    def _disarm(self, inp: MissionInputs) -> None:
        if not inp.armed:
            self._enter(S.DONE)
            return
        self._requests["disarm"] = True
        if self._t_s - self._entered_t_s >= self.config.disarm.timeout_s:
            self._raise(FailsafeReason.DISARM_FORCED)
            self._requests["force_disarm"] = True

    def _nothing(self, inp: MissionInputs) -> None:
        pass

    # --- output ----------------------------------------------------------------------

    def _output(self, inp: MissionInputs) -> MissionOutput:
        s = self._state
        if s is S.ARMING or (s in (S.TOUCHDOWN, S.DISARM) and not self._handed_over):
            mode = CommandMode.IDLE
        elif s is S.TAKEOFF and self._lifting:
            mode = CommandMode.LIFTOFF
        elif s in _AIRBORNE or (s is S.FCU_LAND and inp.in_offboard):
            mode = CommandMode.TRACK
        else:
            mode = CommandMode.NONE
        # in HOLD the observer stays as it was in the interrupted state
        observer_on = self._resume in _OBSERVER_ON if s is S.HOLD else s in _OBSERVER_ON
        if s in (S.TAKEOFF, S.LAND):
            observer_on = not self._lifting  # TAKEOFF and LAND: by the height alone
        if observer_on and self._home_p_ned is not None:
            # Off in ground contact and ground effect (paper: not used in take-off and
            # landing), in any state: a vehicle pushed onto the floor in flight must not
            # learn the floor's reaction as a disturbance; on above that, or an unknown
            # payload would keep the vehicle low.
            height_m = float(self._home_p_ned[2] - inp.p_ned[2])
            observer_on = not height_m < self.config.takeoff.observer_height_m
        return MissionOutput(
            t_s=self._t_s,
            state=s,
            reference=self._ref if mode is not CommandMode.NONE else None,
            command_mode=mode,
            observer_on=observer_on,
            gripper_pwm_us=self._gripper_us,
            request_offboard=self._requests.get("offboard", False),
            request_arm=self._requests.get("arm", False),
            request_disarm=self._requests.get("disarm", False),
            force_disarm=self._requests.get("force_disarm", False),
            request_land_fcu=self._requests.get("land_fcu", False),
            failsafe=self._events[0] if self._events else None,
            active_failsafe=self._active,
            waiting_for=self._waiting,
            done=s in _TERMINAL,
            idle_fraction=self._idle_fraction if s is S.TOUCHDOWN else 1.0,
            liftoff_s=self._t_s - self._entered_t_s if mode is CommandMode.LIFTOFF else math.nan,
            lifted_off=self._lifted_off,
        )
