"""The simulator through real UDP sockets, in lock-step: a pymavlink client flies it.

Times are sim time from the messages' own stamps; wall-clock timeouts only guard
against hangs.
"""

from __future__ import annotations

import contextlib
import itertools
import socket
import struct
from typing import Any

import pytest

from sitl.links import frames_in_datagrams
from sitl.scenario import load_scenario
from sitl.sim import SimConfig, Simulator
from tests.sitl.helpers import (
    MAV,
    NO_SIGNAL_MASK,
    WALL_TIMEOUT_S,
    AltitudeHold,
    Pilot,
    arm_offboard,
    custom_main_sub,
    mavutil,
    running_sim,
)


def statustexts(p: Pilot, start: int = 0) -> list[str]:
    return [m.text for m in p.log[start:] if m.get_type() == "STATUSTEXT"]


def test_heartbeat_identity_mode_encoding_and_mavlink2() -> None:
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        hb = p.heartbeat  # sent at t = 0, before the first ATTITUDE
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert hb.type == MAV.MAV_TYPE_QUADROTOR
        assert hb.autopilot == MAV.MAV_AUTOPILOT_PX4
        assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
        assert custom_main_sub(hb.custom_mode) == (4, 3)  # AUTO.LOITER
        assert hb.system_status == MAV.MAV_STATE_STANDBY
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing
        p.step(250)
        beats = [m for m in p.log if m.get_type() == "HEARTBEAT"]
        assert len(beats) == 3  # t = 0, 1, 2 s at 1 Hz of sim time


def test_arm_refused_until_ready_offboard_needs_a_stream() -> None:
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn, type_mask=NO_SIGNAL_MASK)
        p.start()
        p.step(50)
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == \
            MAV.MAV_RESULT_TEMPORARILY_REJECTED
        # OFFBOARD is accepted while disarmed with no setpoint ever sent ...
        p.command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        assert p.ack_for(MAV.MAV_CMD_DO_SET_MODE).result == MAV.MAV_RESULT_ACCEPTED
        p.run_until(lambda q: q.t_ms >= 3500, 400)
        assert custom_main_sub(p.heartbeat.custom_mode) == (6, 0)
        # ... but arming in it is refused without a live setpoint stream.
        mark = len(p.log)
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == \
            MAV.MAV_RESULT_TEMPORARILY_REJECTED
        assert any("No offboard signal" in s for s in statustexts(p, mark))
        p.type_mask = 7
        p.step(10)  # 0.1 s of a 100 Hz stream
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == MAV.MAV_RESULT_ACCEPTED
        p.run_until(lambda q: bool(q.heartbeat.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED),
                    150)
        assert p.heartbeat.system_status == MAV.MAV_STATE_ACTIVE


def test_offboard_loss_failsafe_shows_in_the_heartbeat() -> None:
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        hold = AltitudeHold(-1.0)
        p.run_until(lambda q: q.t_ms >= 7000, 500, each=hold)
        assert p.latest["LOCAL_POSITION_NED"].z < -0.6
        t_stop = p.t_ms
        p.type_mask = NO_SIGNAL_MASK  # the offboard stream stops (time still advances)
        p.run_until(lambda q: custom_main_sub(q.heartbeat.custom_mode)[0] == 3, 400)
        hb = p.heartbeat
        # Lost after 0.5 s + COM_OF_LOSS_T; seen at the next 1 Hz heartbeat.
        assert 1300 <= p.t_ms - t_stop <= 2600
        assert hb.system_status == MAV.MAV_STATE_CRITICAL
        assert hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
        assert "Failsafe activated" in statustexts(p)
        # POSCTL holds the vehicle in the air on the FCU's own position control.
        p.step(200)
        assert p.latest["LOCAL_POSITION_NED"].z < -0.5


def test_land_detection_and_auto_disarm() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        hold = AltitudeHold(-0.8)
        p.run_until(lambda q: q.t_ms >= 6500, 500, each=hold)
        hold.z_sp = 0.3  # below the floor: descend until contact
        p.run_until(lambda q: sim.plant.on_ground, 600, each=hold)
        p.thrust = 0.05
        t_ground = p.t_ms
        p.run_until(lambda q: q.latest["EXTENDED_SYS_STATE"].landed_state ==
                    MAV.MAV_LANDED_STATE_ON_GROUND, 600)
        # three stages of LNDMC_TRIG_TIME / 3, seen at EXTENDED_SYS_STATE's 5 Hz
        assert 950 <= p.t_ms - t_ground <= 1500
        t_landed = p.t_ms
        p.run_until(lambda q: not q.heartbeat.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, 400)
        assert 1900 <= p.t_ms - t_landed <= 3200  # COM_DISARM_LAND 2 s + heartbeat period
        assert "Disarmed by landing" in statustexts(p)


