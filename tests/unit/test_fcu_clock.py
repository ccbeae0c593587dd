"""The lock-step clock: a tick per simulator step, on the FCU's own message stamps."""

from __future__ import annotations

import asyncio
import os

os.environ.setdefault("MAVLINK20", "1")
import pytest
from pymavlink.dialects.v20 import common as mav

from sav_offboard.clock import FcuClock

GATE = ("ATTITUDE_QUATERNION", "HIGHRES_IMU")
OPTIONAL = ("LOCAL_POSITION_NED",)


def _step(t_s: float, with_position: bool = True) -> list[mav.MAVLink_message]:
    """The messages one simulator step sends, stamped t_s."""
    ms = round(t_s * 1e3)
    out: list[mav.MAVLink_message] = [
        mav.MAVLink_attitude_quaternion_message(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        mav.MAVLink_highres_imu_message(ms * 1000, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    ]
    if with_position:
        out.insert(1, mav.MAVLink_local_position_ned_message(ms, 0, 0, -1, 0, 0, 0))
    return out


async def _fly(steps: list[tuple[float, bool]], clock: FcuClock) -> list[float]:
    """Lock-step: each step's messages, one by one and a little apart, once the previous
    step's tick has come; the ticks' times."""
    ticks: list[float] = []

    async def feed(t_s: float, with_position: bool) -> None:
        for msg in _step(t_s, with_position):
            await asyncio.sleep(0.001)
            clock.observe(msg)

    for t_s, with_position in steps:
        feeder = asyncio.create_task(feed(t_s, with_position))
        ticks.append(await asyncio.wait_for(clock.next_tick(0.0), 2.0))
        await feeder
    return ticks


def test_a_tick_per_step_once_every_stream_of_it_has_come() -> None:
    clock = FcuClock(GATE, optional=OPTIONAL)
    steps = [(0.01 * k, True) for k in range(1, 6)]
    ticks = asyncio.run(_fly(steps, clock))
    assert ticks == pytest.approx([t for t, _ in steps], abs=1e-9)


def test_a_stopped_optional_stream_is_not_waited_for_and_time_goes_on() -> None:
    clock = FcuClock(GATE, stall_s=0.5, optional=OPTIONAL, optional_grace_s=0.02)
    # the position stops after the 2nd step and comes back at the 6th
    steps = [(0.01 * k, k <= 2 or k >= 6) for k in range(1, 9)]
    ticks = asyncio.run(_fly(steps, clock))
    # no stall: no time added, no step missed
    assert ticks == pytest.approx([t for t, _ in steps], abs=1e-9)
