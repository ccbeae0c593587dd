"""The flight core on made-up snapshots: no sockets, no clock, the time passed in."""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from sav_offboard.config.control import ControlConfig, ControllerKind
from sav_offboard.config.mission import MissionConfig, MissionKind
from sav_offboard.control.observer import Measurement
from sav_offboard.control.types import CommandStatus
from sav_offboard.core.flight import REQUEST_RETRY_S, FcuRequest, FlightCore, TickOutput
from sav_offboard.core.hover import hover_disturbance_ned, liftoff_hover_thrust
from sav_offboard.core.snapshot import TelemetrySnapshot
from sav_offboard.frames import GRAVITY_M_S2
from sav_offboard.mission.types import MissionState

DT_S = 0.01
HOVER = 0.4
PID = ControlConfig(controller=ControllerKind.PID)
LIFTED = np.array([0.0, 0.0, -0.03])  # 3 cm off the floor: past the take-off's lift-off


class World:
    """A vehicle on the ground that does what it is asked at once: enters offboard, arms,
    and sits where the estimate says (it never flies)."""

    def __init__(self, core: FlightCore, **snapshot: Any) -> None:
        self.core = core
        self.t_s = 0.0
        self.armed = False
        self.in_offboard = False
        self.requests: list[tuple[float, FcuRequest]] = []
        self.snapshot: dict[str, Any] = {
            "p_ned": np.zeros(3), "v_ned": np.zeros(3), "q_ned_frd": np.array([1.0, 0, 0, 0]),
            "fcu_connected": True, "mocap_age_s": 0.0, **snapshot,
        }  # fmt: skip

    def tick(self, **changes: Any) -> TickOutput:
        snap = TelemetrySnapshot(
            **{**self.snapshot, "armed": self.armed, "in_offboard": self.in_offboard, **changes}
        )
        out = self.core.step(self.t_s, snap)
        for request in out.requests:
            self.requests.append((self.t_s, request))
            self.in_offboard = self.in_offboard or request is FcuRequest.OFFBOARD
            self.armed = (self.armed or request is FcuRequest.ARM) and request not in (
                FcuRequest.DISARM, FcuRequest.FORCE_DISARM)  # fmt: skip
        self.t_s = round(self.t_s + DT_S, 9)
        return out

    def until(self, state: MissionState, limit_s: float = 10.0) -> TickOutput:
        while self.t_s < limit_s:
            out = self.tick()
            if out.status.mission_state == state.name:
                return out
        raise AssertionError(f"no {state.name} by {limit_s} s")


def _core(control: ControlConfig = PID, **mission: Any) -> FlightCore:
    return FlightCore(control, MissionConfig(**mission), HOVER)


def test_nothing_is_sent_before_the_checks_pass_and_the_status_says_why() -> None:
    world = World(_core(), fcu_connected=False, mocap_age_s=math.inf)
    out = world.tick()
    assert out.command is None and out.record is None and out.requests == ()
    assert out.status.mission_state == "PREFLIGHT"
    assert "waiting for FCU link, mocap" in out.status.text
    assert not out.done


def test_arming_streams_idle_then_asks_for_offboard_then_arm_then_takes_off() -> None:
    world = World(_core())
    out = world.until(MissionState.ARMING)
    assert out.command is not None and out.command.thrust_norm == PID.idle_thrust_norm
    assert out.command.thrust_acc_m_s2 == pytest.approx(PID.idle_thrust_norm / HOVER * GRAVITY_M_S2)
    assert out.record is not None and out.record.mission_state == "ARMING"
    out = world.until(MissionState.TAKEOFF)
    assert [r for _, r in world.requests] == [FcuRequest.OFFBOARD, FcuRequest.ARM]
    assert out.command is not None and out.command.status is CommandStatus.OK
    assert out.record is not None and out.record.reference is not None


def test_the_autopilots_idle_thrust_wins_over_the_config() -> None:
    world = World(_core(), idle_thrust_norm=0.0)
    out = world.until(MissionState.ARMING)
    assert out.command is not None and out.command.thrust_norm == 0.0


