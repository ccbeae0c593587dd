#!/usr/bin/env python3
"""Hover at 1 m with plain pymavlink against an ArduCopter (or ``sav-sitl --autopilot
ardupilot``), in GUIDED_NOGPS with direct thrust, then land.

    sav-sitl --autopilot ardupilot &          # serves TCP 5760, boots when we connect
    python examples/hover_ardupilot.py [--url tcp:127.0.0.1:5760] [--alt 1.0] [--hover-s 5]

What an ArduCopter needs, in order: wait for "ArduPilot Ready" (commands before it are
acked and lost); GUID_OPTIONS 8 so that SET_ATTITUDE_TARGET's thrust is thrust (not a
climb rate); ask for the streams (nothing is sent unasked); GUIDED_NOGPS (20), checked in
the heartbeat; arm, retrying until the pre-arm checks pass (about 23 s after boot with
the default checks); the motors wait 2 s after arming; positive thrust takes off. The
loop runs on the vehicle's clock: one step per ATTITUDE message (50 Hz), altitude from
GLOBAL_POSITION_INT.relative_alt (the barometer; no position source is needed). NAV_LAND
lands and disarms. Imports nothing from this project.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

GUIDED_NOGPS = 20
LAND = 9
RATE_HZ = 50.0
MAV = mavutil.mavlink


def command(conn, cmd: int, *p: float) -> None:
    params = list(p) + [0.0] * (7 - len(p))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *params)


def wait_ready(conn, timeout_s: float) -> None:
    """Until "ArduPilot Ready", or a heartbeat saying the vehicle is past booting."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            print(f"  vehicle says: {m.text}", flush=True)
            if "ArduPilot Ready" in m.text:
                return
        elif m.get_srcComponent() == 1 and m.system_status not in (MAV.MAV_STATE_BOOT,
                                                                   MAV.MAV_STATE_UNINIT):
            return
    raise TimeoutError("the vehicle did not become ready")


def set_param(conn, name: str, value: float, timeout_s: float = 5.0) -> float:
    """PARAM_SET until the echo (ArduPilot sends integers as plain float values)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.param_set_send(conn.target_system, conn.target_component, name.encode(),
                                value, MAV.MAV_PARAM_TYPE_REAL32)
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if m is not None and m.param_id == name:
            return float(m.param_value)
    raise TimeoutError(f"no echo for {name}")


def read_param(conn, name: str, timeout_s: float = 5.0) -> float:
    """PARAM_REQUEST_READ by name."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.param_request_read_send(conn.target_system, conn.target_component,
                                         name.encode(), -1)
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if m is not None and m.param_id == name:
            return float(m.param_value)
    raise TimeoutError(f"no PARAM_VALUE for {name}")


