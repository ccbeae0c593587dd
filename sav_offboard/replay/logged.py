"""The flight as the core sees it on replay: the logged reference and mission, and the
two observers replay can run in the core's place.

The core (``core.flight.FlightCore``) is stepped as the daemon steps it; only its mission
and observer are replaced (by subclasses, so every other line of the tick is the
daemon's): the mission repeats what the log says it did, and the observer either gives
the logged d_ned (the controller alone, on the flight's inputs) or is the real observer
fed the thrust the vehicle flew, not the replayed one (its measurements answer to that).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from sav_offboard.config.control import ObserverConfig
from sav_offboard.config.mission import MissionConfig
from sav_offboard.control.observer import DisturbanceObserver, Measurement, ObserverEstimate
from sav_offboard.control.reference import Eval, Reference
from sav_offboard.frames import FloatArray
from sav_offboard.mission.machine import Mission
from sav_offboard.mission.types import CommandMode, MissionInputs, MissionOutput, MissionState

Columns = dict[str, npt.NDArray[Any]]
"""A controller log's columns (``logs.flightlog.read_controller_log``)."""

_AXES = ("n", "e", "d")


def column_block(columns: Columns, names: tuple[str, ...]) -> FloatArray:
    """The named columns side by side: (n, len(names))."""
    return np.stack([np.asarray(columns[name], dtype=np.float64) for name in names], axis=1)


class LoggedReference(Reference):
    """The reference the log recorded over rows ``rows`` (a slice), on the log's clock
    (t_s): p and v interpolated between rows, a their slope, yaw the commanded yaw (the
    NMPC holds the reference's); after the last row, going on at that row's velocity: a
    reference that ended at rest stays there, and one cut short by the next state (LAND's
    descent, which goes on into the floor until the touchdown is seen) goes on, as the
    horizon flown saw it.

    The rows are all the log keeps of the reference; a controller that looks ahead
    (the NMPC's horizon) sees the rows to come. Each mission state sets its own
    reference, so one is built per run of rows in one state (``state_references``): the
    horizon then ends where the state's reference ended, as in flight."""

    def __init__(self, columns: Columns, rows: slice) -> None:
        t = np.asarray(columns["t_s"], dtype=np.float64)[rows]
        p = column_block(columns, tuple(f"ref_p_{a}_m" for a in _AXES))[rows]
        v = column_block(columns, tuple(f"ref_v_{a}_m_s" for a in _AXES))[rows]
        yaw = np.unwrap(np.asarray(columns["cmd_yaw_rad"], dtype=np.float64)[rows])
        a = _slope(v, t)
        self._t, self._p, self._v, self._a, self._yaw = _with_steps(t, p, v, a, yaw)

    @property
    def duration_s(self) -> float:
        return float(self._t[-1])

    def evaluate(self, t_s: FloatArray) -> Eval:
        """p, v, a interpolated in the rows; before them at rest at the first row's
        position; after them on at the last row's velocity (a zero)."""
        t = np.asarray(t_s, dtype=np.float64)
        inside = ((t >= self._t[0]) & (t <= self._t[-1]))[:, None]
        after = (t > self._t[-1])[:, None]

        def interp(block: FloatArray) -> FloatArray:
            return np.stack([np.interp(t, self._t, block[:, i]) for i in range(3)], axis=1)

        yaw = np.interp(t, self._t, self._yaw)
        v_last = self._v[-1]
        v = np.where(inside, interp(self._v), np.where(after, v_last, 0.0))
        a = np.where(inside, interp(self._a), 0.0)
        past_s = np.maximum(t - self._t[-1], 0.0)[:, None]  # zero up to the last row
        p = interp(self._p) + v_last * past_s
        return p, v, a, yaw


STEP_ACC_M_S2 = 5.0
"""A velocity change between rows faster than this is a step (a Line's ends), m/s^2."""