def test_a_request_still_wanted_is_sent_again_once_a_second() -> None:
    world = World(_core())
    world.until(MissionState.ARMING)
    world.in_offboard = False
    for _ in range(300):  # the FCU never enters offboard
        world.tick(in_offboard=False)
        world.in_offboard = False
    times = [t for t, r in world.requests if r is FcuRequest.OFFBOARD]
    assert len(times) == 3
    assert all(b - a == pytest.approx(REQUEST_RETRY_S) for a, b in itertools.pairwise(times))


def test_blind_tracking_commands_level_hover_thrust_and_logs_nothing() -> None:
    world = World(_core())
    world.until(MissionState.TAKEOFF)
    world.tick(p_ned=LIFTED)  # off the floor: the climb is tracked
    out = world.tick(p_ned=None)
    assert out.command is not None
    assert out.command.status is CommandStatus.BAD_INPUT
    assert (out.command.roll_rad, out.command.pitch_rad) == (0.0, 0.0)
    assert out.command.thrust_norm == HOVER
    assert out.record is None


def test_controller_trouble_is_logged_once_per_episode(caplog: pytest.LogCaptureFixture) -> None:
    world = World(_core())
    world.until(MissionState.TAKEOFF)
    world.tick(p_ned=LIFTED)
    caplog.set_level(logging.WARNING, logger="sav_offboard.core.flight")
    for _ in range(50):  # half a second blind: one line, not fifty
        world.tick(p_ned=None)
    world.tick()
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("controller")]
    assert len(lines) == 2, lines  # one when it starts, one when it ends
    assert lines[0].startswith(f"controller: {CommandStatus.BAD_INPUT.value}")
    ticks = int(lines[1].removeprefix("controller: ok again after ").split()[0])
    assert 1 < ticks <= 50  # (the mission may stop asking the controller before the end)


def test_the_observer_feeds_the_controller_only_for_dompc() -> None:
    # NMPC and PID: the observer runs but its estimate is not applied (zeros in the log)
    world = World(_core(), measurement=Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3),
                                                   a_frd=np.array([0.0, 0.0, -9.0])))  # fmt: skip
    world.until(MissionState.TAKEOFF)
    for _ in range(50):
        out = world.tick()
    assert out.record is not None and not out.record.observer_on
    assert np.all(out.record.d_ned == 0.0)


def test_dompc_is_fed_the_observers_estimate_once_clear_of_the_ground() -> None:
    z = Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3), a_frd=np.array([0.0, 0.0, -9.0]))
    world = World(_core(ControlConfig(controller=ControllerKind.DOMPC)), measurement=z)
    world.until(MissionState.TAKEOFF)
    out = world.tick()
    assert out.record is not None and not out.record.observer_on  # on the ground
    for _ in range(20):
        out = world.tick(p_ned=np.array([0.0, 0.0, -0.5]))
    assert out.record is not None and out.record.observer_on
    assert np.any(out.record.d_ned != 0.0)
    assert np.array_equal(out.status.d_ned, out.record.d_ned)


def test_the_observer_starts_afresh_at_its_first_switch_on_in_whichever_state() -> None:
    """A take-off may end before the observer is switched on (circle-257g: in
    GOTO_START): its ground history is still no disturbance to carry into the air."""
    z = Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3), a_frd=np.array([0.0, 0.0, -9.0]))
    core = _core(ControlConfig(controller=ControllerKind.DOMPC))
    step = core.mission.step
    switched_on_in: list[MissionState] = []

    def off_in_takeoff(t_s: float, inputs: Any) -> Any:
        out = step(t_s, inputs)
        on = out.observer_on and out.state is not MissionState.TAKEOFF
        if on and not switched_on_in:
            switched_on_in.append(out.state)
        return dataclasses.replace(out, observer_on=on)

    core.mission.step = off_in_takeoff  # type: ignore[method-assign]
    world = World(core, measurement=z)
    world.until(MissionState.TAKEOFF)
    aloft = np.array([0.0, 0.0, -1.0])
    while not switched_on_in and world.t_s < 30.0:
        world.tick(p_ned=aloft)
    assert switched_on_in and switched_on_in[0] is not MissionState.TAKEOFF
    # reset at that tick: the snapshot's position, at rest, the disturbance in use (the
    # hover thrust's error found at lift-off), not what it saw on the ground
    np.testing.assert_allclose(core.observer.state[:3], aloft)
    np.testing.assert_allclose(core.observer.state[3:6], 0.0)
    held = hover_disturbance_ned(core.liftoff_hover_norm, HOVER)
    np.testing.assert_allclose(core.observer.state[6:], held)


