"""A flight's series for identification, on one uniform time grid.

``load_series(path)`` reads either a flight directory of ours (``controller.csv``, the
state and the command of every control step, and ``mavlink.tlog`` beside it for the
battery's voltage) or a bare telemetry log of any PX4 or ArduPilot vehicle
(``*.tlog``: ATTITUDE, LOCAL_POSITION_NED, and the attitude setpoint, ours as sent in
SET_ATTITUDE_TARGET or the FCU's own ATTITUDE_TARGET, with SYS_STATUS's voltage), and
resamples it at ``DT_S``. Rows to fit on (``air``): commanded, more than ``AIR_HEIGHT_M``
above the floor, and not while an object is being grasped, carried or released (the
vehicle's mass is not its own then).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sav_offboard.errors import SavError
from sav_offboard.frames import FloatArray
from sav_offboard.logs.flightlog import CONTROLLER_LOG_NAME, read_controller_log

DT_S = 0.01
"""The grid's period, s (the control rate)."""
AIR_HEIGHT_M = 0.3
"""Above the floor by this much: in the air, away from ground effect, m."""
_CARRYING = ("GRASP", "LIFT", "TRANSPORT", "RELEASE")
_NOT_COMMANDING = ("PREFLIGHT", "ARMING", "HOLD", "FCU_LAND", "TOUCHDOWN", "DISARM",
                   "DONE", "ABORTED")
TLOG_NAME = "mavlink.tlog"


class SeriesError(SavError, ValueError):
    """A log that cannot be read into series (missing, empty, without a message a fit
    needs); says which file and what is missing."""


@dataclass(frozen=True)
class FlightSeries:
    """One flight on a uniform grid: every array (n,) or (n, 3), NED / FRD as named.

    ``p_ned_m`` is the position the log has (mocap in ours; the FCU's estimate in a bare
    tlog), ``position_source`` says which. ``voltage_v`` is None when the log has none.
    """

    path: Path
    t_s: FloatArray
    p_ned_m: FloatArray
    v_ned_m_s: FloatArray
    roll_rad: FloatArray
    pitch_rad: FloatArray
    yaw_rad: FloatArray
    z_body_ned: FloatArray
    """The body's down axis in NED, (n, 3)."""
    cmd_roll_rad: FloatArray
    cmd_pitch_rad: FloatArray
    thrust_norm: FloatArray
    voltage_v: FloatArray | None
    air: np.ndarray
    position_source: str

    @property
    def position_is_mocap(self) -> bool:
        """Is the position a motion-capture one (it then arrives late: a latency)?"""
        return self.position_source.startswith("mocap")

    @property
    def dt_s(self) -> float:
        """The grid's period, s."""
        return DT_S