def _slope(v_ned: FloatArray, t_s: FloatArray) -> FloatArray:
    """dv/dt (n, 3) of v_ned (n, 3) over t_s (n,): second-order differences on the
    rows' uneven spacing (``np.gradient``); zero where the velocity steps (a reference
    reports no acceleration at a step: ``control.reference``), one-sided beside a step;
    zero beside an interval where v does not change at all (a hold, or a constant-speed
    line: a leg that ends there ends with no acceleration, and a difference across the
    end would mix in the leg's last slope)."""
    if len(t_s) < 3:
        return np.zeros_like(v_ned)
    between = np.diff(v_ned, axis=0) / np.diff(t_s)[:, None]  # (n - 1, 3)
    step = np.any(np.abs(between) > STEP_ACC_M_S2, axis=1)
    between[step] = 0.0
    acc = np.gradient(v_ned, t_s, axis=0, edge_order=2)
    after = np.concatenate([step, [False]])  # a step between row k and k + 1
    before = np.concatenate([[False], step])  # ... between k - 1 and k
    acc[after] = np.vstack([between[:1], between])[after]  # the slope before it
    acc[before] = np.vstack([between, between[-1:]])[before]  # ... after it
    acc[after & before] = 0.0
    still = np.all(np.diff(v_ned, axis=0) == 0.0, axis=1)
    acc[np.concatenate([still, [False]]) | np.concatenate([[False], still])] = 0.0
    return acc


