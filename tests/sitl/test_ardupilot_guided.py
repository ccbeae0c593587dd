"""SET_ATTITUDE_TARGET in GUIDED_NOGPS as ArduCopter reads it, flown over TCP in
lock-step: climb-rate thrust (GUID_OPTIONS 0), direct thrust (8), a dropped non-unit
quaternion, GUID_TIMEOUT, take-off needing positive thrust, LAND."""

from __future__ import annotations

import math

import pytest

from sitl.common.fmath import q_from_euler
from tests.sitl.helpers import GUIDED_NOGPS, LAND, MAV, ApPilot, running_ap_sim

ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM


def _gpi(p: ApPilot) -> tuple[float, float]:
    """(height above home m, vertical speed up m/s) from GLOBAL_POSITION_INT."""
    m = p.latest["GLOBAL_POSITION_INT"]
    return m.relative_alt * 1e-3, -m.vz * 0.01


def _armed_in_nogps(p: ApPilot, guid_options: int) -> float:
    """Boot, ARMING_CHECK 0, GUID_OPTIONS, streams, GUIDED_NOGPS, arm; the arming time."""
    p.wait_ready()
    p.set_param("ARMING_CHECK", 0)
    p.set_param("GUID_OPTIONS", guid_options)
    p.interval(33, 50.0)  # GLOBAL_POSITION_INT
    p.interval(30, 50.0)  # ATTITUDE
    p.interval(245, 10.0)  # EXTENDED_SYS_STATE
    assert p.set_mode(GUIDED_NOGPS).result == MAV.MAV_RESULT_ACCEPTED
    p.run_until(lambda q: q.t_s >= 6.1, 600)
    assert p.ack(ARM, 1).result == MAV.MAV_RESULT_ACCEPTED
    return p.t_s


class ThrustHold:
    """A PD + I altitude hold on direct thrust (what a GUID_OPTIONS 8 client does)."""

    def __init__(self, height_m: float, hover: float = 0.48) -> None:
        self.height_m = height_m
        self.hover = hover
        self.integral = 0.0

    def __call__(self, p: ApPilot) -> None:
        h, vz = _gpi(p)
        err = self.height_m - h
        self.integral = max(-2.0, min(2.0, self.integral + err * 0.02))
        p.thrust = max(0.0, min(1.0, self.hover + 0.15 * err + 0.05 * self.integral
                                - 0.12 * vz))


def _climb_to(p: ApPilot, height_m: float, hold: ThrustHold, within_s: float = 8.0) -> None:
    p.run_until(lambda q: _gpi(q)[0] > height_m - 0.1, int(within_s * 50), each=hold)
    p.run_for(2.0, each=hold)


def test_climb_rate_semantics_of_thrust_with_guid_options_0() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        t_armed = _armed_in_nogps(p, 0)
        p.thrust = 0.7  # (0.7 - 0.5) * 2 * WPNAV_SPEED_UP 2.5 m/s = 1 m/s up
        p.run_until(lambda q: q.t_s > t_armed + 6.0, 400)
        assert _gpi(p)[1] == pytest.approx(1.0, abs=0.1)
        p.thrust = 0.5  # holds
        p.run_for(2.0)
        h0 = _gpi(p)[0]
        p.run_for(3.0)
        assert _gpi(p)[0] == pytest.approx(h0, abs=0.1)
        assert abs(_gpi(p)[1]) < 0.1
        p.thrust = 0.3  # (0.5 - 0.3) * 2 * WPNAV_SPEED_DN 1.5 m/s = 0.6 m/s down
        p.run_for(3.0)
        assert _gpi(p)[1] == pytest.approx(-0.6, abs=0.08)
        assert sim.fcu.params.get("MOT_THST_HOVER") != 0.5  # learnt while holding