def test_thrust_01_on_ground_stays_armed_and_disarm_needs_force() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        hold = AltitudeHold(-0.6)
        p.run_until(lambda q: q.t_ms >= 6000, 500, each=hold)
        hold.z_sp = 0.3
        p.run_until(lambda q: sim.plant.on_ground, 600, each=hold)
        p.thrust = 0.1
        p.step(800)
        assert p.latest["EXTENDED_SYS_STATE"].landed_state == MAV.MAV_LANDED_STATE_IN_AIR
        assert p.heartbeat.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == \
            MAV.MAV_RESULT_TEMPORARILY_REJECTED
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == MAV.MAV_RESULT_ACCEPTED
        assert not sim.fcu.commander.armed


def _param(p: Pilot, name: str, start: int) -> list:
    return [m for m in p.log[start:] if m.get_type() == "PARAM_VALUE" and m.param_id == name]


def test_parameter_protocol_bytewise_float_and_silence() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        mark = len(p.log)
        conn.mav.param_request_read_send(1, 1, b"MPC_THR_HOVER", -1)
        p.step(3)
        (v,) = _param(p, "MPC_THR_HOVER", mark)
        assert v.param_type == MAV.MAV_PARAM_TYPE_REAL32
        assert v.param_value == pytest.approx(0.5)
        # INT32 travels bytewise both ways.
        mark = len(p.log)
        wire = struct.unpack("<f", struct.pack("<i", 4))[0]
        conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", wire, MAV.MAV_PARAM_TYPE_INT32)
        p.step(3)
        (echo,) = _param(p, "COM_OBL_RC_ACT", mark)
        assert echo.param_type == MAV.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 4
        assert sim.params.get_int("COM_OBL_RC_ACT") == 4
        # Float set and echo.
        mark = len(p.log)
        conn.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.45, MAV.MAV_PARAM_TYPE_REAL32)
        p.step(3)
        (echo,) = _param(p, "MPC_THR_HOVER", mark)
        assert echo.param_value == pytest.approx(0.45)
        assert sim.fcu.hover_thrust == pytest.approx(0.45)
        # Wrong type and unknown names: no reply at all, nothing changed.
        mark = len(p.log)
        conn.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", 3.0, MAV.MAV_PARAM_TYPE_REAL32)
        conn.mav.param_set_send(1, 1, b"NOT_A_PARAM", 1.0, MAV.MAV_PARAM_TYPE_REAL32)
        conn.mav.param_request_read_send(1, 1, b"NOT_A_PARAM", -1)
        p.step(100)
        assert not [m for m in p.log[mark:] if m.get_type() == "PARAM_VALUE"]
        assert sim.params.get_int("COM_OBL_RC_ACT") == 4


def test_full_parameter_list_starts_with_hash_check() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        mark = len(p.log)
        conn.mav.param_request_list_send(1, 1)
        p.step(5)
        values = [m for m in p.log[mark:] if m.get_type() == "PARAM_VALUE"]
        assert values[0].param_id == "_HASH_CHECK"
        assert values[0].param_type == MAV.MAV_PARAM_TYPE_UINT32
        assert values[0].param_index == 65535
        n = len(sim.params)
        assert len(values) == n + 1
        assert [m.param_index for m in values[1:]] == list(range(n))
        assert all(m.param_count == n for m in values)
        types = {m.param_id: m.param_type for m in values[1:]}
        assert types["SYS_AUTOSTART"] == MAV.MAV_PARAM_TYPE_INT32
        assert types["MC_ROLL_P"] == MAV.MAV_PARAM_TYPE_REAL32


def _rate(p: Pilot, kind: str, start: int) -> float:
    """Messages of ``kind`` per sim second since log index ``start`` (ATTITUDE stamps)."""
    att = [m.time_boot_ms for m in p.log[start:] if m.get_type() == "ATTITUDE"]
    n = sum(1 for m in p.log[start:] if m.get_type() == kind)
    return n / ((att[-1] - att[0]) / 1000.0)