def _with_steps(
    t_s: FloatArray, p_ned: FloatArray, v_ned: FloatArray, a_ned: FloatArray, yaw: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The rows with two knots added inside each gap where the velocity steps: at the
    step's time t* (where the position's kink puts it: p moves at the old velocity until
    t*, at the new one after), the old velocity and just after it the new one; so that a
    horizon point falling in the gap gets one of the two, as from the reference itself,
    not a blend. t_s (n,), p_ned, v_ned, a_ned (n, 3), yaw (n,) in; the same, longer, out."""
    if len(t_s) < 2:
        return t_s, p_ned, v_ned, a_ned, yaw
    dt = np.diff(t_s)
    dv = np.diff(v_ned, axis=0)
    steps = np.flatnonzero(np.any(np.abs(dv / dt[:, None]) > STEP_ACC_M_S2, axis=1))
    if len(steps) == 0:
        return t_s, p_ned, v_ned, a_ned, yaw
    t_out: list[FloatArray] = []
    p_out: list[FloatArray] = []
    v_out: list[FloatArray] = []
    a_out: list[FloatArray] = []
    y_out: list[FloatArray] = []
    last = 0
    for k in steps.tolist():
        axis = int(np.argmax(np.abs(dv[k])))
        # p[k+1] = p[k] + v[k] (t* - t[k]) + v[k+1] (t[k+1] - t*)
        gap = p_ned[k + 1, axis] - p_ned[k, axis] - v_ned[k + 1, axis] * dt[k]
        frac = float(np.clip(gap / (dv[k, axis] * -1.0) / dt[k], 0.0, 1.0))
        t_star = t_s[k] + frac * dt[k] * (1 - 2e-6) + 1e-6 * dt[k]
        p_star = p_ned[k] + v_ned[k] * (t_star - t_s[k])
        t_out += [t_s[last : k + 1], np.array([t_star, t_star + 1e-7 * dt[k]])]
        p_out += [p_ned[last : k + 1], np.vstack([p_star, p_star])]
        v_out += [v_ned[last : k + 1], v_ned[k : k + 2]]
        a_out += [a_ned[last : k + 1], np.zeros((2, 3))]
        y_out += [yaw[last : k + 1], yaw[k : k + 2]]
        last = k + 1
    t_out.append(t_s[last:])
    p_out.append(p_ned[last:])
    v_out.append(v_ned[last:])
    a_out.append(a_ned[last:])
    y_out.append(yaw[last:])
    return (
        np.concatenate(t_out), np.vstack(p_out), np.vstack(v_out), np.vstack(a_out),
        np.concatenate(y_out),
    )  # fmt: skip


def state_runs(states: npt.NDArray[Any]) -> list[slice]:
    """The runs of consecutive rows in one mission state, in order, as slices."""
    n = len(states)
    if n == 0:
        return []
    starts = [0, *(np.flatnonzero(states[1:] != states[:-1]) + 1).tolist()]
    return [slice(a, b) for a, b in zip(starts, [*starts[1:], n], strict=True)]


def idle_rows(columns: Columns) -> npt.NDArray[np.bool_]:
    """Rows the core's idle command made, not a controller (n,): level, status OK and no
    compute time (a controller's command always has some)."""
    return (
        (columns["status"] == "OK")
        & (columns["solve_time_s"] == 0.0)
        & (columns["cmd_roll_rad"] == 0.0)
        & (columns["cmd_pitch_rad"] == 0.0)
    )


def mission_observer_on(columns: Columns) -> npt.NDArray[np.bool_]:
    """The mission's observer_on per row (n,), from the logged ``observer_on`` (what was
    applied). Whenever the observer comes on (after the lift-off, after ground contact)
    the core restarts it and applies nothing of it on that tick although the mission
    asked: the row just before each first applied one is reported on, so that the core
    restarts the observer on the same tick again."""
    on = np.asarray(columns["observer_on"], dtype=np.float64) > 0.5
    wanted = on.copy()
    wanted[:-1] |= ~on[:-1] & on[1:]
    return wanted


def liftoff_rows(columns: Columns, idle: npt.NDArray[np.bool_]) -> FloatArray:
    """The take-off ramp's time per row (n,), s: the core's level commands in TAKEOFF
    (``idle_rows`` there) since the TAKEOFF run began; NaN elsewhere."""
    t = np.asarray(columns["t_s"], dtype=np.float64)
    out = np.full(len(t), math.nan)
    states = columns["mission_state"]
    for rows in state_runs(states):
        if states[rows.start] == MissionState.TAKEOFF.name:
            ramp = idle[rows]
            out[rows] = np.where(ramp, t[rows] - t[rows.start], math.nan)
    return out


class LoggedMission(Mission):
    """A mission that does what the log says it did, row by row (``row`` set before each
    tick): its state, the logged reference, idle or track, the observer on or off and the
    gripper's pulse width. Nothing else (requests, failsafes) reaches replay."""

    def __init__(self, config: MissionConfig, columns: Columns) -> None:
        super().__init__(config)
        self.row = 0
        self._columns = columns
        self._references: list[Reference] = []
        for rows in state_runs(columns["mission_state"]):
            ref = LoggedReference(columns, rows)
            self._references += [ref] * (rows.stop - rows.start)
        self._states = [MissionState[name] for name in columns["mission_state"]]
        self._idle = idle_rows(columns)
        self._liftoff_s = liftoff_rows(columns, self._idle)
        self._observer_on = mission_observer_on(columns)

    def step(self, t_s: float, inputs: MissionInputs) -> MissionOutput:
        k = self.row
        pwm = float(self._columns["gripper_pwm_us"][k])
        ramp_s = float(self._liftoff_s[k])
        mode = CommandMode.IDLE if self._idle[k] else CommandMode.TRACK
        if math.isfinite(ramp_s):
            mode = CommandMode.LIFTOFF
        # the first controller row after the take-off's ramp: the lift-off was seen
        in_takeoff = self._states[k] is MissionState.TAKEOFF
        lifted_off = (k > 0 and mode is CommandMode.TRACK and in_takeoff
                      and math.isfinite(float(self._liftoff_s[k - 1])))  # fmt: skip
        return MissionOutput(
            t_s=float(self._columns["t_s"][k]),
            state=self._states[k],
            reference=self._references[k],
            command_mode=mode,
            observer_on=bool(self._observer_on[k]),
            gripper_pwm_us=int(pwm) if math.isfinite(pwm) else 0,
            liftoff_s=ramp_s,
            lifted_off=lifted_off,
        )


class LoggedDisturbance(DisturbanceObserver):
    """The logged d_ned in the observer's place (``d_ned`` set before each tick), for
    the controller alone on the flight's own inputs."""

    def __init__(self, config: ObserverConfig) -> None:
        super().__init__(config)
        self.d_ned: FloatArray = np.zeros(3)

    def step(
        self, dt_s: float, q_ned_frd: npt.ArrayLike, thrust_norm: float, z: Measurement
    ) -> ObserverEstimate:
        """The logged d_ned (3,), m/s^2, NED, as the estimate; nothing else is meaningful."""
        zero = np.zeros(3)
        return ObserverEstimate(zero, zero, zero, self.d_ned.copy(), np.zeros(9))


class FlownThrustObserver(DisturbanceObserver):
    """The daemon's observer, given the thrust the vehicle flew (``flown_thrust_norm``,
    set before each tick; NaN: the core's own) instead of the replayed command's."""

    def __init__(self, config: ObserverConfig) -> None:
        super().__init__(config)
        self.flown_thrust_norm = math.nan

    def step(
        self, dt_s: float, q_ned_frd: npt.ArrayLike, thrust_norm: float, z: Measurement
    ) -> ObserverEstimate:
        """``DisturbanceObserver.step`` with the flown thrust (see the class)."""
        flown = self.flown_thrust_norm
        return super().step(dt_s, q_ned_frd, flown if math.isfinite(flown) else thrust_norm, z)
