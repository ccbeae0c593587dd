"""The ArduCopter personality's links: boot on the first TCP client, "ArduPilot Ready",
nothing streamed unasked, exact rates, the heartbeat, a reconnect, UDP, the CLI.

Times are the FCU's own (TIMESYNC replies); wall-clock timeouts only guard against hangs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from tests.sitl.helpers import (
    GUIDED_NOGPS,
    MAV,
    ApPilot,
    client,
    client_port,
    mavutil,
    running_ap_sim,
)


def _count(p: ApPilot, kind: str, start: int) -> int:
    return sum(1 for m in p.log[start:] if m.get_type() == kind)


def test_boots_on_first_connect_and_loses_commands_before_ready() -> None:
    udp = client(source_system=255, source_component=190)
    with running_ap_sim(connect=False, onboard_target=("127.0.0.1", client_port(udp))) \
            as (sim, _):
        time.sleep(0.3)
        assert not sim.booted and sim.t_s == 0.0  # nothing runs before a client
        assert udp.recv_match(blocking=False) is None  # not even a heartbeat
        udp.close()
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sim.ports['tcp']}",
                                          source_system=255, source_component=190)
        try:
            p = ApPilot(conn)
            p.step()
            assert sim.booted
            hb = p.heartbeat
            assert (hb.type, hb.autopilot) == (MAV.MAV_TYPE_QUADROTOR,
                                               MAV.MAV_AUTOPILOT_ARDUPILOTMEGA)
            assert hb.system_status == MAV.MAV_STATE_BOOT and hb.custom_mode == 0
            assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2
            # A mode change before "ArduPilot Ready" is acked ACCEPTED, then lost.
            ack = p.set_mode(GUIDED_NOGPS)
            assert ack.result == MAV.MAV_RESULT_ACCEPTED
            p.wait_ready()
            ready_at = p.t_s
            assert 1.3 <= ready_at <= 1.6
            p.run_for(1.1)
            assert p.heartbeat.custom_mode == 0  # still STABILIZE
            assert p.heartbeat.system_status == MAV.MAV_STATE_STANDBY
            # After Ready the same command works, and the heartbeat shows it at once.
            mark = len(p.log)
            assert p.set_mode(GUIDED_NOGPS).result == MAV.MAV_RESULT_ACCEPTED
            p.step()
            beats = [m for m in p.log[mark:] if m.get_type() == "HEARTBEAT"]
            assert beats and beats[-1].custom_mode == GUIDED_NOGPS
            assert beats[-1].base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert not beats[-1].base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
            # Invalid mode numbers are refused.
            mark = len(p.log)
            assert p.set_mode(99).result == MAV.MAV_RESULT_FAILED
            p.step()
            assert "No such mode 99" in p.texts(mark)
        finally:
            conn.close()


def test_nothing_streams_unasked_then_rates_are_exact() -> None:
    with running_ap_sim() as (_sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        mark = len(p.log)
        p.run_for(3.0)
        kinds = {m.get_type() for m in p.log[mark:]}
        assert kinds <= {"HEARTBEAT", "STATUSTEXT", "TIMESYNC"}
        assert _count(p, "HEARTBEAT", mark) == 3
        # HIGHRES_IMU at 50 Hz: exactly 100 in 2 s of FCU time; zacc near -g at rest.
        assert p.interval(105, 50.0).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        p.run_for(2.0)
        imu = [m for m in p.log[mark:] if m.get_type() == "HIGHRES_IMU"]
        assert len(imu) in (100, 101)
        assert -10.0 < sum(m.zacc for m in imu) / len(imu) < -9.7
        # 300 Hz asks for 3333 us: whole milliseconds, so 3 ms, 333.3 Hz.
        assert p.interval(30, 300.0).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        p.run_for(3.0)
        assert _count(p, "ATTITUDE", mark) in (1000, 1001)
        assert p.interval(105, 0.0).result == MAV.MAV_RESULT_ACCEPTED  # -1: stop
        mark = len(p.log)
        p.run_for(1.0)
        assert _count(p, "HIGHRES_IMU", mark) == 0
        # ODOMETRY is not an ArduPilot stream; an unknown id is denied.
        mark = len(p.log)
        assert p.interval(331, 30.0).result == MAV.MAV_RESULT_DENIED
        assert p.interval(12345, 30.0).result == MAV.MAV_RESULT_DENIED
        assert "No ap_message for mavlink id (331)" in p.texts(mark)
        # No position source yet: LOCAL_POSITION_NED is accepted and never sent.
        assert p.interval(32, 30.0).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        p.run_for(1.0)
        assert _count(p, "LOCAL_POSITION_NED", mark) == 0
        # REQUEST_DATA_STREAM sets a group (EXTRA1: ATTITUDE) at a rate in Hz.
        conn.mav.request_data_stream_send(1, 1, 10, 4, 1)
        p.step()
        mark = len(p.log)
        p.run_for(2.0)
        assert _count(p, "ATTITUDE", mark) in (8, 9)


def test_timesync_every_10_s_and_the_heartbeat_stays_1_hz() -> None:
    with running_ap_sim() as (_sim, conn):
        p = ApPilot(conn)
        p.run_for(21.0)
        own = [m for m in p.log if m.get_type() == "TIMESYNC" and m.tc1 == 0]
        assert len(own) == 2
        assert own[0].ts1 == pytest.approx(10e9, abs=2e7)
        assert own[1].ts1 == pytest.approx(20e9, abs=2e7)
        assert _count(p, "HEARTBEAT", 0) in (21, 22)


def test_rates_survive_a_reconnect_and_two_clients_share_the_link() -> None:
    with running_ap_sim() as (sim, conn):
        p = ApPilot(conn)
        p.wait_ready()
        assert p.interval(74, 20.0).result == MAV.MAV_RESULT_ACCEPTED  # VFR_HUD
        p.step(10)
        port = sim.ports["tcp"]
        second = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254,
                                            source_component=190)
        p.step(20)
        got = [second.recv_match(type="VFR_HUD", blocking=True, timeout=5) for _ in range(3)]
        assert all(m is not None for m in got)
        conn.close()  # the first client leaves; the second one carries on
        q = ApPilot(second)
        mark = len(q.log)
        q.run_for(1.0)
        assert _count(q, "VFR_HUD", mark) in (20, 21)
        assert sim.stats.tcp_clients == 2
        assert sim.running


def test_udp_onboard_link_with_no_wait() -> None:
    with running_ap_sim(transport="udp") as (sim, conn):
        assert sim.booted
        p = ApPilot(conn)
        p.wait_ready()
        assert p.heartbeat.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert p.interval(31, 100.0).result == MAV.MAV_RESULT_ACCEPTED
        mark = len(p.log)
        p.run_for(1.0)
        assert _count(p, "ATTITUDE_QUATERNION", mark) in (100, 101)


def test_cli_ardupilot_prints_the_tcp_port_and_boots_on_connect() -> None:
    cmd = [sys.executable, "-m", "sitl", "--autopilot", "ardupilot", "--tcp-port", "0",
           "--onboard-port", "0", "--gcs-port", "0", "--no-gripper", "--duration", "2",
           "--speed", "4"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    conn = None
    try:
        assert proc.stdout is not None
        port = None
        for _ in range(10):
            line = proc.stdout.readline()
            if "serial0" in line:
                assert "boots on the first client" in line
                port = int(line.split(":")[-1].split(",")[0])
                break
        assert port is not None
        time.sleep(0.5)
        assert proc.poll() is None  # waiting for a client, not running out its duration
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        assert hb is not None and hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
        out, err = proc.communicate(timeout=30)
    finally:
        if conn is not None:
            conn.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped at t=2.000 s" in out
    assert "Traceback" not in err
