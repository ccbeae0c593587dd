"""MAVSDK (the ``mavsdk`` package 4.x) takes the simulator for a PX4 and flies it.

mavsdk 4.x is the native binding: it loads the bundled ``libcmavsdk.so`` in-process
through ctypes; there is no separate ``mavsdk_server`` binary any more (that was the
gRPC wrapper up to 3.x, now ``mavsdk-grpc``). The simulator runs in real time here
(MAVSDK's own timeouts are on the wall clock); assertions are on states, never on
wall-clock durations.
"""

from __future__ import annotations

import asyncio
import math
import socket
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any, TypeVar

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mocap import MocapAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mocap import (  # noqa: E402
    AngleBody,
    Covariance,
    Odometry,
    PositionBody,
    Quaternion,
    VisionPositionEstimate,
)
from mavsdk.plugins.offboard import Attitude  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

from sitl.scenario import load_scenario  # noqa: E402
from sitl.sim import SimConfig, Simulator  # noqa: E402

T = TypeVar("T")
pytestmark = pytest.mark.timeout(180)


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


async def first(gen: AsyncIterator[T], pred: Callable[[T], bool] = lambda _: True,
                timeout_s: float = 30.0) -> T:
    """The first item of a MAVSDK subscription that satisfies ``pred``."""
    async def scan() -> T:
        async for item in gen:
            if pred(item):
                return item
        raise AssertionError("subscription ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await gen.aclose()


async def eventually(check: Callable[[], Awaitable[bool]], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not await check():
        assert time.monotonic() < deadline, "condition not reached"
        await asyncio.sleep(0.1)


async def fly(sim: Simulator, port: int) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK did not discover the vehicle"
        seen["autopilot"] = await system.autopilot_type()
        tel = TelemetryAsync(system)
        param = ParamAsync(system)
        mocap = MocapAsync(system)
        offboard = OffboardAsync(system)
        action = ActionAsync(system)

        health = await first(tel.subscribe_health(),
                             lambda h: h.is_local_position_ok and h.is_armable)
        seen["health"] = health
        seen["home_ok"] = (await first(tel.subscribe_health(),
                                       lambda h: h.is_home_position_ok)).is_home_position_ok
        seen["position"] = await first(tel.subscribe_position())
        seen["attitude"] = await first(tel.subscribe_attitude_euler())
        seen["battery"] = await first(tel.subscribe_battery())
        seen["landed"] = await first(tel.subscribe_landed_state())
        seen["mode"] = await first(tel.subscribe_flight_mode())
        seen["imu"] = await first(tel.subscribe_imu())

        # Parameters: an INT32 (bytewise on the wire) and a REAL32, get and set.
        seen["obl_before"] = await param.get_param_int("COM_OBL_RC_ACT")
        await param.set_param_int("COM_OBL_RC_ACT", 4)
        seen["obl_after"] = await param.get_param_int("COM_OBL_RC_ACT")
        seen["hover"] = await param.get_param_float("MPC_THR_HOVER")
        await param.set_param_float("MPC_LAND_SPEED", 0.8)
        seen["land_speed"] = await param.get_param_float("MPC_LAND_SPEED")
        await param.set_param_int("EKF2_EV_CTRL", 0b11)
        await param.set_param_int("EKF2_HGT_REF", 3)

        # Mocap: MAVSDK's Odometry is typed MOCAP by default (PX4 does not fuse it);
        # VisionPositionEstimate is what EKF2 fuses.
        odo = Odometry(frame_id=Odometry.MavFrame.LOCAL_FRD,
                       position_body=mavsdk.plugins.mocap.PositionBody(5.0, 5.0, -0.2),
                       q=Quaternion(1.0, 0.0, 0.0, 0.0),
                       pose_covariance=Covariance([math.nan]),
                       velocity_covariance=Covariance([math.nan]),
                       estimator_type=Odometry.MavEstimatorType.MOCAP)
        for _ in range(10):
            await mocap.set_odometry(odo)
            await asyncio.sleep(0.02)
        seen["unfused_after_mocap_odometry"] = sim.face.counters.mocap_unfused
        seen["vision_after_mocap_odometry"] = sim.face.counters.vision

        async def send_vision(stop: asyncio.Event) -> None:
            while not stop.is_set():
                st = sim.plant.state
                await mocap.set_vision_position_estimate(VisionPositionEstimate(
                    position_body=PositionBody(float(st.p_ned[0]) + 0.5,
                                               float(st.p_ned[1]), float(st.p_ned[2])),
                    angle_body=AngleBody(0.0, 0.0, 0.0),
                    pose_covariance=Covariance([math.nan])))
                await asyncio.sleep(0.03)

        stop_vision = asyncio.Event()
        vision_task = asyncio.create_task(send_vision(stop_vision))
        await first(tel.subscribe_position_velocity_ned(),
                    lambda pv: abs(pv.position.north_m - 0.5) < 0.05, timeout_s=20.0)
        seen["vision_fused"] = True

        # Offboard climb on attitude setpoints, as with a real PX4.
        hover = seen["hover"]
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        await first(tel.subscribe_flight_mode(), lambda fm: fm == FlightMode.OFFBOARD, 10.0)
        await action.arm()
        z0 = (await first(tel.subscribe_position_velocity_ned())).position.down_m
        integral = 0.0
        t_end = time.monotonic() + 25.0
        held = 0
        async for pv in tel.subscribe_position_velocity_ned():
            err = pv.position.down_m - (z0 - 1.0)
            integral = max(-3.0, min(3.0, integral + err * 0.033))
            thrust = hover + 0.12 * err + 0.06 * integral + 0.15 * pv.velocity.down_m_s
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, max(0.0, min(1.0, thrust))))
            held = held + 1 if abs(err) < 0.1 else 0
            if held > 60 or time.monotonic() > t_end:
                break
        seen["climb_err"] = err
        seen["in_air"] = await first(tel.subscribe_landed_state())

        await action.land()
        await first(tel.subscribe_flight_mode(), lambda fm: fm == FlightMode.LAND, 10.0)
        await first(tel.subscribe_armed(), lambda armed: not armed, timeout_s=40.0)
        seen["landed_after"] = await first(tel.subscribe_landed_state())
        stop_vision.set()
        await vision_task
    return seen