def test_message_interval_requests_change_measured_rates() -> None:
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        mark = len(p.log)
        p.step(200)
        assert _rate(p, "HIGHRES_IMU", mark) == pytest.approx(50, rel=0.05)
        assert _rate(p, "ATTITUDE", mark) == pytest.approx(100, rel=0.02)
        assert _rate(p, "LOCAL_POSITION_NED", mark) == pytest.approx(30, rel=0.07)
        p.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 5000)
        assert p.ack_for(MAV.MAV_CMD_SET_MESSAGE_INTERVAL).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        p.step(200)
        assert _rate(p, "HIGHRES_IMU", mark) == pytest.approx(200, rel=0.05)
        p.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 105, -1)
        p.ack_for(MAV.MAV_CMD_SET_MESSAGE_INTERVAL)
        mark = len(p.log)
        p.step(100)
        assert _rate(p, "HIGHRES_IMU", mark) == 0
        p.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 0)
        p.ack_for(MAV.MAV_CMD_SET_MESSAGE_INTERVAL)
        mark = len(p.log)
        p.step(200)
        assert _rate(p, "HIGHRES_IMU", mark) == pytest.approx(50, rel=0.05)
        p.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 100000)
        assert p.ack_for(MAV.MAV_CMD_SET_MESSAGE_INTERVAL).result == MAV.MAV_RESULT_FAILED
        p.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 100000)
        assert p.ack_for(MAV.MAV_CMD_SET_MESSAGE_INTERVAL).result == MAV.MAV_RESULT_FAILED
        mark = len(p.log)
        p.command(MAV.MAV_CMD_GET_MESSAGE_INTERVAL, 30)
        p.ack_for(MAV.MAV_CMD_GET_MESSAGE_INTERVAL)
        (mi,) = [m for m in p.log[mark:] if m.get_type() == "MESSAGE_INTERVAL"]
        assert (mi.message_id, mi.interval_us) == (30, 10000)


def test_requests_version_home_timesync() -> None:
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        p.command(MAV.MAV_CMD_REQUEST_MESSAGE, 242)
        assert p.ack_for(MAV.MAV_CMD_REQUEST_MESSAGE).result == MAV.MAV_RESULT_DENIED
        for cmd, params in ((MAV.MAV_CMD_REQUEST_MESSAGE, (148,)),
                            (MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,))):
            mark = len(p.log)
            p.command(cmd, *params)
            assert p.ack_for(cmd).result == MAV.MAV_RESULT_ACCEPTED
            (av,) = [m for m in p.log[mark:] if m.get_type() == "AUTOPILOT_VERSION"]
            for cap in (MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                        MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                        MAV.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
                        MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT):
                assert av.capabilities & cap
        p.run_until(lambda q: q.t_ms >= 3300, 400)
        mark = len(p.log)
        p.command(MAV.MAV_CMD_REQUEST_MESSAGE, 242)
        assert p.ack_for(MAV.MAV_CMD_REQUEST_MESSAGE).result == MAV.MAV_RESULT_ACCEPTED
        (home,) = [m for m in p.log[mark:] if m.get_type() == "HOME_POSITION"]
        assert home.latitude == pytest.approx(473977420, abs=100)
        mark = len(p.log)
        conn.mav.timesync_send(0, 123456789)  # a step token too: answered after its step
        p.step(3)
        replies = [m for m in p.log[mark:] if m.get_type() == "TIMESYNC" and m.tc1 != 0]
        assert replies[0].ts1 == 123456789
        assert replies[0].tc1 == pytest.approx(p.t_ms * 1e6, abs=2e7)
        # The FCU's own TIMESYNC requests carry sim time in ns.
        own = [m for m in p.log if m.get_type() == "TIMESYNC" and m.tc1 == 0]
        assert len(own) >= 30


def test_a_timesync_step_token_is_answered_once_its_step_has_been_sent() -> None:
    """A client ticking on the answers to its TIMESYNC tokens (one that commands nothing
    yet) sees each step whole: the answer comes after the streams of the step it started,
    and carries that step's time."""
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        answers = []
        for n in range(1, 30):
            mark = len(p.log)
            conn.mav.timesync_send(0, n)
            answer = p.wait_for(lambda m, n=n: m.get_type() == "TIMESYNC" and m.ts1 == n)
            answers.append(answer.tc1)
            stamps = [m.time_boot_ms for m in p.log[mark:-1] if m.get_type() == "ATTITUDE"]
            if n > 1:  # (the first also has what came before any token)
                assert stamps == [round(answer.tc1 * 1e-6)], (n, stamps, answer.tc1)
        assert answers == [(20 + 10 * k) * 10**6 for k in range(29)]