def request_stream(conn, msg_id: int, rate_hz: float, timeout_s: float = 5.0) -> None:
    """SET_MESSAGE_INTERVAL until acked."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        command(conn, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if m is not None and m.command == MAV.MAV_CMD_SET_MESSAGE_INTERVAL:
            return
    raise TimeoutError(f"stream {msg_id} not acknowledged")


class AltitudePid:
    """Thrust from the height error (m, up) around the hover thrust; the integrator
    only runs near the target, so the climb does not wind it up."""

    def __init__(self, hover: float, kp: float = 0.15, ki: float = 0.1, kd: float = 0.12):
        self.hover, self.kp, self.ki, self.kd = hover, kp, ki, kd
        self.integral = 0.0

    def thrust(self, h_sp: float, vz_sp: float, h: float, vz: float, dt: float) -> float:
        err = h_sp - h
        if abs(err) < 0.2:
            self.integral = max(-2.0, min(2.0, self.integral + err * dt))
        t = self.hover + self.kp * err + self.ki * self.integral + self.kd * (vz_sp - vz)
        return max(0.0, min(1.0, t))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="tcp:127.0.0.1:5760")
    ap.add_argument("--alt", type=float, default=1.0, help="hover height, m")
    ap.add_argument("--hover-s", type=float, default=5.0, help="time to hover, s")
    ap.add_argument("--timeout-s", type=float, default=180.0, help="give up after, wall s")
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(args.url, source_system=1, source_component=191)
    print("waiting for heartbeat ...", flush=True)
    conn.wait_heartbeat(timeout=30)
    print(f"vehicle {conn.target_system}/{conn.target_component}", flush=True)
    wait_ready(conn, 30.0)
    print(f"GUID_OPTIONS = {set_param(conn, 'GUID_OPTIONS', 8):.0f}", flush=True)
    hover = read_param(conn, "MOT_THST_HOVER")
    print(f"MOT_THST_HOVER = {hover:.3f}", flush=True)
    request_stream(conn, MAV.MAVLINK_MSG_ID_ATTITUDE, RATE_HZ)
    request_stream(conn, MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, RATE_HZ)

    pid = AltitudePid(hover)
    armed = False
    mode = -1
    h = vz = 0.0
    phase = "mode"
    t = t_phase = t_next_cmd = 0.0
    t_climb = h0 = 0.0
    last_print = 0.0
    deadline = time.monotonic() + args.timeout_s
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=1.0)
        if m is None:
            continue
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            armed = bool(m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = m.custom_mode
        elif kind == "STATUSTEXT":
            print(f"  vehicle says: {m.text}", flush=True)
        elif kind == "GLOBAL_POSITION_INT":
            h, vz = m.relative_alt * 1e-3, -m.vz * 0.01
        if kind != "ATTITUDE":
            continue
        # One control step per ATTITUDE: the loop runs on the vehicle's clock.
        t = m.time_boot_ms * 1e-3
        thrust = None
        if phase == "mode":
            if mode == GUIDED_NOGPS:
                phase, t_phase = "arm", t
            elif t >= t_next_cmd:
                command(conn, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        GUIDED_NOGPS)
                t_next_cmd = t + 1.0
        elif phase == "arm":
            thrust = 0.0
            if armed:
                print(f"armed at t={t:.1f} s; the motors start 2 s later", flush=True)
                phase, t_phase = "climb", t
                t_climb = t + 2.5
                h0 = h
            elif t >= t_next_cmd:
                command(conn, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                t_next_cmd = t + 1.0
        elif phase in ("climb", "hover"):
            if not armed:
                print("vehicle disarmed unexpectedly", flush=True)
                return 1
            ramp = min(args.alt, 0.5 * max(0.0, t - t_climb))
            vz_sp = 0.5 if 0.0 < ramp < args.alt else 0.0
            thrust = pid.thrust(h0 + ramp, vz_sp, h, vz, 1.0 / RATE_HZ)
            if phase == "climb" and ramp >= args.alt and abs(h - h0 - args.alt) < 0.05:
                print(f"reached {args.alt:.2f} m, hovering {args.hover_s:.0f} s", flush=True)
                phase, t_phase = "hover", t
            if phase == "hover" and t - t_phase > args.hover_s:
                print("landing (NAV_LAND)", flush=True)
                phase, t_phase = "land", t
                t_next_cmd = 0.0
        elif phase == "land":
            if mode != LAND and t >= t_next_cmd:
                command(conn, MAV.MAV_CMD_NAV_LAND)
                t_next_cmd = t + 1.0
            if not armed:
                print(f"landed and disarmed (height {h - h0:+.2f} m)", flush=True)
                return 0
        if thrust is not None:
            conn.mav.set_attitude_target_send(
                0, conn.target_system, conn.target_component, 0b00000111,
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust)
            if phase in ("climb", "hover") and t - last_print > 0.5:
                print(f"  height {h - h0:+.3f} m  thrust {thrust:.3f}", flush=True)
                last_print = t
    print("timed out", flush=True)
    return 1


if __name__ == "__main__":
    sys.exit(main())
