"""ArduCopter's MAVLink face: ArduPilot's protocol behaviour without any I/O.

Like ``sitl.px4.face``: ``receive(link, msg, t_s)`` with decoded messages and the
simulator's time, ``poll(t_s)`` for the messages to send per link. The links are serial
ports (index 0 is SERIAL0, the TCP link). What it does, as ArduCopter (4.7 development
line) does and a real ArduCopter SITL showed:

- unrequested: HEARTBEAT (1 Hz) and STATUSTEXT; a TIMESYNC request every 10 s; about 20
  PARAM_VALUE at boot (the gyro calibration and boot counters being saved); every other
  message only once asked for (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_DATA_STREAM,
  or SRn_ parameters at boot), then at exact rates; rates survive a client reconnecting
  (they belong to the port) until a reboot;
- commands before "ArduPilot Ready" (1.4 s after boot) are acked ACCEPTED and lost;
- COMMAND_LONG / COMMAND_INT: DO_SET_MODE (param1 custom flag, param2 copter mode),
  COMPONENT_ARM_DISARM, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM,
  SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES, DO_SET_HOME, DO_SET_GLOBAL_ORIGIN (611),
  PREFLIGHT_REBOOT_SHUTDOWN, DO_FLIGHTTERMINATION; anything else UNSUPPORTED; SET_MODE
  too (acked as command 11, as ArduPilot does);
- parameters as AP_Param: plain float values, the set's type ignored, the echo (and any
  change the vehicle makes itself) with param_index 65535 on every link, a read by name
  answered with index 65535, an unknown name answered by nothing;
- external navigation: VISION_POSITION_ESTIMATE, ATT_POS_MOCAP, VISION_SPEED_ESTIMATE and
  ODOMETRY (frame LOCAL_FRD with child BODY_FRD only) to EKF3 (VISO_TYPE 1), after
  SET_GPS_GLOBAL_ORIGIN, which is confirmed with GPS_GLOBAL_ORIGIN;
- ODOMETRY is never sent (ArduPilot has no such stream): positions come as
  LOCAL_POSITION_NED, once the EKF has one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mav

from sitl.ardupilot.fcu import ArduCopterFcu
from sitl.ardupilot.flight import GuidedSub
from sitl.ardupilot.modes import CopterMode
from sitl.ardupilot.params import ApParamError
from sitl.ardupilot.streams import (
    SR_GROUP_PARAMS,
    STREAMABLE,
    TIMESYNC_PERIOD_S,
    ApMsg,
    group_members,
    new_table,
    truncated_interval_us,
)
from sitl.face_outbox import FaceOutbox
from sitl.px4.commander import MavResult
from sitl.px4.estimator import VisionSample
from sitl.px4.fmath import q_from_euler, q_rotate, q_to_euler, q_yaw
from sitl.px4.streams import IntervalResult, StreamTable

Message = Any
"""A pymavlink message object."""

CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
"""ArduCopter's set less what is not implemented (missions, fences, FTP, terrain). Neither
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE nor _C_CAST: ArduPilot announces no
encoding, it casts."""

FIRMWARE_VERSION = (4 << 24) | (7 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
"""Reported as ArduCopter V4.7.0-dev."""
BANNER = "ArduCopter V4.7.0-dev (5a7e517b)"

CMD_SET_GLOBAL_ORIGIN = 611
"""MAV_CMD_DO_SET_GLOBAL_ORIGIN (newer than pymavlink 2.4.50's dialect)."""
SET_MODE_ACK_COMMAND = 11
"""ArduPilot acks the SET_MODE message as if it were a command numbered 11."""

_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_AHRS
            | mav.MAV_SYS_STATUS_PREARM_CHECK)

_EKF_ATTITUDE, _EKF_VEL_H, _EKF_VEL_V = 1, 2, 4
_EKF_POS_H_REL, _EKF_POS_H_ABS, _EKF_POS_V_ABS = 8, 16, 32
_EKF_CONST_POS, _EKF_PRED_POS_H_REL, _EKF_UNINITIALIZED = 128, 256, 1024


@dataclass
class ApFaceCounters:
    """What came in: messages taken, ignored (not for us, own ids), external-navigation
    samples offered, attitude targets not taken, commands lost before Ready."""

    received: int = 0
    ignored: int = 0
    vision: int = 0
    targets_rejected: int = 0
    lost_before_ready: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class ApFaceConfig:
    """Ids and the serial port number of each link (index 0 of ``serials`` is the first
    link's SERIALn, which picks its SRn_ stream rates)."""

    serials: Sequence[int] = (0, 1, 2)
    system_id: int = 1
    component_id: int = 1