def test_late_ticks_and_missed_periods_are_counted() -> None:
    core = _core()
    world = World(core)
    world.tick(late_s=0.002)
    world.tick(late_s=0.025, missed_ticks=2)
    summary = core.stats.summary()
    assert summary["steps"] == 2 and summary["deadline_misses"] == 2
    assert summary["loop_jitter_ms"]["p50"] == pytest.approx(13.5)


def test_the_same_snapshots_give_the_same_flight() -> None:
    def fly() -> list[tuple[float, ...]]:
        world = World(_core())
        rows = []
        for _ in range(400):
            out = world.tick()
            if out.command is not None:
                c = out.command
                rows.append((world.t_s, c.roll_rad, c.pitch_rad, c.yaw_rad, c.thrust_norm))
        return rows

    a, b = fly(), fly()
    assert a and a == b


def test_retune_builds_observer_controller_and_mission_afresh() -> None:
    core = _core()
    world = World(core)
    world.until(MissionState.ARMING)
    core.retune(0.5)
    assert core.hover_thrust_norm == 0.5 and core.mission.state is MissionState.PREFLIGHT
    out = world.until(MissionState.ARMING)
    assert out.command is not None
    assert out.command.thrust_acc_m_s2 == pytest.approx(PID.idle_thrust_norm / 0.5 * GRAVITY_M_S2)


def test_shutdown_before_take_off_finishes_the_mission() -> None:
    world = World(_core())
    out = world.tick(shutdown_requested=True)
    assert out.done and out.status.mission_state == "DONE"
    assert "shutdown" in out.status.text


def test_the_status_line_carries_error_disturbance_and_solve_time() -> None:
    world = World(_core())
    out = world.until(MissionState.TAKEOFF)
    line = out.status.line(12.5)
    assert line.startswith("t=  12.5s TAKEOFF") and "d_W (+0.00 +0.00 +0.00)" in line
    assert out.status.text in line and math.isfinite(out.status.solve_time_s)


def test_a_snapshot_is_frozen() -> None:
    snap = TelemetrySnapshot(None, None, None)
    with pytest.raises(AttributeError):
        snap.armed = True  # type: ignore[misc]
    assert replace(snap, armed=True).armed


def test_landing_holds_the_observers_estimate_near_the_ground_then_ramps_to_idle() -> None:
    z = Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3), a_frd=np.array([0.0, 0.0, -9.0]))
    dompc = ControlConfig(controller=ControllerKind.DOMPC)
    world = World(_core(dompc), measurement=z)
    world.until(MissionState.TAKEOFF)
    up = np.array([0.0, 0.0, -0.5])
    for _ in range(20):
        out = world.tick(p_ned=up)
    assert out.record is not None and out.record.observer_on
    out = world.tick(p_ned=up, shutdown_requested=True)  # lands from here
    assert out.status.mission_state == "LAND" and out.record is not None
    applied = out.record.d_ned.copy()
    assert np.any(applied != 0.0)
    # 5 cm up: the observer's output is off, what it knew above is held
    out = world.tick(p_ned=np.array([0.0, 0.0, -0.05]), shutdown_requested=True)
    assert out.record is not None and not out.record.observer_on
    assert np.array_equal(out.record.d_ned, applied)
    # on the ground and still: ground contact, then the thrust ramps down to idle
    thrusts = []
    while world.t_s < 60.0:
        out = world.tick(shutdown_requested=True)
        if out.status.mission_state == "TOUCHDOWN":
            assert out.command is not None
            thrusts.append(out.command.thrust_norm)
        elif thrusts:
            break
    assert len(thrusts) > 50 and thrusts[0] > 0.5 * HOVER
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(thrusts))
    assert out.status.mission_state == "DISARM" and out.command is not None
    assert thrusts[-1] < 0.1 and out.command.thrust_norm == dompc.idle_thrust_norm


def test_the_failsafe_column_names_a_failsafe_at_the_step_it_is_raised_only() -> None:
    world = World(_core())
    world.until(MissionState.TAKEOFF)
    rows = [world.tick(shutdown_requested=True).record for _ in range(50)]
    names = [r.failsafe for r in rows if r is not None]
    assert len(names) == 50
    assert names[0] == "SHUTDOWN" and names[1:] == [""] * 49  # it stays active all along
    assert world.core.stats.failsafes == ["SHUTDOWN"]


