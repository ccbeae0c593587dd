"""The flight-controller link: newest samples, commands with acks, parameters.

Over a ``MavConnection`` (``sav_offboard.links.mavlink``) this keeps the newest sample of each
message the daemon needs in a "latest value" slot, turns COMMAND_ACK and PARAM_VALUE into
awaited results with retries and timeouts, and learns the autopilot (and so its flavour)
from the heartbeat. Telemetry that is not sane (``links.fcu_sanity``: non-finite, out of
range, stamps going back) is dropped and counted before it reaches a slot.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from sav_offboard.errors import SavError
from sav_offboard.frames import FloatArray
from sav_offboard.links.clock_offset import ClockOffset
from sav_offboard.links.fcu_sanity import TelemetryKind, TelemetrySanity
from sav_offboard.links.flavour import Flavour, flavour_for
from sav_offboard.links.mavlink import LinkCounters, MavConnection, mavlink
from sav_offboard.links.signing import Signing
from sav_offboard.params.transfer import ParamValueMsg, ReadNames, RetryPolicy

log = logging.getLogger(__name__)

_TEXTS_KEPT = 200
_TIMESYNC_KEPT = 16
"""Our latest TIMESYNC requests an answer may answer (1.6 s of them in real time)."""


class FcuError(SavError, RuntimeError):
    """A command or request the flight controller did not answer or refused."""


class FcuSetupError(FcuError):
    """The flight controller is set up so that the daemon must not fly it (a parameter,
    the wrong autopilot): the message names what and how to fix it."""


@dataclass
class Sample:
    """A value and when it arrived (local monotonic seconds) and was taken (FCU seconds)."""

    value: Any
    t_local_s: float
    t_fcu_s: float


@dataclass
class VehicleTelemetry:
    """The newest of each message the daemon reads, with arrival times."""

    heartbeat: Sample | None = None
    attitude_q: Sample | None = None
    local_position: Sample | None = None
    imu_a_frd: Sample | None = None
    landed_state: Sample | None = None
    sys_status: Sample | None = None

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.value.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self) -> int | None:
        hb = self.heartbeat
        return None if hb is None else int(hb.value.custom_mode)

    @property
    def prearm_ok(self) -> bool:
        """The autopilot's own pre-arm checks pass (SYS_STATUS's PREARM_CHECK health bit;
        True when it does not report the bit, False before any SYS_STATUS)."""
        st = self.sys_status
        if st is None:
            return False
        if not st.value.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK:
            return True
        return bool(st.value.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)


T = TypeVar("T")


class FcuLink:
    """A MAVLink connection to one flight controller.

    url: a pymavlink connection string. source ids default to the vehicle's system id 1
    and MAV_COMP_ID_ONBOARD_COMPUTER (191): PX4 only counts an onboard controller's
    heartbeat if its system id is the vehicle's. ``on_packet(bytes, sent)`` sees every
    packet both ways (the flight log's tlog). ``signing``: sign the link
    (``links.signing``).
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int = 1,
        source_component: int = 191,
        target_system: int = 1,
        on_packet: Callable[[bytes, bool], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
        signing: Signing | None = None,
    ) -> None:
        self.target_system = target_system
        self._sleep = sleep
        self.telemetry = VehicleTelemetry()
        self.flavour: Flavour | None = None
        self.on_imu: Callable[[Sample], None] | None = None
        """Called with each HIGHRES_IMU sample taken (the mocap gate's prediction)."""
        self.last_message_t_s = -math.inf
        self.clock = ClockOffset()
        """Local clock minus FCU clock, drift followed (``clock.offset_s``)."""
        self._last_stamp_s = -math.inf
        self.fcu_time_s = -math.inf
        """The newest FCU time stamp seen (s since its boot), from streams and TIMESYNC."""
        self.texts_seen: set[str] = set()
        """Every STATUSTEXT seen (the first few hundred)."""
        self.sanity = TelemetrySanity()
        """Telemetry dropped as insane (non-finite, out of range, stamps going back), and
        TIMESYNC answers to no request of ours."""
        self._timesync_ts1: deque[int] = deque(maxlen=_TIMESYNC_KEPT)
        self.connection = MavConnection(
            url,
            self._handle,
            source_system=source_system,
            source_component=source_component,
            on_packet=on_packet,
            signing=signing,
        )
        self._clock = clock
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ack_waiters: dict[int, asyncio.Future[int]] = {}
        self._param_waiters: dict[str, asyncio.Future[ParamValueMsg]] = {}
        self._message_waiters: list[tuple[str, asyncio.Future[Any]]] = []
        self._listeners: list[Callable[[Any], None]] = []

    @property
    def counters(self) -> LinkCounters:
        return self.connection.counters

    @property
    def mav(self) -> Any:
        """pymavlink's encoder of this link (``mav.xxx_send(...)``)."""
        return self.connection.mav

    async def _within(self, fut: asyncio.Future[T], timeout_s: float) -> T:
        """The future's result, or TimeoutError once ``sleep(timeout_s)`` has passed."""
        if self._sleep is asyncio.sleep:
            return await asyncio.wait_for(fut, timeout_s)
        timer = asyncio.ensure_future(self._sleep(timeout_s))
        try:
            await asyncio.wait((fut, timer), return_when=asyncio.FIRST_COMPLETED)
        finally:
            timer.cancel()
        if not fut.done():
            fut.cancel()
            raise TimeoutError
        return fut.result()

    def open(self) -> None:
        """Open the connection and start reading it on the running loop."""
        self._loop = asyncio.get_running_loop()
        self.connection.open()

    def close(self) -> None:
        """Stop reading and close; pending requests fail with FcuError."""
        self.connection.close()
        pending: list[asyncio.Future[Any]] = [*self._ack_waiters.values()]
        pending += self._param_waiters.values()
        for fut in pending:
            if not fut.done():
                fut.set_exception(FcuError("link closed"))

    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every message from the flight controller."""
        self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[Any], None]) -> None:
        """Stop calling a callback given to ``add_listener``."""
        self._listeners.remove(callback)

    # -- receiving --------------------------------------------------------------
    def _handle(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.target_system:
            self.counters.foreign += 1
            return
        self.last_message_t_s = self._clock()
        mtype = msg.get_type()
        now = self._clock()
        tel = self.telemetry
        if mtype == "HEARTBEAT":
            if msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
                return
            if self.flavour is None:
                try:
                    self.flavour = flavour_for(msg.autopilot)
                except ValueError as exc:
                    log.error("fcu link: %s", exc)
                    return
            tel.heartbeat = Sample(msg, now, math.nan)
        elif mtype == "ATTITUDE_QUATERNION":
            q = np.array([msg.q1, msg.q2, msg.q3, msg.q4])
            t_fcu_s = msg.time_boot_ms * 1e-3
            if self._sane(TelemetryKind.ATTITUDE, q, t_fcu_s, now):
                tel.attitude_q = self._stamped(q, now, t_fcu_s)
        elif mtype == "LOCAL_POSITION_NED":
            pv = np.array([msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz])
            t_fcu_s = msg.time_boot_ms * 1e-3
            if self._sane(TelemetryKind.LOCAL_POSITION, pv, t_fcu_s, now):
                tel.local_position = self._stamped(pv, now, t_fcu_s)
        elif mtype == "HIGHRES_IMU":
            a = np.array([msg.xacc, msg.yacc, msg.zacc])
            t_fcu_s = msg.time_usec * 1e-6
            if self._sane(TelemetryKind.IMU, a, t_fcu_s, now):
                tel.imu_a_frd = self._stamped(a, now, t_fcu_s)
                if self.on_imu is not None:
                    self.on_imu(tel.imu_a_frd)
        elif mtype == "EXTENDED_SYS_STATE":
            tel.landed_state = Sample(int(msg.landed_state), now, math.nan)
        elif mtype == "SYS_STATUS":
            tel.sys_status = Sample(msg, now, math.nan)
        elif mtype == "STATUSTEXT":
            text = str(msg.text).rstrip("\0")
            if len(self.texts_seen) < _TEXTS_KEPT:
                self.texts_seen.add(text)
            log.info("fcu: %s", text)
        elif mtype == "TIMESYNC":
            if msg.tc1 > 0:  # an answer: tc1 is the FCU's time, ns, ts1 our request's
                if msg.ts1 not in self._timesync_ts1:
                    # the answer mirrors the request's ts1 (MAVLink's Time Synchronization
                    # Protocol, services/timesync_v1.md; PX4 lib/timesync, ArduPilot
                    # GCS_MAVLINK::handle_timesync): this one answers nothing we asked
                    self.sanity.dropped += 1
                    self.sanity.why = f"timesync: ts1 {msg.ts1} answers no request of ours"
                    return
                self.fcu_time_s = max(self.fcu_time_s, msg.tc1 * 1e-9)
        elif mtype == "COMMAND_ACK":
            fut = self._ack_waiters.get(int(msg.command))
            if fut is not None and not fut.done():
                fut.set_result(int(msg.result))
        elif mtype == "PARAM_VALUE":
            name = str(msg.param_id).rstrip("\0")
            pfut = self._param_waiters.get(name)
            if pfut is not None and not pfut.done():
                pfut.set_result(ParamValueMsg.from_mavlink(msg))
        for want, mfut in list(self._message_waiters):
            if want == mtype and not mfut.done():
                mfut.set_result(msg)
        for listener in self._listeners:
            listener(msg)

    def _sane(self, kind: TelemetryKind, value: FloatArray, t_fcu_s: float, now: float) -> bool:
        """Is the sample (arrived at ``now``, s) fit for the core? Dropped and counted
        (``sanity``) when not."""
        why = self.sanity.check(kind, value, t_fcu_s, now)
        if why is not None:
            log.debug("fcu link: dropped: %s", why)
        return why is None

    def _stamped(self, value: Any, arrival_s: float, t_fcu_s: float) -> Sample:
        """A sample with its FCU time stamp mapped to the local clock.

        The offset local - FCU follows the lower envelope of arrival - stamp and the
        drift between the clocks (``ClockOffset``); it starts again when the stamps go
        back (a reboot).
        """
        if t_fcu_s < self._last_stamp_s - 1.0:  # stamps went back: the FCU rebooted
            self.clock.reset()
        self._last_stamp_s = t_fcu_s
        self.fcu_time_s = t_fcu_s if t_fcu_s < self.fcu_time_s - 1.0 else max(
            self.fcu_time_s, t_fcu_s
        )
        self.clock.observe(arrival_s, t_fcu_s)
        return Sample(value, arrival_s, t_fcu_s)

    @property
    def clock_offset_s(self) -> float | None:
        """Local clock minus FCU clock now, s (None before the first stamped message)."""
        return self.clock.offset_s

    def fcu_to_local(self, t_fcu_s: float) -> float:
        """An FCU time stamp (s since its boot) on the local clock (s); NaN before the
        first stamped message."""
        offset = self.clock.offset_s
        return math.nan if offset is None else t_fcu_s + offset

    # -- sending ----------------------------------------------------------------
    def send_heartbeat(self) -> None:
        """The companion computer's 1 Hz heartbeat (MAV_TYPE_ONBOARD_CONTROLLER)."""
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
            mavlink.MAV_AUTOPILOT_INVALID,
            0,
            0,
            mavlink.MAV_STATE_ACTIVE,
        )

    def send_attitude_target(
        self, time_boot_ms: int, q_ned_frd: FloatArray, thrust_norm: float
    ) -> None:
        """SET_ATTITUDE_TARGET with an attitude (4,), w first, and scalar normalised thrust.

        Body rates ignored (type_mask 7): PX4 and ArduPilot then track the attitude. The
        scalar thrust, not thrust_body: pymavlink's common dialect lacks that extension.
        """
        self.mav.set_attitude_target_send(
            int(time_boot_ms) & 0xFFFFFFFF,
            self.target_system,
            mavlink.MAV_COMP_ID_AUTOPILOT1,
            0b0000_0111,
            [float(v) for v in q_ned_frd],
            0.0,
            0.0,
            0.0,
            float(min(1.0, max(0.0, thrust_norm))),
        )

    def send_vision_position(
        self, t_usec: int, p_ned: FloatArray, roll_rad: float, pitch_rad: float, yaw_rad: float
    ) -> None:
        """VISION_POSITION_ESTIMATE (what EKF2 fuses as external vision): m, rad, NED."""
        self.mav.vision_position_estimate_send(
            int(t_usec),
            float(p_ned[0]),
            float(p_ned[1]),
            float(p_ned[2]),
            float(roll_rad),
            float(pitch_rad),
            float(yaw_rad),
        )

    def send_timesync(self, now_s: float) -> None:
        """A TIMESYNC request (tc1 0, ts1 our time in ns); the FCU answers with its time
        and our ts1, which an answer must carry to be taken."""
        ts1 = int(now_s * 1e9) if math.isfinite(now_s) else 0
        self._timesync_ts1.append(ts1)
        self.mav.timesync_send(0, ts1)

    def send_ekf_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: where the EKF's local frame is on the globe (WGS84 deg,
        AMSL m); an EKF without GPS needs it to use external navigation."""
        self.mav.set_gps_global_origin_send(
            self.target_system, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1e3)
        )

    def send_command(self, command: int, *params: float) -> None:
        """COMMAND_LONG to the autopilot with up to 7 parameters, no wait."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.mav.command_long_send(
            self.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, command, 0, *p
        )

    async def command(
        self, command: int, *params: float, timeout_s: float = 1.0, retries: int = 3
    ) -> int:
        """Send a COMMAND_LONG and return the MAV_RESULT of its COMMAND_ACK.

        Retries a lost command ``retries`` times; raises FcuError when no ack comes.
        """
        assert self._loop is not None
        for attempt in range(retries + 1):
            fut: asyncio.Future[int] = self._loop.create_future()
            self._ack_waiters[command] = fut
            self.send_command(command, *params)
            try:
                return await self._within(fut, timeout_s)
            except TimeoutError:
                log.info("fcu link: no ack for command %d (try %d)", command, attempt + 1)
            finally:
                self._ack_waiters.pop(command, None)
        raise FcuError(f"command {command}: no COMMAND_ACK after {retries + 1} tries")

    async def read_param(self, name: str, timeout_s: float = 1.0, retries: int = 3) -> float:
        """PARAM_REQUEST_READ by name, sent again every ``timeout_s`` (s) without a reply,
        ``retries`` times; the value decoded with the autopilot's encoding. FcuError when
        the autopilot is not identified yet or never answers."""
        assert self._loop is not None
        if self.flavour is None:
            raise FcuError(f"parameter {name}: autopilot not identified yet")
        policy = RetryPolicy(timeout_s=timeout_s, retries=retries, window=1)
        reading = ReadNames([name], self.flavour.param_encoding, policy)
        # The machine's time is what the waits below measured: each one a whole timeout
        # when nothing comes, so the retries keep the simulated time in lock-step.
        now_s = 0.0
        answered = False
        reading.start(now_s)
        while True:
            for req in reading.poll(now_s):
                self.mav.param_request_read_send(
                    self.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, req.name.encode(),
                    req.index,
                )
            deadline_s = reading.next_deadline()
            if deadline_s is None:
                break
            fut: asyncio.Future[ParamValueMsg] = self._loop.create_future()
            self._param_waiters[name] = fut
            try:
                value = await self._within(fut, deadline_s - now_s)
            except TimeoutError:
                now_s = deadline_s
                continue
            finally:
                self._param_waiters.pop(name, None)
            answered = True
            reading.receive(value, now_s)
        if name in reading.values:
            return float(reading.values[name].value)
        if answered:
            raise FcuError(f"parameter {name}: its MAV_PARAM_TYPE is 64-bit or unknown")
        raise FcuError(f"parameter {name}: no PARAM_VALUE after {retries + 1} tries")

    async def wait_message(self, mtype: str, timeout_s: float) -> Any:
        """The next message of type ``mtype``; raises FcuError on timeout."""
        assert self._loop is not None
        fut: asyncio.Future[Any] = self._loop.create_future()
        entry = (mtype, fut)
        self._message_waiters.append(entry)
        try:
            return await self._within(fut, timeout_s)
        except TimeoutError as exc:
            raise FcuError(f"no {mtype} within {timeout_s:.1f} s") from exc
        finally:
            self._message_waiters.remove(entry)

    async def set_message_rate(self, message_id: int, rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL; returns the MAV_RESULT."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        return await self.command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), interval_us
        )