@pytest.mark.parametrize("together", [True, False], ids=["one-datagram", "two-datagrams"])
def test_a_timesync_after_a_setpoint_rides_with_its_step(together: bool) -> None:
    """A client flying ticks on TIMESYNC answers too: the request after each setpoint is
    no second token (one step per setpoint), and its answer comes after the next step's
    streams, stamped with that step, whether both came in one datagram or two."""
    with running_sim(lockstep=True) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        answers = []
        for n in range(1, 30):
            mark = len(p.log)
            setpoint = conn.mav.set_attitude_target_encode(
                0, 1, 1, p.type_mask, list(p.q), 0.0, 0.0, 0.0, p.thrust)
            request = conn.mav.timesync_encode(0, n)
            if together:
                conn.write(setpoint.pack(conn.mav) + request.pack(conn.mav))
            else:
                conn.mav.send(setpoint)
                conn.mav.send(request)
            answer = p.wait_for(lambda m, n=n: m.get_type() == "TIMESYNC" and m.ts1 == n)
            answers.append(answer.tc1)
            stamps = [m.time_boot_ms for m in p.log[mark:-1] if m.get_type() == "ATTITUDE"]
            if n > 1:
                assert stamps == [round(answer.tc1 * 1e-6)], (n, stamps, answer.tc1)
        steps = [(b - a) * 1e-6 for a, b in itertools.pairwise(answers)]
        assert steps == [10.0] * 28  # one step per setpoint, never two


def test_garbage_datagrams_are_dropped_and_counted() -> None:
    import random
    import socket

    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        p.step(1)
        port = sim.ports["onboard"]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = random.Random(5)
        good = MAV.MAVLink_param_request_read_message(1, 1, b"MPC_THR_HOVER", -1).pack(
            MAV.MAVLink(None, 1, 191))
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        datagrams = [bytes(rng.getrandbits(8) for _ in range(40)), bytes(good[:10]),
                     bytes(bad_crc), b"\xfd" * 3, b""]
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", port))
        mark = len(p.log)
        s.sendto(bytes(good), ("127.0.0.1", port))
        s.close()
        p.step(5)
        assert sim.stats.datagrams_bad == len(datagrams)
        assert len(_param(p, "MPC_THR_HOVER", mark)) == 1
        p.step(20)  # still alive
        assert sim.running