def test_a_failsafe_raised_at_a_step_without_a_row_goes_into_the_next_row() -> None:
    world = World(_core())
    world.until(MissionState.TAKEOFF)
    assert world.tick(shutdown_requested=True, p_ned=None).record is None
    out = world.tick(shutdown_requested=True)
    # ... with the one raised at this step (the estimate-less step failed the controller)
    assert out.record is not None and out.record.failsafe == "SHUTDOWN;SOLVER_FAILED"
    assert world.tick(shutdown_requested=True).record.failsafe == ""  # type: ignore[union-attr]


def test_take_off_ramps_the_thrust_until_lift_off_and_climbs_on_the_thrust_it_found() -> None:
    z = Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3), a_frd=np.array([0.0, 0.0, -9.0]))
    dompc = ControlConfig(controller=ControllerKind.DOMPC)
    core = _core(dompc)
    tk = core.mission.config.takeoff
    world = World(core, measurement=z)
    out = world.until(MissionState.TAKEOFF)
    t0, thrusts = world.t_s - DT_S, []
    while world.t_s - t0 < 1.5:  # on the floor: a level attitude, the thrust ramping up
        assert out.command is not None and (out.command.roll_rad, out.command.pitch_rad) == (0, 0)
        ramp = tk.liftoff_start + tk.liftoff_rate_s * (world.t_s - DT_S - t0)
        assert out.command.thrust_norm == pytest.approx(ramp * HOVER)
        thrusts.append(out.command.thrust_norm)
        out = world.tick()
    assert out.command is not None
    thrusts.append(out.command.thrust_norm)  # the command before the lift-off is seen
    assert thrusts == sorted(thrusts)
    assert math.isnan(core.hover_estimate_norm)
    out = world.tick(p_ned=LIFTED)  # mocap sees it 3 cm up
    found = liftoff_hover_thrust(thrusts[-1], tk.liftoff_rate_s * HOVER, tk.liftoff_height_m)
    assert core.liftoff_hover_norm == pytest.approx(found) and found < thrusts[-1]
    # the climb: tracked, the hover thrust's error applied below the observer's height
    assert out.record is not None and not out.record.observer_on
    assert out.command is not None and out.command.solve_time_s > 0.0
    held = hover_disturbance_ned(found, HOVER)
    np.testing.assert_allclose(out.record.d_ned, held)
    # clear of the ground the observer comes on from that disturbance
    out = world.tick(p_ned=np.array([0.0, 0.0, -0.2]))
    np.testing.assert_allclose(core.observer.state[6:], held)


def test_in_ground_contact_in_flight_the_disturbance_is_held_and_not_learnt() -> None:
    z = Measurement(p_ned=np.zeros(3), v_ned=np.zeros(3), a_frd=np.array([0.0, 0.0, -9.0]))
    world = World(_core(ControlConfig(controller=ControllerKind.DOMPC), kind=MissionKind.HOVER),
                  measurement=z)  # fmt: skip
    world.until(MissionState.TAKEOFF)
    up = np.array([0.0, 0.0, -1.0])
    while world.t_s < 30.0:
        out = world.tick(p_ned=up)
        if out.status.mission_state == "HOVER":
            break
    for _ in range(100):
        out = world.tick(p_ned=up)
    assert out.record is not None and out.record.observer_on
    learnt = out.record.d_ned.copy()
    # pushed onto the floor in the hover: off, and what it knew is held
    for _ in range(100):
        out = world.tick(p_ned=np.zeros(3))
        assert out.record is not None and not out.record.observer_on
        assert np.array_equal(out.record.d_ned, learnt)
    assert out.status.mission_state == "HOVER"
    # back up: on again, from the disturbance held, not from the floor's reaction
    world.tick(p_ned=up)
    np.testing.assert_allclose(core_d_frd(world.core), learnt, atol=1e-9)


def core_d_frd(core: FlightCore) -> np.ndarray:
    """The observer's disturbance state (3,) m/s^2 (FRD: level here, so NED too)."""
    return core.observer.state[6:9]