def euler_zyx(q_wxyz: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Roll, pitch, yaw (n,) rad (ZYX) of quaternions q_ned_frd (n, 4), w first."""
    w, x, y, z = q_wxyz.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def z_body(roll: FloatArray, pitch: FloatArray, yaw: FloatArray) -> FloatArray:
    """The body's down axis (the third column of R_ned_frd) in NED, (n, 3)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], axis=1)


def _grid(t: FloatArray) -> FloatArray:
    return np.arange(t[0], t[-1], DT_S)


def _interp(t_new: FloatArray, t: FloatArray, x: FloatArray) -> FloatArray:
    if x.ndim == 1:
        return np.interp(t_new, t, x)
    return np.stack([np.interp(t_new, t, c) for c in x.T], axis=1)


def _unwrap_interp(t_new: FloatArray, t: FloatArray, angle: FloatArray) -> FloatArray:
    return np.angle(np.exp(1j * np.interp(t_new, t, np.unwrap(angle))))


def _air_by_height(p_d: FloatArray) -> np.ndarray:
    floor = float(np.nanmedian(p_d[: max(10, len(p_d) // 50)]))
    return np.asarray(floor - p_d > AIR_HEIGHT_M)


def load_series(path: Path | str) -> FlightSeries:
    """The series of the flight at ``path``: a flight directory (or its controller.csv)
    or a tlog file. Raises SeriesError naming the file and what is missing."""
    p = Path(path)
    if p.is_dir() or p.name == CONTROLLER_LOG_NAME:
        return _from_flight_dir(p if p.is_dir() else p.parent)
    if not p.exists():
        raise SeriesError(f"{p}: no such file or directory")
    return _from_tlog(p)


def _from_flight_dir(d: Path) -> FlightSeries:
    csv_path = d / CONTROLLER_LOG_NAME
    if not csv_path.exists():
        raise SeriesError(f"{d}: no {CONTROLLER_LOG_NAME} (not a flight directory)")
    c = read_controller_log(csv_path)
    if len(c["t_s"]) < 100:
        raise SeriesError(f"{csv_path}: {len(c['t_s'])} rows, too short a flight")
    t = c["t_s"]
    tg = _grid(t)
    q = np.stack([c["q_w"], c["q_x"], c["q_y"], c["q_z"]], axis=1)
    roll, pitch, yaw = euler_zyx(q)
    p_ned = np.stack([c["p_n_m"], c["p_e_m"], c["p_d_m"]], axis=1)
    v_ned = np.stack([c["v_n_m_s"], c["v_e_m_s"], c["v_d_m_s"]], axis=1)
    state = c["mission_state"]
    commanded = np.isfinite(c["cmd_thrust_norm"]) & ~np.isin(state, _NOT_COMMANDING)
    usable = commanded & ~np.isin(state, _CARRYING) & np.all(np.isfinite(p_ned), axis=1) \
        & np.all(np.isfinite(v_ned), axis=1) & np.all(np.isfinite(q), axis=1)
    nearest = np.clip(np.searchsorted(t, tg), 0, len(t) - 1)
    fill = {name: np.where(np.isfinite(x), x, 0.0) for name, x in (
        ("thrust", c["cmd_thrust_norm"]), ("cr", c["cmd_roll_rad"]), ("cp", c["cmd_pitch_rad"]))}
    p_g = _interp(tg, t, np.nan_to_num(p_ned))
    air = usable[nearest] & _air_by_height(p_g[:, 2])
    roll_g, pitch_g = _interp(tg, t, np.nan_to_num(roll)), _interp(tg, t, np.nan_to_num(pitch))
    yaw_g = _unwrap_interp(tg, t, np.nan_to_num(yaw))
    tlog = d / TLOG_NAME
    voltage = _voltage_on_daemon_clock(tlog, tg) if tlog.exists() else None
    return FlightSeries(
        path=d, t_s=tg, p_ned_m=p_g, v_ned_m_s=_interp(tg, t, np.nan_to_num(v_ned)),
        roll_rad=roll_g, pitch_rad=pitch_g, yaw_rad=yaw_g,
        z_body_ned=z_body(roll_g, pitch_g, yaw_g),
        cmd_roll_rad=_interp(tg, t, fill["cr"]), cmd_pitch_rad=_interp(tg, t, fill["cp"]),
        thrust_norm=_interp(tg, t, fill["thrust"]), voltage_v=voltage, air=air,
        position_source="mocap (controller.csv)",
    )


def _tlog_messages(path: Path, types: tuple[str, ...]) -> dict[str, list[tuple[float, Any]]]:
    """Each message of ``types`` in the tlog with its record time (s, the recorder's
    wall clock), by type."""
    from pymavlink import mavutil

    try:
        conn = mavutil.mavlink_connection(str(path), dialect="common", robust_parsing=True)
    except OSError as exc:
        raise SeriesError(f"{path}: cannot read: {exc}") from None
    out: dict[str, list[tuple[float, Any]]] = {k: [] for k in types}
    try:
        while True:
            msg = conn.recv_match(type=list(types))
            if msg is None:
                break
            out[msg.get_type()].append((float(getattr(msg, "_timestamp", math.nan)), msg))
    finally:
        conn.close()
    return out


def _voltage_on_daemon_clock(tlog: Path, tg: FloatArray) -> FloatArray | None:
    """SYS_STATUS's battery voltage (V) at the daemon's times tg (s): the tlog's record
    times are mapped to the daemon's clock by the setpoints it sent, which carry that
    clock's time (SET_ATTITUDE_TARGET.time_boot_ms)."""
    msgs = _tlog_messages(tlog, ("SET_ATTITUDE_TARGET", "SYS_STATUS"))
    sp = [(w, m.time_boot_ms * 1e-3) for w, m in msgs["SET_ATTITUDE_TARGET"]]
    volts = [(w, m.voltage_battery * 1e-3) for w, m in msgs["SYS_STATUS"]
             if 0 < m.voltage_battery < 65535]
    if len(sp) < 10 or len(volts) < 2:
        return None
    wall = np.array([w for w, _ in sp])
    t_daemon = np.array([t for _, t in sp])
    order = np.argsort(wall, kind="stable")
    vw = np.array([w for w, _ in volts])
    t_v = np.interp(vw, wall[order], t_daemon[order])
    return np.interp(tg, t_v, np.array([v for _, v in volts]))


def _from_tlog(path: Path) -> FlightSeries:
    types = ("ATTITUDE", "LOCAL_POSITION_NED", "ATTITUDE_TARGET", "SET_ATTITUDE_TARGET",
             "SYS_STATUS", "HEARTBEAT")
    msgs = _tlog_messages(path, types)
    att = [(w, m) for w, m in msgs["ATTITUDE"] if _from_autopilot(m)]
    pos = [(w, m) for w, m in msgs["LOCAL_POSITION_NED"] if _from_autopilot(m)]
    if len(att) < 100 or len(pos) < 100:
        raise SeriesError(f"{path}: needs ATTITUDE and LOCAL_POSITION_NED from the "
                          f"autopilot (found {len(att)} and {len(pos)})")
    # One clock: the autopilot's (time_boot_ms); record times mapped onto it through the
    # ATTITUDE messages, which carry both.
    w_att = np.array([w for w, _ in att])
    t_att = np.array([m.time_boot_ms * 1e-3 for _, m in att])
    order = np.argsort(w_att, kind="stable")

    def on_fcu_clock(wall: FloatArray) -> FloatArray:
        return np.interp(wall, w_att[order], t_att[order])

    tg = _grid(np.unique(t_att))
    roll = np.array([m.roll for _, m in att])
    pitch = np.array([m.pitch for _, m in att])
    yaw = np.array([m.yaw for _, m in att])
    t_pos = np.array([m.time_boot_ms * 1e-3 for _, m in pos])
    p = np.array([[m.x, m.y, m.z] for _, m in pos])
    v = np.array([[m.vx, m.vy, m.vz] for _, m in pos])
    # The setpoint: a companion's as sent (its own clock: placed by record time), else
    # the autopilot's own ATTITUDE_TARGET.
    sent = msgs["SET_ATTITUDE_TARGET"]
    if len(sent) >= 100:
        t_sp = on_fcu_clock(np.array([w for w, _ in sent]))
        sp = [m for _, m in sent]
    else:
        own = [(w, m) for w, m in msgs["ATTITUDE_TARGET"] if _from_autopilot(m)]
        if len(own) < 10:
            raise SeriesError(f"{path}: no attitude setpoint (SET_ATTITUDE_TARGET sent, "
                              "or ATTITUDE_TARGET from the autopilot)")
        t_sp = np.array([m.time_boot_ms * 1e-3 for _, m in own])
        sp = [m for _, m in own]
    q_sp = np.array([m.q for m in sp], dtype=np.float64)
    thrust = np.array([m.thrust for m in sp], dtype=np.float64)
    cr, cp, _ = euler_zyx(q_sp)
    o_sp = np.argsort(t_sp, kind="stable")
    o_pos = np.argsort(t_pos, kind="stable")
    o_att = np.argsort(t_att, kind="stable")
    roll_g = np.interp(tg, t_att[o_att], roll[o_att])
    pitch_g = np.interp(tg, t_att[o_att], pitch[o_att])
    yaw_g = _unwrap_interp(tg, t_att[o_att], yaw[o_att])
    p_g = _interp(tg, t_pos[o_pos], p[o_pos])
    thrust_g = np.interp(tg, t_sp[o_sp], thrust[o_sp])
    armed = _armed_on(msgs["HEARTBEAT"], on_fcu_clock, tg)
    volts = [(w, m.voltage_battery * 1e-3) for w, m in msgs["SYS_STATUS"]
             if _from_autopilot(m) and 0 < m.voltage_battery < 65535]
    voltage = None
    if len(volts) >= 2:
        voltage = np.interp(tg, on_fcu_clock(np.array([w for w, _ in volts])),
                            np.array([x for _, x in volts]))
    return FlightSeries(
        path=path, t_s=tg, p_ned_m=p_g, v_ned_m_s=_interp(tg, t_pos[o_pos], v[o_pos]),
        roll_rad=roll_g, pitch_rad=pitch_g, yaw_rad=yaw_g,
        z_body_ned=z_body(roll_g, pitch_g, yaw_g),
        cmd_roll_rad=np.interp(tg, t_sp[o_sp], cr[o_sp]),
        cmd_pitch_rad=np.interp(tg, t_sp[o_sp], cp[o_sp]),
        thrust_norm=thrust_g, voltage_v=voltage,
        air=armed & _air_by_height(p_g[:, 2]) & (thrust_g > 0.02),
        position_source="the autopilot's estimate (LOCAL_POSITION_NED)",
    )


def _from_autopilot(msg: Any) -> bool:
    return bool(msg.get_srcComponent() == 1)


def _armed_on(heartbeats: list[tuple[float, Any]],
              on_fcu_clock: Callable[[FloatArray], FloatArray],
              tg: FloatArray) -> np.ndarray:
    """Armed (MAV_MODE_FLAG_SAFETY_ARMED) at each grid time, by the autopilot's
    heartbeats; all True when it sent none."""
    hb = [(w, m) for w, m in heartbeats if _from_autopilot(m)]
    if not hb:
        return np.ones(len(tg), dtype=bool)
    t_hb = on_fcu_clock(np.array([w for w, _ in hb]))
    flags = np.array([(m.base_mode & 128) != 0 for _, m in hb])
    idx = np.clip(np.searchsorted(t_hb, tg, side="right") - 1, 0, len(hb) - 1)
    return np.asarray(flags[idx])