def test_direct_thrust_with_guid_options_8_has_no_altitude_hold() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        t_armed = _armed_in_nogps(p, 8)
        p.thrust = 0.0
        p.run_until(lambda q: q.t_s > t_armed + 3.0, 200)
        assert sim.plant.on_ground  # zero thrust: no take-off
        hold = ThrustHold(1.0)
        _climb_to(p, 1.0, hold)
        # Constant thrust above hover: the climb keeps accelerating (nothing holds it).
        p.thrust = 0.6
        p.run_for(0.4)
        v1 = _gpi(p)[1]
        p.run_for(0.6)
        v2 = _gpi(p)[1]
        assert v2 > v1 + 0.5
        # Below hover it sinks faster and faster.
        hold.height_m = _gpi(p)[0]
        p.run_for(3.0, each=hold)
        p.thrust = 0.35
        p.run_for(0.3)
        v1 = _gpi(p)[1]
        p.run_for(0.5)
        v2 = _gpi(p)[1]
        assert v2 < v1 - 0.5
        # The true hover throttle differs from the belief, and nothing learns it: the
        # desired climb rate ArduCopter's hover learning tests stays frozen at the EKF's
        # vertical speed of the spool-up, a noise-sized number (Copter::update_throttle_hover).
        belief = sim.fcu.params.get("MOT_THST_HOVER")
        assert sim.fcu.zc.vz_desired != 0.0
        hold.height_m = 1.5
        p.run_for(10.0, each=hold)
        assert sim.fcu.params.get("MOT_THST_HOVER") == belief
        assert abs(hold.integral) > 0.05  # the client's integrator found the difference


def test_direct_thrust_learns_the_hover_throttle_only_if_the_frozen_climb_rate_is_zero() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        t_armed = _armed_in_nogps(p, 8)
        p.thrust = 0.0
        p.run_until(lambda q: q.t_s > t_armed + 3.0, 200)
        hold = ThrustHold(1.0)
        _climb_to(p, 1.0, hold)
        belief = sim.fcu.params.get("MOT_THST_HOVER")
        # The rare spool-up at an EKF vertical speed of exactly zero: is_zero() passes.
        sim.fcu.zc.vz_desired = 0.0
        p.run_for(10.0, each=hold)
        learnt = sim.fcu.params.get("MOT_THST_HOVER")
        assert 0.46 < learnt < 0.495 and learnt != belief


def test_non_unit_quaternion_drops_the_whole_message() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        _armed_in_nogps(p, 8)
        hold = ThrustHold(1.0)
        _climb_to(p, 1.0, hold)
        roll = math.radians(10.0)
        p.q = q_from_euler(roll, 0.0, 0.0)
        p.run_for(1.0, each=hold)
        assert p.latest["ATTITUDE"].roll == pytest.approx(roll, abs=math.radians(1.5))
        thrust_before = sim.fcu.motors.throttle
        # Level and no thrust, but with a quaternion of norm 1.01: nothing changes.
        p.q = (1.01, 0.0, 0.0, 0.0)
        p.thrust = 0.0
        p.run_for(0.6)
        assert p.latest["ATTITUDE"].roll == pytest.approx(roll, abs=math.radians(1.5))
        assert sim.fcu.motors.throttle == pytest.approx(thrust_before, abs=0.05)
        assert sim.face.counters.targets_rejected >= 25
        assert sim.fcu.armed and not sim.plant.on_ground


def test_guid_timeout_holds_the_last_target_then_levels_and_holds_altitude() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        _armed_in_nogps(p, 8)
        hold = ThrustHold(1.5)
        _climb_to(p, 1.5, hold)
        roll = math.radians(8.0)
        p.q = q_from_euler(roll, 0.0, 0.0)
        p.run_for(0.5, each=hold)
        p.thrust = None  # the setpoints stop (only TIMESYNC tokens from here)
        t_stop = p.t_s
        p.run_until(lambda q: q.t_s > t_stop + 2.8, 400)
        assert p.latest["ATTITUDE"].roll == pytest.approx(roll, abs=math.radians(1.5))
        p.run_until(lambda q: q.t_s > t_stop + 4.5, 400)
        assert abs(p.latest["ATTITUDE"].roll) < math.radians(1.5)
        h0 = _gpi(p)[0]
        p.run_for(3.0)
        assert _gpi(p)[0] == pytest.approx(h0, abs=0.25)
        assert abs(_gpi(p)[1]) < 0.2
        assert sim.fcu.armed


