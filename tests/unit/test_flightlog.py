"""Flight log: .tlog read back by pymavlink, controller CSV read back, the drain task."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sav_offboard.control.types import (
    AttitudeThrustCommand,
    CommandStatus,
    ReferenceSample,
    VehicleState,
)
from sav_offboard.frames import euler_to_quat
from sav_offboard.logs.flightlog import (
    CONTROLLER_COLUMNS,
    ControllerRecord,
    DriverTimes,
    FlightLog,
    read_controller_log,
)
from sav_offboard.logs.plot import PlotError, plot_flight

T0_UNIX_S = 1_733_990_400.0  # 2024-12-12 08:00:00 UTC


def _packets() -> list[tuple[bytes, float, str]]:
    """Raw MAVLink 2 packets from two senders, as they would cross the wire."""
    fcu = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    companion = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    out: list[tuple[bytes, float, str]] = []
    for i in range(50):
        t = T0_UNIX_S + 0.01 * i
        if i % 10 == 0:
            hb = fcu.heartbeat_encode(2, 12, 157, 6 << 16, 4)
            out.append((hb.pack(fcu), t, "HEARTBEAT"))
        att = companion.set_attitude_target_encode(
            i, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.25 + 0.001 * i
        )
        out.append((att.pack(companion), t + 0.001, "SET_ATTITUDE_TARGET"))
    return out


def test_tlog_is_read_back_by_pymavlink(tmp_path: Path) -> None:
    packets = _packets()
    with FlightLog(tmp_path / "f") as log:
        for data, t, _ in packets:
            log.record_mavlink(data, t)
        assert log.pending == len(packets)
    conn = mavutil.mavlink_connection(str(tmp_path / "f" / "mavlink.tlog"))
    got = []
    while (msg := conn.recv_match()) is not None:
        got.append(msg)
    assert [m.get_type() for m in got] == [name for _, _, name in packets]
    for m, (_, t, _) in zip(got, packets, strict=True):
        assert m._timestamp == pytest.approx(t, abs=2e-6)
    thrusts = [m.thrust for m in got if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert thrusts == pytest.approx([0.25 + 0.001 * i for i in range(50)], abs=1e-6)
    assert {m.get_srcComponent() for m in got} == {1, 191}


def _record(i: int, rng: np.random.Generator) -> ControllerRecord:
    t = 0.01 * i
    state = VehicleState(
        p_ned=rng.normal(size=3), v_ned=rng.normal(size=3), q_ned_frd=euler_to_quat(0.1, -0.2, 0.3)
    )
    ref = ReferenceSample(t, rng.normal(size=3), rng.normal(size=3), np.zeros(3))
    status = CommandStatus.OK if i % 7 else CommandStatus.SOLVER_FAILED
    cmd = AttitudeThrustCommand(0.01 * i, -0.02, 0.3, 0.31, 9.8, status, 2.2e-4)
    return ControllerRecord(
        t_s=t,
        state=state,
        reference=ref,
        d_ned=np.array([0.0, 0.1, 1.0 + 0.001 * i]),
        command=cmd,
        observer_on=i >= 20,
        mission_state="TAKEOFF" if i < 20 else "GRASP",
        failsafe="" if i < 40 else "MOCAP_LOST",
        gripper_pwm_us=1600.0,
        gripper_p_kpa=float("nan") if i == 0 else 40.0 + i,
        att_source="mocap" if i < 50 else "fcu",
        fcu_tilt_frd=(0.03, -0.001 * i) if i < 50 else (0.0, 0.0),
    )


def test_controller_log_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    records = [_record(i, rng) for i in range(60)]
    log = FlightLog(tmp_path)
    for r in records:
        log.record_controller(r)
    log.close()
    header = (tmp_path / "controller.csv").read_text().splitlines()[0]
    assert header.split(",") == list(CONTROLLER_COLUMNS)
    cols = read_controller_log(tmp_path)  # a directory resolves to its controller.csv
    assert set(cols) == set(CONTROLLER_COLUMNS)
    assert len(cols["t_s"]) == 60
    np.testing.assert_allclose(cols["t_s"], [r.t_s for r in records], atol=1e-6)
    np.testing.assert_allclose(cols["p_e_m"], [r.state.p_ned[1] for r in records], atol=1e-6)
    np.testing.assert_allclose(
        cols["ref_v_d_m_s"], [r.reference.v_ned[2] for r in records], atol=1e-6
    )
    np.testing.assert_allclose(cols["d_d_m_s2"], [r.d_ned[2] for r in records], atol=1e-6)
    np.testing.assert_allclose(cols["q_w"], euler_to_quat(0.1, -0.2, 0.3)[0], atol=1e-6)
    assert cols["solve_time_s"][1] == pytest.approx(2.2e-4, abs=1e-6)
    assert cols["observer_on"].tolist() == [0.0] * 20 + [1.0] * 40
    assert np.isnan(cols["gripper_p_kpa"][0]) and cols["gripper_p_kpa"][5] == 45.0
    assert cols["mission_state"][0] == "TAKEOFF" and cols["mission_state"][59] == "GRASP"
    assert cols["status"][0] == "SOLVER_FAILED" and cols["status"][1] == "OK"
    assert cols["failsafe"][39] == "" and cols["failsafe"][40] == "MOCAP_LOST"
    assert cols["att_source"].tolist() == ["mocap"] * 50 + ["fcu"] * 10
    np.testing.assert_allclose(cols["fcu_tilt_x_rad"], [r.fcu_tilt_frd[0] for r in records])
    np.testing.assert_allclose(cols["fcu_tilt_y_rad"], [r.fcu_tilt_frd[1] for r in records])


def test_phase_times_are_the_last_columns(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    log = FlightLog(tmp_path)
    log.record_controller(_record(0, rng))  # a driver that measured nothing
    timed = dataclasses.replace(_record(1, rng), observer_time_s=4.2e-5, mission_time_s=1e-5)
    log.record_controller(timed, DriverTimes(inputs_s=3e-4, send_s=2.5e-4, log_s=5e-5,
                                             tick_s=1.9e-3))  # fmt: skip
    log.close()
    header = (tmp_path / "controller.csv").read_text().splitlines()[0].split(",")
    # appended after the name columns, and later ones after them: older readers keep
    # their places
    assert header[header.index("failsafe") + 1 :] == [
        "inputs_time_s", "observer_time_s", "mission_time_s", "send_time_s", "log_time_s",
        "tick_time_s", "att_source", "fcu_tilt_x_rad", "fcu_tilt_y_rad",
    ]  # fmt: skip
    cols = read_controller_log(tmp_path)
    assert np.isnan(cols["tick_time_s"][0]) and np.isnan(cols["observer_time_s"][0])
    assert cols["inputs_time_s"][1] == pytest.approx(3e-4, abs=1e-9)
    assert cols["observer_time_s"][1] == pytest.approx(4.2e-5, abs=1e-9)
    assert cols["mission_time_s"][1] == pytest.approx(1e-5, abs=1e-9)
    assert cols["send_time_s"][1] == pytest.approx(2.5e-4, abs=1e-9)
    assert cols["log_time_s"][1] == pytest.approx(5e-5, abs=1e-9)
    assert cols["tick_time_s"][1] == pytest.approx(1.9e-3, abs=1e-9)


def test_an_older_log_reads_with_phase_times_unknown(tmp_path: Path) -> None:
    path = tmp_path / "controller.csv"
    path.write_text("t_s,solve_time_s,mission_state\n0.0,0.0005,HOVER\n")
    cols = read_controller_log(path)
    assert np.isnan(cols["tick_time_s"]).all() and len(cols["send_time_s"]) == 1
    assert cols["att_source"].tolist() == [""]


def test_a_log_written_before_the_attitude_columns_reads_with_them_unknown(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    log = FlightLog(tmp_path)
    for i in range(3):
        log.record_controller(_record(i, rng))
    log.close()
    path = tmp_path / "controller.csv"
    rows = path.read_text().splitlines()
    path.write_text("".join(r.rsplit(",", 3)[0] + "\n" for r in rows))  # as written before
    cols = read_controller_log(path)
    assert len(cols["t_s"]) == 3 and cols["att_source"].tolist() == ["", "", ""]
    assert np.isnan(cols["fcu_tilt_x_rad"]).all() and np.isnan(cols["fcu_tilt_y_rad"]).all()
    assert cols["mission_state"].tolist() == ["TAKEOFF"] * 3


def test_truncated_last_row_is_skipped(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    log = FlightLog(tmp_path)
    for i in range(3):
        log.record_controller(_record(i, rng))
    log.close()
    path = tmp_path / "controller.csv"
    path.write_text(path.read_text() + "0.03,1.0,2.0")  # a crash mid-row
    assert len(read_controller_log(path)["t_s"]) == 3


def test_full_batch_drops_and_counts(tmp_path: Path) -> None:
    log = FlightLog(tmp_path, max_pending=5)
    rng = np.random.default_rng(2)
    for i in range(8):
        log.record_controller(_record(i, rng))
        log.record_mavlink(b"\xfd", T0_UNIX_S)
    assert log.dropped_controller == 3 and log.dropped_mavlink == 3
    assert log.drain() == 10
    log.close()
    assert len(read_controller_log(tmp_path)["t_s"]) == 5


def test_create_names_flights_by_utc_start(tmp_path: Path) -> None:
    a = FlightLog.create(tmp_path, T0_UNIX_S)
    b = FlightLog.create(tmp_path, T0_UNIX_S)
    assert a.directory.name == "flight-20241212-080000"
    assert b.directory.name == "flight-20241212-080000-1"
    a.close()
    b.close()


def test_log_task_drains_while_loop_records_and_flushes_on_cancel(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    packets = _packets()

    async def fly() -> tuple[int, int]:
        log = FlightLog(tmp_path)
        task = asyncio.create_task(log.run(period_s=0.01))
        written_midway = 0
        for i, (data, t, _) in enumerate(packets):
            log.record_mavlink(data, t)
            log.record_controller(_record(i, rng))
            await asyncio.sleep(0.001)
            if i == len(packets) // 2:
                await asyncio.sleep(0.05)  # give the drain task a turn
                written_midway = (tmp_path / "controller.csv").stat().st_size
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        return written_midway, log.pending

    midway, pending = asyncio.run(fly())
    assert midway > 0  # the task wrote during the flight, not only at the end
    assert pending == 0
    assert len(read_controller_log(tmp_path)["t_s"]) == len(packets)
    conn = mavutil.mavlink_connection(str(tmp_path / "mavlink.tlog"))
    n = 0
    while conn.recv_match() is not None:
        n += 1
    assert n == len(packets)


def test_plot_flight_writes_pngs(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    log = FlightLog(tmp_path / "flight")
    for i in range(300):
        log.record_controller(_record(i, rng))
    log.close()
    written = plot_flight(tmp_path / "flight", tmp_path / "plots")
    names = sorted(p.name for p in written)
    assert names == ["commands.png", "disturbance.png", "errors.png", "mission.png",
                     "solve_time.png", "tracking.png"]
    for p in written:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_plot_flight_refuses_an_empty_log(tmp_path: Path) -> None:
    FlightLog(tmp_path).close()
    with pytest.raises(PlotError, match="no rows"):
        plot_flight(tmp_path, tmp_path / "plots")
