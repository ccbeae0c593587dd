#!/usr/bin/env python3
"""Hover at 1 m with plain pymavlink against a PX4 (or ``sav-sitl``), then land.

    sav-sitl &                  # or a real PX4 SITL: both send to UDP 14540
    python examples/hover.py [--url udpin:0.0.0.0:14540] [--alt 1.0] [--hover-s 5]

Streams SET_ATTITUDE_TARGET at 50 Hz: level attitude, thrust from an altitude PID on
LOCAL_POSITION_NED around the hover thrust read from the vehicle (MPC_THR_HOVER).
Switches to OFFBOARD, arms (retrying while the estimator settles), climbs, hovers,
then commands NAV_LAND and waits for the vehicle to disarm itself after landing.
Imports nothing from this project: what works here works for any MAVLink client.
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

PX4_MAIN_OFFBOARD = 6
SETPOINT_PERIOD_S = 0.02  # 50 Hz


def read_hover_thrust(conn, timeout_s: float = 5.0) -> float:
    """MPC_THR_HOVER by PARAM_REQUEST_READ (REAL32, so no bytewise decoding needed)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.param_request_read_send(conn.target_system, conn.target_component,
                                         b"MPC_THR_HOVER", -1)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == "MPC_THR_HOVER":
            if msg.param_type == mavutil.mavlink.MAV_PARAM_TYPE_REAL32:
                return float(msg.param_value)
            return float(struct.unpack("<i", struct.pack("<f", msg.param_value))[0])
    raise TimeoutError("no PARAM_VALUE for MPC_THR_HOVER")


class AltitudePid:
    """Thrust from altitude error around the hover thrust (NED z, m; vz m/s).

    PD on the error with the reference's climb rate fed forward; the integrator only
    runs near the target so the climb does not wind it up.
    """

    def __init__(self, hover: float, kp: float = 0.2, ki: float = 0.15, kd: float = 0.22):
        self.hover, self.kp, self.ki, self.kd = hover, kp, ki, kd
        self.integral = 0.0

    def thrust(self, z_sp: float, vz_sp: float, z: float, vz: float, dt: float) -> float:
        err = z - z_sp  # positive when too low (NED)
        if abs(err) < 0.2:
            self.integral = max(-2.0, min(2.0, self.integral + err * dt))
        t = self.hover + self.kp * err + self.ki * self.integral + self.kd * (vz - vz_sp)
        return max(0.0, min(1.0, t))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="udpin:0.0.0.0:14540")
    ap.add_argument("--alt", type=float, default=1.0, help="hover height above start, m")
    ap.add_argument("--hover-s", type=float, default=5.0, help="time to hover, s")
    args = ap.parse_args()

    conn = mavutil.mavlink_connection(args.url, source_system=1, source_component=191)
    print("waiting for heartbeat ...", flush=True)
    conn.wait_heartbeat(timeout=30)
    print(f"vehicle {conn.target_system}/{conn.target_component}", flush=True)
    hover = read_hover_thrust(conn)
    print(f"MPC_THR_HOVER = {hover:.3f}", flush=True)

    pid = AltitudePid(hover)
    z0 = None
    z = vz = 0.0
    armed = False
    mode_main = 0
    thrust = 0.0
    phase = "prestream"
    t_phase = time.monotonic()
    t_climb = t_phase
    next_sp = time.monotonic()
    next_cmd = 0.0
    last_print = 0.0
    deadline = time.monotonic() + 120.0

    def command(cmd: int, *p: float) -> None:
        params = list(p) + [0.0] * (7 - len(p))
        conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *params)

    while time.monotonic() < deadline:
        now = time.monotonic()
        msg = conn.recv_match(blocking=True, timeout=max(0.0, next_sp - now))
        while msg is not None:
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                z, vz = msg.z, msg.vz
                if z0 is None:
                    z0 = z
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                mode_main = (msg.custom_mode >> 16) & 0xFF
            elif kind == "STATUSTEXT":
                print(f"  vehicle says: {msg.text}", flush=True)
            msg = conn.recv_match(blocking=False)
        now = time.monotonic()
        if now < next_sp:
            continue
        next_sp += SETPOINT_PERIOD_S
        if now - next_sp > 0.2:
            next_sp = now + SETPOINT_PERIOD_S

        # The altitude target ramps up at 0.5 m/s: no step for the PID to overshoot on.
        z_ref = z0 or 0.0
        ramp = min(args.alt, 0.5 * (now - t_climb)) if phase in ("climb", "hover") else 0.0
        target_z = z_ref - ramp
        target_vz = -0.5 if phase in ("climb", "hover") and ramp < args.alt else 0.0
        if phase == "prestream":
            thrust = 0.0
            if now - t_phase > 1.0:
                phase, t_phase = "arming", now
        elif phase == "arming":
            thrust = 0.0
            if mode_main != PX4_MAIN_OFFBOARD and now > next_cmd:
                command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD)
                next_cmd = now + 0.5
            elif mode_main == PX4_MAIN_OFFBOARD and not armed and now > next_cmd:
                command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                next_cmd = now + 0.5
            if armed and mode_main == PX4_MAIN_OFFBOARD:
                print("armed in OFFBOARD, climbing", flush=True)
                phase, t_phase = "climb", now
                t_climb = now
                # The reference point is taken now, after the estimator has settled.
                z0 = z
                pid.integral = 0.0
        elif phase in ("climb", "hover"):
            thrust = pid.thrust(target_z, target_vz, z, vz, SETPOINT_PERIOD_S)
            if phase == "climb" and ramp >= args.alt and abs(z - target_z) < 0.05:
                phase, t_phase = "hover", now
                print(f"reached {args.alt:.2f} m, hovering {args.hover_s:.0f} s", flush=True)
            if phase == "hover" and now - t_phase > args.hover_s:
                print("landing (NAV_LAND)", flush=True)
                command(mavutil.mavlink.MAV_CMD_NAV_LAND)
                phase, t_phase = "land", now
            if not armed:
                print("vehicle disarmed unexpectedly", flush=True)
                return 1
        elif phase == "land" and not armed:
            print(f"landed and disarmed (altitude {(z0 or 0.0) - z:+.2f} m)", flush=True)
            return 0

        if phase in ("climb", "hover") and now - last_print > 0.5:
            print(f"  altitude {(z0 or 0.0) - z:+.3f} m  thrust {thrust:.3f}", flush=True)
            last_print = now
        conn.mav.set_attitude_target_send(
            0, conn.target_system, conn.target_component, 0b00000111,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust)
    print("timed out", flush=True)
    return 1


if __name__ == "__main__":
    sys.exit(main())