def test_land_mode_descends_lands_and_disarms() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        _armed_in_nogps(p, 8)
        hold = ThrustHold(1.0)
        _climb_to(p, 1.0, hold)
        mark = len(p.log)
        assert p.ack(MAV.MAV_CMD_NAV_LAND).result == MAV.MAV_RESULT_ACCEPTED
        p.thrust = None
        p.run_for(1.5)
        assert p.heartbeat.custom_mode == LAND
        assert p.latest["EXTENDED_SYS_STATE"].landed_state == MAV.MAV_LANDED_STATE_LANDING
        assert _gpi(p)[1] == pytest.approx(-0.5, abs=0.1)  # LAND_SPEED 50 cm/s
        p.run_until(lambda q: not sim.fcu.armed, 1000)
        p.run_for(1.1)
        assert not p.armed
        assert sim.plant.on_ground
        assert "Disarming motors" in p.texts(mark)
        assert p.latest["EXTENDED_SYS_STATE"].landed_state == MAV.MAV_LANDED_STATE_ON_GROUND


def test_gcs_failsafe_lands_when_the_ground_station_heartbeat_stops() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        p.set_param("FS_GCS_ENABLE", 1)  # RTL, which falls back to LAND without a position
        _armed_in_nogps(p, 8)
        hold = ThrustHold(1.0)

        def fly_and_beat(q: ApPilot) -> None:
            hold(q)
            conn.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        p.run_until(lambda q: _gpi(q)[0] > 0.9, 400, each=fly_and_beat)
        p.run_for(2.0, each=fly_and_beat)
        assert sim.fcu.mode == GUIDED_NOGPS
        mark = len(p.log)
        t_quiet = p.t_s
        p.run_until(lambda q: sim.fcu.mode == LAND, 400, each=hold)  # setpoints, no heartbeat
        assert 5.0 <= p.t_s - t_quiet <= 5.3  # FS_GCS_TIMEOUT
        p.step()
        assert "GCS Failsafe" in p.texts(mark)
        p.run_for(1.1)
        assert p.heartbeat.system_status == MAV.MAV_STATE_CRITICAL



def test_thrust_mode_never_lands_when_its_frozen_climb_rate_was_no_descent() -> None:
    """GUIDED_NOGPS with thrust never runs the vertical controller: the desired climb rate
    keeps what init_U_controller gave it at spool-up (the EKF's vertical speed then; with
    seed 2 a climb), and without a descent there the throttle mix, and land_complete, never
    come down: disarm is refused (FAILED). LAND demands a descent and lands."""
    with running_ap_sim(seed=2) as (sim, conn):
        p = ApPilot(conn)
        _armed_in_nogps(p, 8)
        hold = ThrustHold(0.6)
        _climb_to(p, 0.6, hold)
        frozen_vz_ned = sim.fcu.zc.vz_desired
        assert frozen_vz_ned < 0.0  # up: no descent demanded
        p.thrust = 0.4  # sink onto the floor, then zero thrust on it
        p.run_until(lambda q: sim.plant.on_ground, 600)
        p.thrust = 0.0
        p.run_for(2.5)
        assert sim.fcu.zc.vz_desired == frozen_vz_ned  # never touched in thrust mode
        assert not sim.fcu.land_complete
        assert p.ack(ARM, 0).result == MAV.MAV_RESULT_FAILED
        assert sim.fcu.armed
        assert p.set_mode(LAND).result == MAV.MAV_RESULT_ACCEPTED
        p.thrust = None
        p.run_for(2.0)
        assert sim.fcu.land_complete or not sim.fcu.armed
        assert p.ack(ARM, 0).result == MAV.MAV_RESULT_ACCEPTED
        assert not sim.fcu.armed
