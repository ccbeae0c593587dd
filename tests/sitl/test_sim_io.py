"""The runner's other faces: mocap out, vision in, the gripper pty, real-time mode."""

from __future__ import annotations

import math
import time

import pytest
import serial

from tests.sitl.helpers import MAV, Pilot, client, client_port, running_sim


def test_mocap_goes_out_like_a_mocap_bridge_at_its_rate() -> None:
    mocap_rx = client(255, 190)
    try:
        with running_sim(lockstep=True, mocap_target=("127.0.0.1", client_port(mocap_rx))) \
                as (sim, conn):
            p = Pilot(conn)
            p.start()
            msgs = []

            def drain(q: Pilot) -> None:
                while (m := mocap_rx.recv_msg()) is not None:
                    msgs.append(m)

            p.run_until(lambda q: q.t_ms >= 1000, 200, each=drain)
            # The sim waits for the next step now; let what it sent last arrive.
            while (m := mocap_rx.recv_match(blocking=True, timeout=0.2)) is not None:
                msgs.append(m)
            pose = [m for m in msgs if m.get_type() == "ATT_POS_MOCAP"]
            odom = [m for m in msgs if m.get_type() == "ODOMETRY"]
            # 120 Hz source (the scenario's), one second, both messages per sample.
            assert 118 <= len(pose) <= 122 and len(odom) == len(pose)
            o = odom[-1]
            assert o.estimator_type == MAV.MAV_ESTIMATOR_TYPE_MOCAP
            assert (o.frame_id, o.child_frame_id) == (MAV.MAV_FRAME_LOCAL_NED,
                                                       MAV.MAV_FRAME_BODY_FRD)
            assert math.isnan(o.vx)
            # Stamped with the sample's sim time: the latency (8 ms) before its release,
            # which was at most one 120 Hz period before now.
            age_us = sim.t_s * 1e6 - o.time_usec
            assert 8000 - 1 <= age_us <= 8000 + 1e6 / 120 + 1
            assert pose[-1].z == pytest.approx(float(sim.plant.state.p_ned[2]), abs=0.01)
            assert o.get_srcComponent() == 197
    finally:
        mocap_rx.close()


def test_forwarded_mocap_odometry_is_not_fused_but_vision_is() -> None:
    with running_sim(lockstep=True) as (sim, conn):
        p = Pilot(conn)
        p.start()
        for name, value in (("EKF2_EV_CTRL", 3), ("EKF2_HGT_REF", 3), ("EKF2_GPS_CTRL", 0)):
            conn.mav.param_set_send(1, 1, name.encode(),
                                    __import__("struct").unpack(
                                        "<f", __import__("struct").pack("<i", value))[0],
                                    MAV.MAV_PARAM_TYPE_INT32)
        p.step(2)
        nan = math.nan

        def mocap_odometry(q: Pilot) -> None:
            conn.mav.odometry_send(int(q.t_ms * 1000), MAV.MAV_FRAME_LOCAL_NED,
                                   MAV.MAV_FRAME_BODY_FRD, 2.0, 0.0, 0.0, [1, 0, 0, 0],
                                   nan, nan, nan, nan, nan, nan, [nan] * 21, [nan] * 21, 0,
                                   MAV.MAV_ESTIMATOR_TYPE_MOCAP, 100)

        p.run_until(lambda q: q.t_ms >= 4000, 500, each=mocap_odometry)
        assert sim.face.counters.mocap_unfused > 300
        assert not sim.fcu.estimator.xy_valid  # no GPS, mocap topic is not fused

        def vision(q: Pilot) -> None:
            conn.mav.vision_position_estimate_send(int(q.t_ms * 1000), 2.0, 0.0, 0.0,
                                                   0.0, 0.0, 0.0)

        p.run_until(lambda q: q.t_ms >= 5000, 200, each=vision)
        lp = p.latest["LOCAL_POSITION_NED"]
        assert lp.x == pytest.approx(2.0, abs=0.05)
        assert sim.fcu.estimator.xy_valid


def test_gripper_pty_answers_while_the_sim_runs_in_real_time(tmp_path) -> None:
    link = tmp_path / "gripper"
    with running_sim(gripper=True, gripper_link=str(link), speed=2.0) as (sim, conn):
        assert sim.gripper_path == str(link)
        with serial.Serial(str(link), 115200, timeout=0.2) as port:
            port.write(b"VERSION\n")
            deadline = time.monotonic() + 5.0
            line = b""
            while time.monotonic() < deadline and not line.startswith(b"VERSION"):
                line = port.readline()
            assert line.startswith(b"VERSION")
            port.write(b"PWM 1600\n")
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and not line.startswith(b"OK"):
                line = port.readline()
            assert line.strip() == b"OK 1600"
        # Real time: sim time advances with nobody sending setpoints.
        hb = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5.0)
        assert hb is not None
        t0 = hb.time_boot_ms
        hb = None
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            m = conn.recv_match(type="ATTITUDE", blocking=True, timeout=1.0)
            if m is not None and m.time_boot_ms > t0 + 500:
                hb = m
                break
        assert hb is not None
    assert not link.exists()