class ArduPilotFace(FaceOutbox):
    """``receive(link, msg, t_s)`` / ``poll(t_s) -> [(link, msg)]`` around an FCU."""

    config: ApFaceConfig
    streams: list[StreamTable]

    def __init__(self, fcu: ArduCopterFcu, config: ApFaceConfig | None = None) -> None:
        self.fcu = fcu
        self.config = config or ApFaceConfig()
        self.counters = ApFaceCounters()
        self._out: list[tuple[int, Message]] = []
        self._boots_seen = -1
        self._now_s = 0.0
        self._mode_seen = fcu.mode
        self._reset_streams(0.0)

    # -- boot ---------------------------------------------------------------------------

    def _reset_streams(self, t_s: float) -> None:
        """Stream tables as they are after a boot: the heartbeat, and SRn_ groups."""
        p = self.fcu.params
        self.streams = []
        for serial in self.config.serials:
            table = new_table()
            for group, suffix in SR_GROUP_PARAMS.items():
                name = f"SR{serial}_{suffix}"
                rate = p.effective(name) if name in p else 0.0
                if rate > 0.0:
                    for mid in group_members(group):
                        table.set_interval(mid, truncated_interval_us(1e6 / rate), t_s)
            self.streams.append(table)
        self._next_due_s = min(t.next_due_s for t in self.streams)
        self._timesync_due_s = t_s + TIMESYNC_PERIOD_S
        self._boots_seen = self.fcu.boots

    # -- input --------------------------------------------------------------------------

    def receive(self, link: int, msg: Message, t_s: float) -> None:
        """Handle one decoded message that arrived on ``link`` at sim time ``t_s``."""
        c = self.config
        if msg.get_srcSystem() == c.system_id and msg.get_srcComponent() == c.component_id:
            self.counters.ignored += 1
            return
        kind = msg.get_type()
        self._now_s = t_s - self.fcu.boot_at_s
        self.counters.received += 1
        self.counters.by_type[kind] = self.counters.by_type.get(kind, 0) + 1
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, link, msg, t_s)

    # -- output -------------------------------------------------------------------------

    def poll(self, t_s: float, streams: bool = True) -> list[tuple[int, Message]]:
        """Messages to send now, each with its link: replies and texts first, then (if
        ``streams``) what falls due at ``t_s``."""
        fcu = self.fcu
        self._now_s = t_s - fcu.boot_at_s
        if fcu.boots != self._boots_seen:
            self._reset_streams(t_s)
        if fcu.notices:
            for severity, text in fcu.drain_notices():
                self._broadcast(statustext(severity, text))
        if fcu.param_notices:
            for name in fcu.drain_param_notices():
                self._broadcast(self._param_value(name, 65535))
        if fcu.mode is not self._mode_seen:
            # ArduCopter sends a heartbeat the moment its mode changes.
            self._mode_seen = fcu.mode
            self._broadcast(self._heartbeat(t_s))
        if not streams:
            out, self._out = self._out, []
            return out
        if t_s + 1e-9 >= self._timesync_due_s:
            self._timesync_due_s += TIMESYNC_PERIOD_S
            self._broadcast(mav.MAVLink_timesync_message(0, _ns(self._now_s)))
        if not self._out and t_s < self._next_due_s - 1e-9:
            return []
        out, self._out = self._out, []
        for link, table in enumerate(self.streams):
            for mid in table.due(t_s):
                m = self.build(mid, t_s)
                if m is not None:
                    out.append((link, m))
        self._next_due_s = min(t.next_due_s for t in self.streams)
        return out

    # -- message builders ---------------------------------------------------------------

    def build(self, msg_id: int, t_s: float) -> Message | None:
        """Message ``msg_id`` now, or None when ArduCopter would send nothing (no local
        position yet, no home, a message this simulator does not produce)."""
        builder = _BUILDERS.get(msg_id)  # type: ignore[call-overload]
        self._now_s = t_s - self.fcu.boot_at_s
        return builder(self, t_s) if builder is not None else None

    def _ms(self) -> int:
        return round(self._now_s * 1000.0) & 0xFFFFFFFF

    def _us(self) -> int:
        return round(self._now_s * 1e6)

    def _heartbeat(self, t_s: float) -> Message:
        fcu = self.fcu
        base = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if fcu.position_control_active:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if fcu.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if fcu.failsafe.any:
            status = mav.MAV_STATE_CRITICAL
        elif not fcu.ready:
            status = mav.MAV_STATE_BOOT
        elif fcu.land_complete:
            status = mav.MAV_STATE_STANDBY
        else:
            status = mav.MAV_STATE_ACTIVE
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(fcu.mode),
            status, 3)

    def _sys_status(self, t_s: float) -> Message:
        fcu = self.fcu
        p = fcu.params
        present = _SENSORS
        if p.effective("BATT_MONITOR") != 0:
            present |= mav.MAV_SYS_STATUS_SENSOR_BATTERY
        if p.effective("VISO_TYPE") != 0:
            present |= mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        enabled = present
        health = present & ~(mav.MAV_SYS_STATUS_PREARM_CHECK | mav.MAV_SYS_STATUS_AHRS
                             | mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION)
        if fcu.ekf.attitude_ok:
            health |= mav.MAV_SYS_STATUS_AHRS
        if fcu.ekf.using_extnav:
            health |= present & mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if fcu.prearm_ok():
            health |= mav.MAV_SYS_STATUS_PREARM_CHECK
        has_batt = p.effective("BATT_MONITOR") != 0
        return mav.MAVLink_sys_status_message(
            present, enabled, health, 150,
            round(fcu.battery_v * 1000.0) if has_batt else 0,
            round(fcu.battery_a * 100.0) if has_batt else -1,
            math.ceil(fcu.battery_remaining * 100.0) if has_batt else -1,
            0, 0, 0, 0, 0, 0,
        )

    def _system_time(self, t_s: float) -> Message:
        return mav.MAVLink_system_time_message(0, self._ms())

    def _attitude(self, t_s: float) -> Message:
        e = self.fcu.ekf.est
        r, p, y = q_to_euler(e.q_ned_frd)
        w = e.w_frd
        return mav.MAVLink_attitude_message(self._ms(), r, p, y, w[0], w[1], w[2])

    def _attitude_quaternion(self, t_s: float) -> Message:
        e = self.fcu.ekf.est
        q, w = e.q_ned_frd, e.w_frd
        return mav.MAVLink_attitude_quaternion_message(
            self._ms(), q[0], q[1], q[2], q[3], w[0], w[1], w[2])

    def _local_position_ned(self, t_s: float) -> Message | None:
        fcu = self.fcu
        if not fcu.ekf.position_ok:
            return None
        e = fcu.ekf.est
        p, v = e.p_ned, e.v_ned
        return mav.MAVLink_local_position_ned_message(self._ms(), p[0], p[1], p[2],
                                                      v[0], v[1], v[2])

    def _location(self) -> tuple[float, float, float]:
        """(lat, lon, alt AMSL) of the vehicle, the last known one when there is none now
        (ArduPilot sends stale values rather than nothing)."""
        fcu = self.fcu
        if fcu.ekf.position_ok:
            g = fcu.local_to_global(fcu.ekf.est.p_ned)
            if g is not None:
                fcu.last_lat_lon = (g[0], g[1])
                fcu.last_alt_amsl_m = g[2]
        return fcu.last_lat_lon[0], fcu.last_lat_lon[1], fcu.last_alt_amsl_m

    def _global_position_int(self, t_s: float) -> Message:
        fcu = self.fcu
        e = fcu.ekf.est
        lat, lon, alt = self._location()
        home_z = fcu.home.p_ned[2] if fcu.home is not None else 0.0
        v = e.v_ned
        hdg = round(math.degrees(q_yaw(e.q_ned_frd)) % 360.0 * 100) % 36000
        return mav.MAVLink_global_position_int_message(
            self._ms(), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round((home_z - e.p_ned[2]) * 1000), round(v[0] * 100), round(v[1] * 100),
            round(v[2] * 100), hdg)

    def _servo_output_raw(self, t_s: float) -> Message:
        pwm = [round(x) for x in self.fcu.motors.pwm()]
        return mav.MAVLink_servo_output_raw_message(
            self._us() & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0, *([0] * 8))

    def _gps_global_origin(self, t_s: float) -> Message | None:
        o = self.fcu.ekf.origin
        if o is None:
            return None
        return mav.MAVLink_gps_global_origin_message(
            round(o.lat_deg * 1e7), round(o.lon_deg * 1e7), round(o.alt_m * 1000), self._us())

    def _vfr_hud(self, t_s: float) -> Message:
        fcu = self.fcu
        e = fcu.ekf.est
        v = e.v_ned
        gs = math.hypot(v[0], v[1])
        hdg = round(math.degrees(q_yaw(e.q_ned_frd))) % 360
        _, _, alt = self._location()
        return mav.MAVLink_vfr_hud_message(gs, gs, hdg, round(fcu.motors.throttle * 100),
                                           alt, -v[2])

    def _attitude_target(self, t_s: float) -> Message:
        fcu = self.fcu
        w = fcu.att.w_ff
        return mav.MAVLink_attitude_target_message(
            self._ms(), 0, list(fcu.att.q_target), w[0], w[1], w[2], fcu.throttle_in)

    def _position_target_local_ned(self, t_s: float) -> Message | None:
        fcu = self.fcu
        if not fcu.mode.is_guided or fcu.modes.guided_sub is GuidedSub.ANGLE:
            return None
        p = fcu.pos_target_ned
        mask = 0x0FF8  # position only
        return mav.MAVLink_position_target_local_ned_message(
            self._ms(), mav.MAV_FRAME_LOCAL_NED, mask, p[0], p[1], p[2],
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _highres_imu(self, t_s: float) -> Message:
        fcu = self.fcu
        imu = fcu.imu_published
        a, g = imu.accel_frd, imu.gyro_frd
        e = fcu.ekf.est
        m = fcu.sensors.mag_frd(e.q_ned_frd)
        alt = 10.0 - e.p_ned[2]
        p_hpa = fcu.sensors.baro_hpa(alt)
        return mav.MAVLink_highres_imu_message(
            round(imu.t_s * 1e6), a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2],
            p_hpa, 0.0, alt, 31.0, 0xFFFF, 0)

    def _scaled_pressure(self, t_s: float) -> Message:
        fcu = self.fcu
        alt = 10.0 - fcu.ekf.est.p_ned[2]
        return mav.MAVLink_scaled_pressure_message(self._ms(), fcu.sensors.baro_hpa(alt), 0.0,
                                                   3100)

    def _battery_status(self, t_s: float) -> Message | None:
        fcu = self.fcu
        if fcu.params.effective("BATT_MONITOR") == 0:
            return None
        volts = [65535] * 10
        mv = round(fcu.battery_v * 1000.0)
        # No per-cell voltages: the total goes into the cells in chunks of 65534 mV.
        i = 0
        while mv > 0 and i < 10:
            volts[i] = min(mv, 65534)
            mv -= volts[i]
            i += 1
        return mav.MAVLink_battery_status_message(
            0, mav.MAV_BATTERY_FUNCTION_UNKNOWN, mav.MAV_BATTERY_TYPE_UNKNOWN, 32767, volts,
            round(fcu.battery_a * 100.0), round(fcu.battery_mah), -1,
            math.ceil(fcu.battery_remaining * 100.0))

    def _autopilot_version(self, t_s: float) -> Message:
        git = list(b"5a7e517b")
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES, FIRMWARE_VERSION, 0, 0, 0, git, [0] * 8, [0] * 8, 0x1209, 0x5740,
            0x415053494D4C31)

    def _ekf_status_report(self, t_s: float) -> Message:
        fcu = self.fcu
        e = fcu.ekf
        flags = 0
        if e.attitude_ok:
            flags |= _EKF_ATTITUDE | _EKF_VEL_V
        if e.altitude_ok:
            flags |= _EKF_POS_V_ABS
        if e.position_ok:
            flags |= _EKF_VEL_H | _EKF_POS_H_REL | _EKF_POS_H_ABS | _EKF_PRED_POS_H_REL
        elif e.attitude_ok:
            flags |= _EKF_CONST_POS
        if self._now_s < fcu.config.timeline.ekf_start_s:
            flags = _EKF_UNINITIALIZED
        pos_var = 0.02 if e.position_ok else 0.0
        return apm.MAVLink_ekf_status_report_message(flags, 0.02, pos_var, 0.02, 0.0, 0.0, 0.0)

    def _home_position(self, t_s: float) -> Message | None:
        h = self.fcu.home
        if h is None:
            return None
        q = q_from_euler(0.0, 0.0, h.yaw_rad)
        return mav.MAVLink_home_position_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
            h.p_ned[0], h.p_ned[1], h.p_ned[2], list(q), 0.0, 0.0, 0.0, self._us())

    def _extended_sys_state(self, t_s: float) -> Message:
        fcu = self.fcu
        if fcu.land_complete:
            state = mav.MAV_LANDED_STATE_ON_GROUND
        elif fcu.landing:
            state = mav.MAV_LANDED_STATE_LANDING
        elif fcu.taking_off:
            state = mav.MAV_LANDED_STATE_TAKEOFF
        else:
            state = mav.MAV_LANDED_STATE_IN_AIR
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, state)

    # -- handlers: commands -------------------------------------------------------------

    def _on_command(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.ignored += 1
            return
        cmd = int(msg.command)
        is_int = msg.get_type() == "COMMAND_INT"
        if is_int:
            params = (msg.param1, msg.param2, msg.param3, msg.param4,
                      msg.x * 1e-7, msg.y * 1e-7, msg.z)
        else:
            params = (msg.param1, msg.param2, msg.param3, msg.param4,
                      msg.param5, msg.param6, msg.param7)
        if not self.fcu.ready:
            # ArduPilot acknowledges what it hears while it boots, then forgets it.
            self.counters.lost_before_ready += 1
            self._ack(link, msg, cmd, MavResult.ACCEPTED)
            return
        frame = int(msg.frame) if is_int else mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
        result = self._command(link, cmd, params, frame, t_s)
        self._ack(link, msg, cmd, result)

    def _command(self, link: int, cmd: int, p: tuple[float, ...], frame: int,
                 t_s: float) -> int:
        fcu = self.fcu
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            return fcu.arm(p[0], p[1])
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.UNSUPPORTED
            return fcu.set_mode(int(p[1]))
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            if frame != mav.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                return MavResult.DENIED
            return fcu.takeoff(p[6])
        if cmd == mav.MAV_CMD_NAV_LAND:
            return fcu.set_mode(CopterMode.LAND)
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return fcu.set_mode(CopterMode.RTL)
        if cmd == mav.MAV_CMD_NAV_LOITER_UNLIM:
            return fcu.set_mode(CopterMode.LOITER)
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(link, int(p[0]), p[1], t_s)
        if cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            iv = self.streams[link].interval_s(mid)
            us = 0 if iv is None else (-1 if iv == 0.0 else round(iv * 1e6))
            self._send(link, mav.MAVLink_message_interval_message(mid, us))
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0])
            if mid not in STREAMABLE:
                return MavResult.FAILED
            m = self.build(mid, t_s)
            if m is not None:
                self._send(link, m)
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if p[0] != 1.0:
                return MavResult.FAILED
            self._send(link, self._autopilot_version(t_s))
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_DO_SET_HOME:
            return fcu.set_home(p[0] == 1.0, p[4], p[5], p[6])
        if cmd == CMD_SET_GLOBAL_ORIGIN:
            return self._set_origin(p[4], p[5], p[6], t_s)
        if cmd == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if int(p[0]) != 1:
                return MavResult.UNSUPPORTED
            return fcu.reboot(t_s)
        if cmd == mav.MAV_CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5:
                fcu.arm(0.0, 21196.0)
                return MavResult.ACCEPTED
            return MavResult.FAILED
        return MavResult.UNSUPPORTED

    def _set_interval(self, link: int, mid: int, interval_us: float, t_s: float) -> int:
        if mid not in STREAMABLE:
            self._broadcast(statustext(6, f"No ap_message for mavlink id ({mid})"))
            return MavResult.DENIED
        r = self.streams[link].set_interval(mid, truncated_interval_us(interval_us), t_s)
        self._next_due_s = min(t.next_due_s for t in self.streams)
        return MavResult.ACCEPTED if r is IntervalResult.OK else MavResult.FAILED

    def _set_origin(self, lat: float, lon: float, alt: float, t_s: float) -> int:
        fcu = self.fcu
        if self._now_s < fcu.config.timeline.ekf_start_s:
            return MavResult.FAILED  # no EKF core to take it yet
        if not all(math.isfinite(x) for x in (lat, lon, alt)) or not fcu.set_origin(
                lat, lon, alt):
            return MavResult.FAILED
        m = self._gps_global_origin(t_s)
        if m is not None:
            self._broadcast(m)
        return MavResult.ACCEPTED

    def _on_set_mode(self, link: int, msg: Message, t_s: float) -> None:
        if msg.target_system not in (0, self.config.system_id):
            return
        if not self.fcu.ready:
            self.counters.lost_before_ready += 1
            self._ack(link, msg, SET_MODE_ACK_COMMAND, MavResult.ACCEPTED)
            return
        if not int(msg.base_mode) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result: int = MavResult.UNSUPPORTED
        else:
            result = self.fcu.set_mode(int(msg.custom_mode))
        self._ack(link, msg, SET_MODE_ACK_COMMAND, result)

    def _on_set_gps_global_origin(self, link: int, msg: Message, t_s: float) -> None:
        if msg.target_system not in (0, self.config.system_id):
            return
        self._set_origin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3, t_s)

    def _on_heartbeat(self, link: int, msg: Message, t_s: float) -> None:
        if msg.get_srcSystem() == self.fcu.params.get_int("MAV_GCS_SYSID"):
            self.fcu.on_gcs_heartbeat(t_s)

    def _on_request_data_stream(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        table = self.streams[link]
        for mid in group_members(int(msg.req_stream_id)):
            table.set_interval(mid, truncated_interval_us(1e6 / rate) if rate > 0 else -1, t_s)
        self._next_due_s = min(t.next_due_s for t in self.streams)

    # -- handlers: setpoints and navigation ---------------------------------------------

    def _on_set_attitude_target(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.ignored += 1
            return
        why = self.fcu.on_attitude_target(
            t_s, tuple(msg.q), (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust, int(msg.type_mask))
        if why is not None:
            self.counters.targets_rejected += 1

    def _on_set_position_target(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            return
        mask = int(msg.type_mask)
        p = None if mask & 0b111 else (msg.x, msg.y, msg.z)
        v = None if mask & 0b111000 else (msg.vx, msg.vy, msg.vz)
        self.fcu.on_position_target(t_s, p, v)

    def _on_vision_position_estimate(self, link: int, msg: Message, t_s: float) -> None:
        p = (msg.x, msg.y, msg.z)
        att = (msg.roll, msg.pitch, msg.yaw)
        if not all(math.isfinite(x) for x in p + att):
            return
        self.counters.vision += 1
        self.fcu.on_vision(VisionSample(self._now_s, p, q_from_euler(*att), None))

    def _on_att_pos_mocap(self, link: int, msg: Message, t_s: float) -> None:
        p = (msg.x, msg.y, msg.z)
        q = tuple(msg.q)
        if not all(math.isfinite(x) for x in p + q) or not any(q):
            return
        self.counters.vision += 1
        self.fcu.on_vision(VisionSample(self._now_s, p, q, None))

    def _on_vision_speed_estimate(self, link: int, msg: Message, t_s: float) -> None:
        v = (msg.x, msg.y, msg.z)
        if not all(math.isfinite(x) for x in v):
            return
        self.counters.vision += 1
        self.fcu.on_vision(VisionSample(self._now_s, None, None, v))

    def _on_odometry(self, link: int, msg: Message, t_s: float) -> None:
        if (msg.frame_id != mav.MAV_FRAME_LOCAL_FRD
                or msg.child_frame_id != mav.MAV_FRAME_BODY_FRD):
            self.counters.ignored += 1
            return
        p_raw = (msg.x, msg.y, msg.z)
        q_raw = tuple(msg.q)
        q = q_raw if all(math.isfinite(x) for x in q_raw) and any(q_raw) else None
        p = p_raw if all(math.isfinite(x) for x in p_raw) else None
        v_raw = (msg.vx, msg.vy, msg.vz)
        v = None
        if all(math.isfinite(x) for x in v_raw):
            q_body = q if q is not None else self.fcu.ekf.est.q_ned_frd
            v = q_rotate(q_body, v_raw)
        quality = int(getattr(msg, "quality", 0))
        self.counters.vision += 1
        self.fcu.on_vision(VisionSample(self._now_s, p, q, v), quality)

    def _on_timesync(self, link: int, msg: Message, t_s: float) -> None:
        if int(msg.tc1) == 0:
            # Never 0: a reply with tc1 = 0 would read as a request (right after a boot).
            tc1 = max(_ns(self._now_s), 1)
            self._send(link, mav.MAVLink_timesync_message(tc1, int(msg.ts1)))

    # -- handlers: parameters -----------------------------------------------------------

    def _param_value(self, name: str, index: int) -> Message:
        table = self.fcu.params
        value, ptype = table.wire(name)
        return mav.MAVLink_param_value_message(name.encode(), value, int(ptype), len(table),
                                               index)

    def _on_param_request_list(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self._send(link, statustext(6, BANNER))
        self._send(link, statustext(6, "Frame: QUAD/X"))
        for i, name in enumerate(self.fcu.params.names):
            self._send(link, self._param_value(name, i))

    def _on_param_request_read(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        table = self.fcu.params
        if msg.param_index >= 0:
            name = table.name_at(int(msg.param_index))
            if name is not None:
                self._send(link, self._param_value(name, int(msg.param_index)))
            return
        name = _param_name(msg.param_id)
        if name in table:
            self._send(link, self._param_value(name, 65535))

    def _on_param_set(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        name = _param_name(msg.param_id)
        try:
            self.fcu.params.set(name, float(msg.param_value))
        except ApParamError:
            return  # unknown name or NaN: no reply at all
        self.fcu.apply_params()
        self._broadcast(self._param_value(name, 65535))


def statustext(severity: int, text: str) -> Message:
    """A STATUSTEXT (cut to 50 characters)."""
    return mav.MAVLink_statustext_message(int(severity), text[:50].encode("ascii", "replace"))


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _ns(t_s: float) -> int:
    return round(t_s * 1e9)


_HANDLERS = {
    "COMMAND_LONG": ArduPilotFace._on_command,
    "COMMAND_INT": ArduPilotFace._on_command,
    "SET_MODE": ArduPilotFace._on_set_mode,
    "HEARTBEAT": ArduPilotFace._on_heartbeat,
    "SET_ATTITUDE_TARGET": ArduPilotFace._on_set_attitude_target,
    "SET_POSITION_TARGET_LOCAL_NED": ArduPilotFace._on_set_position_target,
    "VISION_POSITION_ESTIMATE": ArduPilotFace._on_vision_position_estimate,
    "VISION_SPEED_ESTIMATE": ArduPilotFace._on_vision_speed_estimate,
    "ATT_POS_MOCAP": ArduPilotFace._on_att_pos_mocap,
    "ODOMETRY": ArduPilotFace._on_odometry,
    "SET_GPS_GLOBAL_ORIGIN": ArduPilotFace._on_set_gps_global_origin,
    "TIMESYNC": ArduPilotFace._on_timesync,
    "REQUEST_DATA_STREAM": ArduPilotFace._on_request_data_stream,
    "PARAM_REQUEST_LIST": ArduPilotFace._on_param_request_list,
    "PARAM_REQUEST_READ": ArduPilotFace._on_param_request_read,
    "PARAM_SET": ArduPilotFace._on_param_set,
}

_BUILDERS = {
    ApMsg.HEARTBEAT: ArduPilotFace._heartbeat,
    ApMsg.SYS_STATUS: ArduPilotFace._sys_status,
    ApMsg.SYSTEM_TIME: ArduPilotFace._system_time,
    ApMsg.ATTITUDE: ArduPilotFace._attitude,
    ApMsg.ATTITUDE_QUATERNION: ArduPilotFace._attitude_quaternion,
    ApMsg.LOCAL_POSITION_NED: ArduPilotFace._local_position_ned,
    ApMsg.GLOBAL_POSITION_INT: ArduPilotFace._global_position_int,
    ApMsg.SERVO_OUTPUT_RAW: ArduPilotFace._servo_output_raw,
    ApMsg.GPS_GLOBAL_ORIGIN: ArduPilotFace._gps_global_origin,
    ApMsg.VFR_HUD: ArduPilotFace._vfr_hud,
    ApMsg.ATTITUDE_TARGET: ArduPilotFace._attitude_target,
    ApMsg.POSITION_TARGET_LOCAL_NED: ArduPilotFace._position_target_local_ned,
    ApMsg.HIGHRES_IMU: ArduPilotFace._highres_imu,
    ApMsg.SCALED_PRESSURE: ArduPilotFace._scaled_pressure,
    ApMsg.BATTERY_STATUS: ArduPilotFace._battery_status,
    ApMsg.AUTOPILOT_VERSION: ArduPilotFace._autopilot_version,
    ApMsg.EKF_STATUS_REPORT: ArduPilotFace._ekf_status_report,
    ApMsg.HOME_POSITION: ArduPilotFace._home_position,
    ApMsg.EXTENDED_SYS_STATE: ArduPilotFace._extended_sys_state,
}