def _scripted_flight(seed: int) -> list[bytes]:
    with running_sim(lockstep=True, seed=seed) as (_sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        p.run_until(lambda q: q.t_ms >= 5000, 300, each=AltitudeHold(-1.0))
        return [bytes(m.get_msgbuf()) for m in p.log]


def test_two_seeded_lockstep_runs_are_identical() -> None:
    a = _scripted_flight(11)
    b = _scripted_flight(11)
    assert len(a) > 1000
    assert a == b
    c = _scripted_flight(12)
    assert c != a


def test_offboard_climb_holds_1_m() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        arm_offboard(p)
        z0 = p.latest["LOCAL_POSITION_NED"].z
        hold = AltitudeHold(z0 - 1.0)
        p.run_until(lambda q: q.t_ms >= 10000, 800, each=hold)
        est, true = [], []
        for _ in range(300):
            hold(p)
            p.step()
            est.append(p.latest["LOCAL_POSITION_NED"].z - z0)
            true.append(float(sim.plant.state.p_ned[2]))
        assert max(abs(z + 1.0) for z in est) < 0.1
        assert max(abs(z + 1.0) for z in true) < 0.2
        assert custom_main_sub(p.heartbeat.custom_mode) == (6, 0)


def test_takeoff_loiter_rtl_and_land_on_the_fcus_own_control() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn, type_mask=NO_SIGNAL_MASK)
        p.start()
        p.run_until(lambda q: q.t_ms >= 3300, 400)
        p.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert p.ack_for(MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == MAV.MAV_RESULT_ACCEPTED
        p.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"),
                  float("nan"), float("nan"))
        assert p.ack_for(MAV.MAV_CMD_NAV_TAKEOFF).result == MAV.MAV_RESULT_ACCEPTED
        p.run_until(lambda q: custom_main_sub(q.heartbeat.custom_mode) == (4, 2), 150)
        p.run_until(lambda q: custom_main_sub(q.heartbeat.custom_mode) == (4, 3), 1500)
        assert float(sim.plant.state.p_ned[2]) == pytest.approx(-2.5, abs=0.3)
        p.command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert p.ack_for(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == MAV.MAV_RESULT_ACCEPTED
        p.run_until(lambda q: custom_main_sub(q.heartbeat.custom_mode) == (4, 5), 150)
        p.step(200)
        p.command(MAV.MAV_CMD_NAV_LAND)
        assert p.ack_for(MAV.MAV_CMD_NAV_LAND).result == MAV.MAV_RESULT_ACCEPTED
        p.run_until(lambda q: q.latest["EXTENDED_SYS_STATE"].landed_state ==
                    MAV.MAV_LANDED_STATE_LANDING, 100)
        p.run_until(lambda q: not q.heartbeat.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, 2500)
        assert custom_main_sub(p.heartbeat.custom_mode) == (4, 6)
        assert sim.plant.on_ground


def _frames(data: bytes) -> list[Any]:
    """The messages of one datagram, parsed on their own (as the daemon does)."""
    dec = mavutil.mavlink.MAVLink(None)
    dec.robust_parsing = True
    return dec.parse_buffer(data) or []


def test_frames_join_whole_into_as_few_datagrams_as_the_limit_allows() -> None:
    frames = [b"a" * 300, b"b" * 300, b"c" * 500, b"d" * 1200]
    assert frames_in_datagrams(frames, limit=1000) == [
        b"a" * 300 + b"b" * 300, b"c" * 500, b"d" * 1200,
    ]  # fmt: skip
    assert frames_in_datagrams(frames, limit=1100) == [
        b"a" * 300 + b"b" * 300 + b"c" * 500, b"d" * 1200,
    ]  # fmt: skip
    assert frames_in_datagrams([]) == []


def test_a_step_goes_out_in_one_datagram_its_timesync_answer_last_mocap_first() -> None:
    """A client that sends its setpoint and TIMESYNC request together gets the next step
    in one datagram ending with the answer, and finds the step's mocap poses (both
    messages of each) already waiting on their own socket when it has read it."""
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(WALL_TIMEOUT_S)
        socks.append(s)
    onboard, mocap = socks
    cfg = SimConfig(
        onboard_port=0, gcs_port=0, mocap_port=0, lockstep=True, gripper=False,
        onboard_target=onboard.getsockname(), gcs_target=None,
        mocap_target=mocap.getsockname(),
    )  # fmt: skip
    enc = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    with Simulator(load_scenario("default"), cfg) as sim:
        first, _ = onboard.recvfrom(65535)  # the first step, sent before any token
        assert any(m.get_type() == "ATTITUDE" for m in _frames(first))
        port = sim.ports["onboard"]
        poses = 0
        for k in range(1, 41):
            token = enc.set_attitude_target_encode(k * 10, 1, 1, NO_SIGNAL_MASK,
                                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)
            request = enc.timesync_encode(0, k)
            onboard.sendto(token.pack(enc) + request.pack(enc), ("127.0.0.1", port))
            data, _ = onboard.recvfrom(65535)
            msgs = _frames(data)
            names = [m.get_type() for m in msgs]
            assert names[-1] == "TIMESYNC" and msgs[-1].ts1 == k, names
            assert "ATTITUDE" in names
            mocap.setblocking(False)  # already there: no wait
            with contextlib.suppress(BlockingIOError):
                while True:
                    got = [m.get_type() for m in _frames(mocap.recvfrom(65535)[0])]
                    assert got and len(got) % 2 == 0
                    assert set(got) == {"ATT_POS_MOCAP", "ODOMETRY"}
                    poses += len(got) // 2
            mocap.setblocking(True)
        onboard.setblocking(False)
        with pytest.raises(BlockingIOError):  # nothing but the one datagram per step
            onboard.recvfrom(65535)
    for s in socks:
        s.close()
    rate_hz = load_scenario("default").noise.mocap.rate_hz
    assert abs(poses - rate_hz * 0.4) <= 2  # 40 steps of 10 ms
