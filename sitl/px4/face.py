"""The flight controller's MAVLink face: PX4's protocol behaviour without any I/O.

Like aioquic's connection object: the caller feeds decoded messages with the link they
came in on and the time (``receive``), and takes the messages to send per link
(``poll``). The runner owns sockets, framing and the clock. Messages are pymavlink's
generated MAVLink 2 classes; the sender ids (1/1) are the packer's business.

What it does, as a PX4 (main, late 2024) does on its MAVLink instances:
- streams at PX4's default rates per link mode, changed per link by
  MAV_CMD_SET_MESSAGE_INTERVAL, one-shot by MAV_CMD_REQUEST_MESSAGE;
- commands (COMMAND_LONG and COMMAND_INT) acked with COMMAND_ACK, refusals explained in
  STATUSTEXT (a real PX4 says it in EVENT messages);
- the parameter protocol with bytewise integer encoding and ``_HASH_CHECK`` first in a
  full list; a PARAM_SET with an unknown name or the wrong type gets no answer;
- SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED as offboard setpoints (when
  MAV_FWDEXTSP is 1 and the target is this vehicle or broadcast);
- VISION_POSITION_ESTIMATE and ODOMETRY (VISION, VIO, NAIVE, UNKNOWN) to the estimator;
  ATT_POS_MOCAP and ODOMETRY with the MOCAP estimator type are taken and not fused (PX4
  puts them on a topic EKF2 does not read);
- TIMESYNC requests answered with the FCU's time.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from sitl.face_outbox import FaceOutbox
from sitl.px4.commander import MavResult, Severity
from sitl.px4.estimator import VisionSample
from sitl.px4.fcu import Px4Fcu
from sitl.px4.fmath import q_from_euler, q_rotate, q_to_euler, q_yaw
from sitl.px4.modes import NavState, encode_custom_mode, nav_state_of
from sitl.px4.params import HASH_CHECK_NAME, ParamError, ParamType, encode_uint32
from sitl.px4.streams import IntervalResult, LinkMode, MsgId, StreamTable

Message = Any
"""A pymavlink message object (generated class; fields are dynamic attributes)."""

CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
"""What AUTOPILOT_VERSION announces: PX4's set less what is not implemented here
(missions, FTP, actuator targets, fences, rally points)."""

FIRMWARE_VERSION = (1 << 24) | (15 << 16) | (2 << 8) | 255
"""Reported as PX4 v1.15.2, official release (major, minor, patch, FIRMWARE_VERSION_TYPE)."""

_VISION_ESTIMATORS = frozenset(
    {
        mav.MAV_ESTIMATOR_TYPE_UNKNOWN,
        mav.MAV_ESTIMATOR_TYPE_NAIVE,
        mav.MAV_ESTIMATOR_TYPE_VISION,
        mav.MAV_ESTIMATOR_TYPE_VIO,
    }
)

_S = mav  # sensor bit constants live in the dialect module
_SENSOR_GYRO = _S.MAV_SYS_STATUS_SENSOR_3D_GYRO
_SENSOR_ACCEL = _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_SENSOR_MAG = _S.MAV_SYS_STATUS_SENSOR_3D_MAG
_SENSOR_BARO = _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_SENSOR_GPS = _S.MAV_SYS_STATUS_SENSOR_GPS
_SENSOR_VISION = _S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
_SENSOR_AHRS = _S.MAV_SYS_STATUS_AHRS
_SENSOR_RATE_CTL = _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
_SENSOR_ATT_CTL = _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
_SENSOR_YAW_CTL = _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
_SENSOR_Z_CTL = _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
_SENSOR_XY_CTL = _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
_SENSOR_MOTORS = _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_SENSOR_BATTERY = _S.MAV_SYS_STATUS_SENSOR_BATTERY
_SENSOR_PREARM = _S.MAV_SYS_STATUS_PREARM_CHECK
_SENSOR_EXTENSION = _S.MAV_SYS_STATUS_EXTENSION_USED


@dataclass
class FaceCounters:
    """What came in: accepted messages, ones ignored (not for us / own ids), vision
    samples fused, mocap samples taken but not fused, PARAM_SETs with no reply."""

    received: int = 0
    ignored: int = 0
    vision: int = 0
    mocap_unfused: int = 0
    param_set_rejected: int = 0
    setpoints: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class FaceConfig:
    """Ids and link modes. first_heartbeat_s: sim time of the first heartbeat (a real PX4
    SITL needs about 1.7 s to boot; 0 sends from the start)."""

    links: Sequence[LinkMode] = (LinkMode.ONBOARD, LinkMode.NORMAL)
    system_id: int = 1
    component_id: int = 1
    first_heartbeat_s: float = 0.0


class MavlinkFace(FaceOutbox):
    """``receive(link, msg, t_s)`` / ``poll(t_s) -> [(link, msg)]`` around a ``Px4Fcu``."""

    config: FaceConfig
    streams: list[StreamTable]

    def __init__(self, fcu: Px4Fcu, config: FaceConfig | None = None) -> None:
        self.fcu = fcu
        self.config = c = config or FaceConfig()
        self.streams = [StreamTable(mode) for mode in c.links]
        self._out: list[tuple[int, Message]] = []
        self.counters = FaceCounters()
        self._next_due_s = 0.0

    # -- input --------------------------------------------------------------------------

    def receive(self, link: int, msg: Message, t_s: float) -> None:
        """Handle one decoded message that arrived on ``link`` at sim time ``t_s``."""
        c = self.config
        if msg.get_srcSystem() == c.system_id and msg.get_srcComponent() == c.component_id:
            # PX4 ignores what looks like its own messages (a loop or a spoofer).
            self.counters.ignored += 1
            return
        kind = msg.get_type()
        self.counters.received += 1
        self.counters.by_type[kind] = self.counters.by_type.get(kind, 0) + 1
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, link, msg, t_s)

    # -- output -------------------------------------------------------------------------

    def poll(self, t_s: float, streams: bool = True) -> list[tuple[int, Message]]:
        """Messages to send now, each with its link: replies first, then (if ``streams``)
        the streams due at ``t_s``."""
        if self.fcu.commander.notices:
            for note in self.fcu.commander.drain_notices():
                self._broadcast(self.statustext(note.severity, note.reason.value))
        if not self._out and (not streams or t_s < self._next_due_s - 1e-9):
            return []
        out = self._out
        self._out = []
        if not streams or t_s + 1e-9 < self.config.first_heartbeat_s:
            return out
        for link, table in enumerate(self.streams):
            for mid in table.due(t_s):
                m = self.build(mid, t_s)
                if m is not None:
                    out.append((link, m))
        self._next_due_s = min(t.next_due_s for t in self.streams)
        return out

    def statustext(self, severity: int, text: str) -> Message:
        """A STATUSTEXT (text cut to 50 characters)."""
        return mav.MAVLink_statustext_message(int(severity), text[:50].encode("ascii", "replace"))

    # -- message builders ---------------------------------------------------------------

    def build(self, msg_id: int, t_s: float) -> Message | None:
        """The message ``msg_id`` as of ``t_s``, or None when there is nothing to say
        (e.g. HOME_POSITION before home is set)."""
        builder = _BUILDERS.get(msg_id)  # type: ignore[call-overload]
        return builder(self, t_s) if builder is not None else None

    def _heartbeat(self, t_s: float) -> Message:
        cmdr = self.fcu.commander
        nav = cmdr.nav_state
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if cmdr.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if nav is not NavState.ACRO:
            base |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if nav in (NavState.MANUAL, NavState.ALTCTL, NavState.POSCTL, NavState.ACRO,
                   NavState.STABILIZED):
            base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if nav.value.startswith("AUTO") or nav is NavState.OFFBOARD:
            base |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if cmdr.terminated:
            status = mav.MAV_STATE_FLIGHT_TERMINATION
        elif cmdr.armed:
            status = mav.MAV_STATE_CRITICAL if cmdr.failsafe else mav.MAV_STATE_ACTIVE
        else:
            status = mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, encode_custom_mode(nav),
            status, 3,
        )

    def _sys_status(self, t_s: float) -> Message:
        fcu = self.fcu
        p = fcu.params
        e = fcu.estimator
        present = (_SENSOR_GYRO | _SENSOR_ACCEL | _SENSOR_AHRS | _SENSOR_RATE_CTL
                   | _SENSOR_ATT_CTL | _SENSOR_YAW_CTL | _SENSOR_Z_CTL | _SENSOR_XY_CTL
                   | _SENSOR_MOTORS | _SENSOR_BATTERY | _SENSOR_PREARM)
        if p.get_int("SYS_HAS_MAG") > 0:
            present |= _SENSOR_MAG
        if p.get_int("SYS_HAS_BARO") > 0:
            present |= _SENSOR_BARO
        gps = p.get_int("SYS_HAS_GPS") > 0 and p.get_int("EKF2_GPS_CTRL") & 1
        if gps:
            present |= _SENSOR_GPS
        if p.get_int("EKF2_EV_CTRL"):
            present |= _SENSOR_VISION
        enabled = present
        booted = t_s >= 0.5
        health = 0
        if booted:
            health |= present & (_SENSOR_GYRO | _SENSOR_ACCEL | _SENSOR_MAG | _SENSOR_BARO
                                 | _SENSOR_MOTORS | _SENSOR_BATTERY | _SENSOR_RATE_CTL
                                 | _SENSOR_ATT_CTL | _SENSOR_YAW_CTL | _SENSOR_Z_CTL
                                 | _SENSOR_XY_CTL)
        if e.attitude_valid:
            health |= _SENSOR_AHRS
        # MAVSDK takes the GPS bit for "local position ok" (PX4 reports its estimate there).
        if gps and e.xy_valid and e.z_valid:
            health |= _SENSOR_GPS
        fusing = e.ev_fusing
        if (present & _SENSOR_VISION) and e.xy_valid and (fusing[0] or fusing[1]):
            health |= _SENSOR_VISION
        cmdr = fcu.commander
        if cmdr.armed or cmdr.arm_check(t_s, fcu.health()) is None:
            health |= _SENSOR_PREARM
        ext = _SENSOR_EXTENSION
        return mav.MAVLink_sys_status_message(
            present | ext, enabled | ext, health | ext, 200,
            round(fcu.battery_v * 1000.0), round(fcu.battery_a * 100.0),
            math.ceil(fcu.battery_remaining * 100.0), 0, 0, 0, 0, 0, 0,
        )

    def _extended_sys_state(self, t_s: float) -> Message:
        fcu = self.fcu
        ls = fcu.land_state
        nav = fcu.commander.nav_state
        if not fcu.commander.armed or ls.landed:
            state = mav.MAV_LANDED_STATE_ON_GROUND
        elif nav is NavState.AUTO_TAKEOFF:
            state = mav.MAV_LANDED_STATE_TAKEOFF
        elif nav is NavState.AUTO_LAND:
            state = mav.MAV_LANDED_STATE_LANDING
        else:
            state = mav.MAV_LANDED_STATE_IN_AIR
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, state)

    def _attitude(self, t_s: float) -> Message:
        e = self.fcu.estimator
        r, p, y = q_to_euler(e.q_ned_frd)
        w = e.w_frd
        return mav.MAVLink_attitude_message(_ms(t_s), r, p, y, w[0], w[1], w[2])

    def _attitude_quaternion(self, t_s: float) -> Message:
        e = self.fcu.estimator
        q = e.q_ned_frd
        w = e.w_frd
        return mav.MAVLink_attitude_quaternion_message(
            _ms(t_s), q[0], q[1], q[2], q[3], w[0], w[1], w[2]
        )

    def _highres_imu(self, t_s: float) -> Message:
        fcu = self.fcu
        imu = fcu.imu
        a, g = imu.accel_frd, imu.gyro_frd
        m = fcu.sensors.mag_frd(fcu.estimator.q_ned_frd)
        alt = fcu.config.home_alt_m - fcu.estimator.p_ned[2]
        p_hpa = fcu.sensors.baro_hpa(alt)
        return mav.MAVLink_highres_imu_message(
            _us(imu.t_s), a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2],
            p_hpa, 0.0, alt, 25.0, 0x1BFF, 0,
        )

    def _local_position_ned(self, t_s: float) -> Message:
        e = self.fcu.estimator
        p, v = e.p_ned, e.v_ned
        return mav.MAVLink_local_position_ned_message(_ms(t_s), p[0], p[1], p[2], v[0], v[1], v[2])

    def _odometry(self, t_s: float) -> Message:
        e = self.fcu.estimator
        p, v, q, w = e.p_ned, e.v_ned, e.q_ned_frd, e.w_frd
        return mav.MAVLink_odometry_message(
            _us(t_s), mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED, p[0], p[1], p[2],
            list(q), v[0], v[1], v[2], w[0], w[1], w[2], _ODOM_POSE_COV, _ODOM_VEL_COV,
            e.reset_counter,
            mav.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100 if e.xy_valid else 0,
        )

    def _attitude_target(self, t_s: float) -> Message:
        fcu = self.fcu
        w = fcu.w_sp
        return mav.MAVLink_attitude_target_message(
            _ms(t_s), 0, list(fcu.q_sp), w[0], w[1], w[2], fcu.thrust_sp
        )

    def _battery_status(self, t_s: float) -> Message:
        fcu = self.fcu
        cells = fcu.params.get_int("BAT1_N_CELLS")
        volts = [65535] * 10
        if cells > 0:
            for i in range(min(cells, 10)):
                volts[i] = round(fcu.battery_v / cells * 1000.0)
        else:
            volts[0] = round(fcu.battery_v * 1000.0)
        return mav.MAVLink_battery_status_message(
            0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, volts,
            round(fcu.battery_a * 100.0), -1, -1, math.ceil(fcu.battery_remaining * 100),
        )

    def _timesync(self, t_s: float) -> Message:
        return mav.MAVLink_timesync_message(0, _ns(t_s))

    def _home_position(self, t_s: float) -> Message | None:
        h = self.fcu.home
        if h is None:
            return None
        q = q_from_euler(0.0, 0.0, h.yaw_rad)
        return mav.MAVLink_home_position_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000),
            h.p_ned[0], h.p_ned[1], h.p_ned[2], list(q), 0.0, 0.0, 0.0, _us(t_s),
        )

    def _global_position_int(self, t_s: float) -> Message | None:
        fcu = self.fcu
        e = fcu.estimator
        if not (e.xy_valid and e.z_valid):
            return None
        lat, lon, alt = fcu.local_to_global(e.p_ned)
        home_alt = fcu.home.alt_m if fcu.home else fcu.config.home_alt_m
        v = e.v_ned
        hdg = round(math.degrees(q_yaw(e.q_ned_frd)) % 360.0 * 100) % 36000
        return mav.MAVLink_global_position_int_message(
            _ms(t_s), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
            round((alt - home_alt) * 1000), round(v[0] * 100), round(v[1] * 100),
            round(v[2] * 100), hdg,
        )

    def _vfr_hud(self, t_s: float) -> Message:
        fcu = self.fcu
        e = fcu.estimator
        v = e.v_ned
        hdg = round(math.degrees(q_yaw(e.q_ned_frd))) % 360
        alt = fcu.config.home_alt_m - e.p_ned[2]
        return mav.MAVLink_vfr_hud_message(
            math.hypot(v[0], v[1]), math.hypot(v[0], v[1]), hdg,
            round(fcu.thrust_sp * 100), alt, -v[2],
        )

    def _altitude(self, t_s: float) -> Message:
        fcu = self.fcu
        e = fcu.estimator
        amsl = fcu.config.home_alt_m - e.p_ned[2]
        home_z = fcu.home.p_ned[2] if fcu.home else 0.0
        nan = math.nan
        return mav.MAVLink_altitude_message(
            _us(t_s), amsl, amsl, -e.p_ned[2], home_z - e.p_ned[2], nan, nan
        )

    def _autopilot_version(self, t_s: float) -> Message:
        git = [0x73, 0x61, 0x76, 0x73, 0x69, 0x74, 0x6C, 0x00]  # "savsitl"
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES, FIRMWARE_VERSION, FIRMWARE_VERSION, 0, 0, git, git, [0] * 8,
            0, 0, 0x5341565349544C31,
        )

    # -- handlers -----------------------------------------------------------------------

    def _on_command(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters.ignored += 1
            return
        cmd = int(msg.command)
        if msg.get_type() == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4,
                      float(msg.x), float(msg.y), msg.z)
        else:
            params = (msg.param1, msg.param2, msg.param3, msg.param4,
                      msg.param5, msg.param6, msg.param7)
        result = self._command(link, cmd, params, t_s)
        if result is not None:
            self._ack(link, msg, cmd, result)

    def _command(self, link: int, cmd: int, p: tuple[float, ...], t_s: float) -> int | None:
        fcu = self.fcu
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            return fcu.arm(t_s, p[0] > 0.5, p[1])
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            base = int(p[0])
            if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.UNSUPPORTED
            nav = nav_state_of(int(p[1]), int(p[2]))
            if nav is None or nav is NavState.TERMINATION:
                self._broadcast(self.statustext(Severity.CRITICAL, "Unknown mode requested"))
                return MavResult.DENIED
            return fcu.set_mode(t_s, nav)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return fcu.set_mode(t_s, NavState.AUTO_LAND)
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return fcu.set_mode(t_s, NavState.AUTO_RTL)
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return fcu.takeoff(t_s, p[6])
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            r = self.streams[link].set_interval(int(p[0]), p[1], t_s)
            self._next_due_s = min(t.next_due_s for t in self.streams)
            return MavResult.ACCEPTED if r is IntervalResult.OK else MavResult.FAILED
        if cmd == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            iv = self.streams[link].interval_s(int(p[0]))
            us = 0 if iv is None else (-1 if iv == 0.0 else round(iv * 1e6))
            self._send(link, mav.MAVLink_message_interval_message(int(p[0]), us))
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            m = self.build(int(p[0]), t_s)
            if m is None:
                return MavResult.DENIED
            self._send(link, m)
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(link, self._autopilot_version(t_s))
            return MavResult.ACCEPTED
        if cmd == mav.MAV_CMD_GET_HOME_POSITION:
            m = self._home_position(t_s)
            if m is None:
                return MavResult.DENIED
            self._send(link, m)
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def _on_set_attitude_target(self, link: int, msg: Message, t_s: float) -> None:
        if not self._accepts_setpoints(msg):
            return
        tb = getattr(msg, "thrust_body", None)
        counted = self.fcu.on_attitude_target(
            t_s, tuple(msg.q), (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust, int(msg.type_mask), tuple(tb) if tb is not None else None,
        )
        if counted:
            self.counters.setpoints += 1

    def _on_set_position_target(self, link: int, msg: Message, t_s: float) -> None:
        if not self._accepts_setpoints(msg):
            return
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            self.counters.ignored += 1
            return
        if self.fcu.on_position_target(
            t_s, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), msg.yaw, int(msg.type_mask)
        ):
            self.counters.setpoints += 1

    def _accepts_setpoints(self, msg: Message) -> bool:
        if self.fcu.params.get_int("MAV_FWDEXTSP") != 1 or not self._for_us(
            msg.target_system, msg.target_component
        ):
            self.counters.ignored += 1
            return False
        return True

    def _on_vision_position_estimate(self, link: int, msg: Message, t_s: float) -> None:
        p = (msg.x, msg.y, msg.z)
        att = (msg.roll, msg.pitch, msg.yaw)
        sample = VisionSample(
            t_s,
            p if all(math.isfinite(x) for x in p) else None,
            q_from_euler(*att) if all(math.isfinite(x) for x in att) else None,
            None,
        )
        self.counters.vision += 1
        self.fcu.on_vision(sample)

    def _on_odometry(self, link: int, msg: Message, t_s: float) -> None:
        est_type = int(msg.estimator_type)
        if est_type == mav.MAV_ESTIMATOR_TYPE_MOCAP:
            self.counters.mocap_unfused += 1
            return
        if est_type not in _VISION_ESTIMATORS:
            self._broadcast(self.statustext(
                Severity.CRITICAL, f"ODOMETRY: estimator_type {est_type} unsupported"))
            return
        p_raw = (msg.x, msg.y, msg.z)
        p = None
        if all(math.isfinite(x) for x in p_raw) and msg.frame_id in (
            mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD
        ):
            p = p_raw
        q_raw = tuple(msg.q)
        q = q_raw if all(math.isfinite(x) for x in q_raw) and any(q_raw) else None
        v_raw = (msg.vx, msg.vy, msg.vz)
        v = None
        if all(math.isfinite(x) for x in v_raw):
            if msg.child_frame_id in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD):
                v = v_raw
            elif msg.child_frame_id in (
                mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED
            ):
                q_body = q if q is not None else self.fcu.estimator.q_ned_frd
                v = q_rotate(q_body, v_raw)
        self.counters.vision += 1
        self.fcu.on_vision(VisionSample(t_s, p, q, v))

    def _on_att_pos_mocap(self, link: int, msg: Message, t_s: float) -> None:
        self.counters.mocap_unfused += 1

    def _on_timesync(self, link: int, msg: Message, t_s: float) -> None:
        if int(msg.tc1) == 0:
            self._send(link, mav.MAVLink_timesync_message(_ns(t_s), int(msg.ts1)))

    def _on_param_request_list(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        table = self.fcu.params
        n = len(table)
        self._send(link, mav.MAVLink_param_value_message(
            HASH_CHECK_NAME.encode(), encode_uint32(table.hash_check()), ParamType.UINT32, n,
            65535))
        for i, name in enumerate(table.names):
            self._send(link, self._param_value(name, i))

    def _param_value(self, name: str, index: int | None = None) -> Message:
        table = self.fcu.params
        value, ptype = table.encode(name)
        idx = table.index_of(name) if index is None else index
        return mav.MAVLink_param_value_message(name.encode(), value, int(ptype), len(table), idx)

    def _on_param_request_read(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        table = self.fcu.params
        if msg.param_index >= 0:
            name = table.name_at(int(msg.param_index))
            if name is None:
                return
        else:
            name = _param_name(msg.param_id)
            if name not in table:
                return
        self._send(link, self._param_value(name))

    def _on_param_set(self, link: int, msg: Message, t_s: float) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        name = _param_name(msg.param_id)
        try:
            self.fcu.params.set_from_wire(name, msg.param_value, int(msg.param_type))
        except ParamError:
            # PX4 answers neither an unknown name nor a type mismatch.
            self.counters.param_set_rejected += 1
            return
        self.fcu.apply_params()
        # PX4 announces a changed parameter on every link.
        self._broadcast(self._param_value(name))


def _odometry_covariances() -> tuple[tuple[float, ...], tuple[float, ...]]:
    """ODOMETRY's pose (m^2, rad^2) and velocity ((m/s)^2) covariances, upper triangles of
    6x6 (NaN: not estimated); constant, so built once."""
    nan = math.nan
    pose = [nan] * 21
    pose[0] = pose[6] = pose[11] = 0.0025
    pose[15] = pose[18] = 1e-4
    pose[20] = 4e-4
    vel = [nan] * 21
    vel[0] = vel[6] = vel[11] = 1e-4
    return tuple(pose), tuple(vel)


_ODOM_POSE_COV, _ODOM_VEL_COV = _odometry_covariances()


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _ms(t_s: float) -> int:
    return round(t_s * 1000.0) & 0xFFFFFFFF


def _us(t_s: float) -> int:
    return round(t_s * 1e6)


def _ns(t_s: float) -> int:
    return round(t_s * 1e9)


_HANDLERS = {
    "COMMAND_LONG": MavlinkFace._on_command,
    "COMMAND_INT": MavlinkFace._on_command,
    "SET_ATTITUDE_TARGET": MavlinkFace._on_set_attitude_target,
    "SET_POSITION_TARGET_LOCAL_NED": MavlinkFace._on_set_position_target,
    "VISION_POSITION_ESTIMATE": MavlinkFace._on_vision_position_estimate,
    "ODOMETRY": MavlinkFace._on_odometry,
    "ATT_POS_MOCAP": MavlinkFace._on_att_pos_mocap,
    "TIMESYNC": MavlinkFace._on_timesync,
    "PARAM_REQUEST_LIST": MavlinkFace._on_param_request_list,
    "PARAM_REQUEST_READ": MavlinkFace._on_param_request_read,
    "PARAM_SET": MavlinkFace._on_param_set,
}

_BUILDERS = {
    MsgId.HEARTBEAT: MavlinkFace._heartbeat,
    MsgId.SYS_STATUS: MavlinkFace._sys_status,
    MsgId.ATTITUDE: MavlinkFace._attitude,
    MsgId.ATTITUDE_QUATERNION: MavlinkFace._attitude_quaternion,
    MsgId.LOCAL_POSITION_NED: MavlinkFace._local_position_ned,
    MsgId.GLOBAL_POSITION_INT: MavlinkFace._global_position_int,
    MsgId.VFR_HUD: MavlinkFace._vfr_hud,
    MsgId.ATTITUDE_TARGET: MavlinkFace._attitude_target,
    MsgId.HIGHRES_IMU: MavlinkFace._highres_imu,
    MsgId.TIMESYNC: MavlinkFace._timesync,
    MsgId.ALTITUDE: MavlinkFace._altitude,
    MsgId.BATTERY_STATUS: MavlinkFace._battery_status,
    MsgId.AUTOPILOT_VERSION: MavlinkFace._autopilot_version,
    MsgId.HOME_POSITION: MavlinkFace._home_position,
    MsgId.EXTENDED_SYS_STATE: MavlinkFace._extended_sys_state,
    MsgId.ODOMETRY: MavlinkFace._odometry,
}
