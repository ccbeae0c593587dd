"""Cascaded PID baseline, shaped like PX4's multicopter position controller.

Position P -> velocity setpoint (limited per axis: horizontal speed, climb, descent) ->
velocity PID with tracking anti-windup -> acceleration setpoint (NED) -> specific thrust
vector, vertical first: the climb part is kept within the thrust limits, the horizontal
part is cut to the tilt limit and to what thrust is left -> attitude (yaw from the
reference) and collective thrust, mapped to [0, 1] with the hover thrust.

API: ``PidController(config).command(state, reference, t_s, d_ned)`` (the ``Controller``
call: the reference sampled at t_s), ``solve(state, ref, d_ned=None, t_s=None) ->
AttitudeThrustCommand`` (the same command type as the NMPC) and ``reset()``. ``ref`` is a
``ReferenceSample``, or a ``ReferenceHorizon`` as the NMPC takes (its first point is
used). ``t_s`` (s) defaults to the reference's time; the step length is the difference
to the previous call (the nominal ``dt_s`` on the first call and after a gap). The
disturbance d_ned is used only if ``config.use_disturbance_ff``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sav_offboard.config.control import PidConfig
from sav_offboard.control.reference import Reference, ReferenceHorizon
from sav_offboard.control.saturation import thrust_acc_max
from sav_offboard.control.types import (
    AttitudeThrustCommand,
    CommandStatus,
    ReferenceSample,
    VehicleState,
    thrust_norm_from_acc,
)
from sav_offboard.frames import GRAVITY_M_S2, FloatArray, quat_to_euler, wrap_pi

_E3 = np.array([0.0, 0.0, 1.0])
_GAP_FACTOR = 5.0
"""A step longer than this many nominal periods is a gap: integrate one nominal step only."""


def attitude_from_thrust(thrust_ned: FloatArray, yaw_rad: float) -> tuple[float, float]:
    """Roll and pitch (rad, ZYX) that point the thrust along ``thrust_ned`` (3,), NED.

    The thrust acts along -z of FRD, so the body z axis is -thrust / |thrust|; with
    R = Rz(yaw) Ry(pitch) Rx(roll), Rz(-yaw) z_body = (cos r sin p, -sin r, cos r cos p).
    """
    n = float(np.linalg.norm(thrust_ned))
    z_b = -thrust_ned / n if n > 1e-9 else _E3
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    u1 = cy * z_b[0] + sy * z_b[1]
    u2 = -sy * z_b[0] + cy * z_b[1]
    u3 = float(z_b[2])
    roll = math.atan2(-u2, math.hypot(u1, u3))
    pitch = math.atan2(u1, u3)
    return roll, pitch


def _finite(*arrays: object) -> bool:
    try:
        return all(bool(np.all(np.isfinite(np.asarray(a, dtype=np.float64)))) for a in arrays)
    except (TypeError, ValueError):
        return False


class PidController:
    """PX4-like cascaded position/velocity controller; see the module docstring."""

    def __init__(self, config: PidConfig | None = None) -> None:
        self.config = config or PidConfig()
        c = self.config
        self._g = GRAVITY_M_S2
        self._kp_pos = np.array([c.pos_p_xy, c.pos_p_xy, c.pos_p_z])
        self._kp_vel = np.array([c.vel_p_xy, c.vel_p_xy, c.vel_p_z])
        self._ki_vel = np.array([c.vel_i_xy, c.vel_i_xy, c.vel_i_z])
        self._kd_vel = np.array([c.vel_d_xy, c.vel_d_xy, c.vel_d_z])
        # tracking anti-windup gain, as PX4's (2 / P): unwinds within about half a
        # velocity-loop time constant once the output saturates
        self._k_aw = 2.0 / np.maximum(self._kp_vel, 1e-3)
        self._tan_tilt = math.tan(c.tilt_max_rad)
        # what full collective gives, if less than the configured bound
        self._thrust_max_m_s2 = min(c.thrust_acc_max_m_s2,
                                    thrust_acc_max(c.hover_thrust_norm, self._g))
        self.reset()

    def reset(self) -> None:
        """Forget the integrator, the derivative filter and the last call time."""
        self._integral = np.zeros(3)
        self._v_prev: FloatArray | None = None
        self._v_dot = np.zeros(3)
        self._t_prev: float | None = None

    @property
    def integral_ned(self) -> FloatArray:
        """The velocity integrator (3,), m/s^2, NED (a copy)."""
        return self._integral.copy()

    def command(
        self, state: VehicleState, reference: Reference, t_s: float, d_ned: FloatArray
    ) -> AttitudeThrustCommand:
        """``solve`` on the reference's sample at ``t_s`` (s); see ``Controller``."""
        return self.solve(state, reference.sample(t_s), d_ned, t_s)

    def solve(
        self,
        state: VehicleState,
        ref: ReferenceSample | ReferenceHorizon,
        d_ned: FloatArray | None = None,
        t_s: float | None = None,
    ) -> AttitudeThrustCommand:
        """Command for ``state`` to follow ``ref`` at time ``t_s`` (s, default ``ref.t_s``).

        state: p_ned (3,) m, v_ned (3,) m/s, q_ned_frd (4,); ref: p/v/a NED and yaw (a
        horizon: its first point); d_ned (3,) m/s^2 NED, used as feed-forward only if
        enabled in the config. Non-finite inputs give the safe level command with
        CommandStatus.BAD_INPUT.
        """
        t0 = time.perf_counter()
        c = self.config
        if isinstance(ref, ReferenceHorizon):
            ref = ref.at(0)
        t = ref.t_s if t_s is None else t_s
        use_d = c.use_disturbance_ff and d_ned is not None
        if not _finite(
            state.p_ned,
            state.v_ned,
            state.q_ned_frd,
            ref.p_ned,
            ref.v_ned,
            ref.a_ned,
            ref.yaw_rad,
            t,
        ) or (use_d and not _finite(d_ned)):
            return self._safe(state, ref, t0)

        dt, fresh = self._step_length(float(t))
        p = np.asarray(state.p_ned, dtype=np.float64)
        v = np.asarray(state.v_ned, dtype=np.float64)

        v_sp = np.asarray(ref.v_ned, dtype=np.float64) + self._kp_pos * (ref.p_ned - p)
        v_sp = self._limit_velocity(v_sp)
        e_v = v_sp - v

        # D acts on the measured velocity (no kick from setpoint steps), low-passed
        if fresh and self._v_prev is not None:
            alpha = dt / (dt + 1.0 / (2.0 * math.pi * c.d_filter_hz))
            self._v_dot += alpha * ((v - self._v_prev) / dt - self._v_dot)
        else:
            self._v_dot = np.zeros(3)
        self._v_prev = v.copy()

        acc_sp = (
            np.asarray(ref.a_ned, dtype=np.float64)
            + self._kp_vel * e_v
            + self._integral
            - self._kd_vel * self._v_dot
        )
        if use_d:
            acc_sp = acc_sp - np.asarray(d_ned, dtype=np.float64)

        thrust_raw = acc_sp - self._g * _E3
        thrust_ned = self._limit_thrust(thrust_raw)
        # tracking anti-windup: the integrator also integrates what saturation cut off
        self._integral += dt * (self._ki_vel * e_v + self._k_aw * (thrust_ned - thrust_raw))
        np.clip(self._integral, -c.int_limit_m_s2, c.int_limit_m_s2, out=self._integral)

        yaw = wrap_pi(float(ref.yaw_rad))
        roll, pitch = attitude_from_thrust(thrust_ned, yaw)
        thrust_acc = float(np.linalg.norm(thrust_ned))
        return AttitudeThrustCommand(
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            thrust_norm=thrust_norm_from_acc(thrust_acc, c.hover_thrust_norm, self._g),
            thrust_acc_m_s2=thrust_acc,
            status=CommandStatus.OK,
            solve_time_s=time.perf_counter() - t0,
        )

    def _step_length(self, t: float) -> tuple[float, bool]:
        """Step since the previous call (s) and whether it is a regular one."""
        nominal = self.config.dt_s
        prev, self._t_prev = self._t_prev, t
        if prev is None:
            return nominal, False
        dt = t - prev
        if not (0.0 < dt <= _GAP_FACTOR * nominal):
            return nominal, False
        return dt, True

    def _limit_velocity(self, v_sp: FloatArray) -> FloatArray:
        c = self.config
        out = v_sp.copy()
        n_xy = math.hypot(out[0], out[1])
        if n_xy > c.vel_max_xy_m_s:
            out[0:2] *= c.vel_max_xy_m_s / n_xy
        # NED: negative z velocity is a climb
        out[2] = min(max(out[2], -c.vel_max_up_m_s), c.vel_max_down_m_s)
        return out

    def _limit_thrust(self, thrust_ned: FloatArray) -> FloatArray:
        """Vertical first: keep the upward part within [min, max], then cut the horizontal
        part to the tilt limit and to the thrust left over."""
        c = self.config
        t_max = self._thrust_max_m_s2
        up = min(max(-float(thrust_ned[2]), c.thrust_acc_min_m_s2), t_max)
        xy_max = min(up * self._tan_tilt, math.sqrt(max(t_max**2 - up * up, 0.0)))
        tx, ty = float(thrust_ned[0]), float(thrust_ned[1])
        n_xy = math.hypot(tx, ty)
        if n_xy > xy_max:
            scale = xy_max / n_xy
            tx, ty = tx * scale, ty * scale
        return np.array([tx, ty, -up])

    def _safe(self, state: VehicleState, ref: ReferenceSample, t0: float) -> AttitudeThrustCommand:
        """Level attitude at hover thrust; yaw from the reference, else the vehicle's."""
        yaw = float(ref.yaw_rad) if _finite(ref.yaw_rad) else math.nan
        if not math.isfinite(yaw):
            yaw = quat_to_euler(state.q_ned_frd)[2] if _finite(state.q_ned_frd) else 0.0
            if not math.isfinite(yaw):
                yaw = 0.0
        c = self.config
        return AttitudeThrustCommand(
            roll_rad=0.0,
            pitch_rad=0.0,
            yaw_rad=wrap_pi(yaw),
            thrust_norm=thrust_norm_from_acc(self._g, c.hover_thrust_norm, self._g),
            thrust_acc_m_s2=self._g,
            status=CommandStatus.BAD_INPUT,
            solve_time_s=time.perf_counter() - t0,
            detail="non-finite state or reference",
        )