def test_mavsdk_discovers_reads_sets_sends_mocap_flies_and_lands() -> None:
    port = free_udp_port()
    cfg = SimConfig(onboard_port=0, gcs_port=0, mocap_port=0,
                    onboard_target=("127.0.0.1", port), gcs_target=None,
                    mocap_target=None, gripper=False)
    sim = Simulator(load_scenario("default"), cfg).start()
    try:
        seen = asyncio.run(fly(sim, port))
    finally:
        sim.stop()
    assert seen["autopilot"] == Autopilot.PX4
    h = seen["health"]
    assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
    assert h.is_local_position_ok and h.is_armable and seen["home_ok"]
    assert seen["position"].latitude_deg == pytest.approx(47.397742, abs=1e-3)
    assert abs(seen["attitude"].roll_deg) < 5
    assert seen["battery"].voltage_v > 14.0
    assert seen["landed"] == LandedState.ON_GROUND
    assert seen["mode"] == FlightMode.HOLD
    assert seen["imu"].acceleration_frd.down_m_s2 == pytest.approx(-9.8, abs=1.5)
    assert (seen["obl_before"], seen["obl_after"]) == (0, 4)
    assert seen["hover"] == pytest.approx(0.5)
    assert seen["land_speed"] == pytest.approx(0.8)
    assert seen["unfused_after_mocap_odometry"] >= 5
    assert seen["vision_after_mocap_odometry"] == 0
    assert seen["vision_fused"]
    assert abs(seen["climb_err"]) < 0.15
    assert seen["in_air"] == LandedState.IN_AIR
    assert seen["landed_after"] == LandedState.ON_GROUND
