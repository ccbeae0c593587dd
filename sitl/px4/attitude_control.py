"""PX4-like multicopter attitude and rate control (plain floats, any rate >= 250 Hz).

Attitude: P control on the quaternion error with roll/pitch prioritised over yaw (the
"reduced attitude" of PX4's mc_att_control: the thrust axis is turned first, the yaw
error only with weight MC_YAW_WEIGHT), a world-frame yaw-rate feed-forward, body-rate
limits. Rate: PID on the body rates with the D term on the measured angular
acceleration (low-pass filtered), integrator with PX4's error-dependent factor and a
limit, reset while landed. Output: normalised torque in [-1, 1] for the mixer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.px4.fmath import Quat, Vec3, clamp, q_between, q_canonical, q_conj, q_dcm_z, q_mul
from sitl.px4.params import ParamTable


@dataclass(frozen=True)
class AttitudeGains:
    """Attitude P gains (1/s: rad/s of rate per rad of error), yaw weight, rate limits (rad/s)."""

    roll_p: float = 6.5
    pitch_p: float = 6.5
    yaw_p: float = 2.8
    yaw_weight: float = 0.4
    roll_rate_max: float = math.radians(220.0)
    pitch_rate_max: float = math.radians(220.0)
    yaw_rate_max: float = math.radians(200.0)

    @classmethod
    def from_params(cls, p: ParamTable) -> AttitudeGains:
        """Gains from MC_ROLL_P, MC_PITCH_P, MC_YAW_P, MC_YAW_WEIGHT, MC_*RATE_MAX (deg/s)."""
        return cls(
            roll_p=p.get("MC_ROLL_P"),
            pitch_p=p.get("MC_PITCH_P"),
            yaw_p=p.get("MC_YAW_P"),
            yaw_weight=p.get("MC_YAW_WEIGHT"),
            roll_rate_max=math.radians(p.get("MC_ROLLRATE_MAX")),
            pitch_rate_max=math.radians(p.get("MC_PITCHRATE_MAX")),
            yaw_rate_max=math.radians(p.get("MC_YAWRATE_MAX")),
        )


@dataclass(frozen=True)
class RateGains:
    """Rate PID gains per body axis (FRD): P (1/(rad/s)), I (1/rad), D (1/(rad/s^2)).

    int_limit: integrator limit (normalised torque). dterm_cutoff_hz: low-pass on the
    angular acceleration the D term sees.
    """

    p: Vec3 = (0.15, 0.15, 0.2)
    i: Vec3 = (0.2, 0.2, 0.1)
    d: Vec3 = (0.003, 0.003, 0.0)
    int_limit: Vec3 = (0.3, 0.3, 0.3)
    dterm_cutoff_hz: float = 30.0

    @classmethod
    def from_params(cls, p: ParamTable) -> RateGains:
        """Gains from MC_ROLLRATE_P/I/D, MC_PITCHRATE_P/I/D, MC_YAWRATE_P/I."""
        return cls(
            p=(p.get("MC_ROLLRATE_P"), p.get("MC_PITCHRATE_P"), p.get("MC_YAWRATE_P")),
            i=(p.get("MC_ROLLRATE_I"), p.get("MC_PITCHRATE_I"), p.get("MC_YAWRATE_I")),
            d=(p.get("MC_ROLLRATE_D"), p.get("MC_PITCHRATE_D"), 0.0),
        )


class AttitudeControl:
    """Quaternion attitude controller: ``update(q, q_sp, yaw_rate_ff) -> w_sp_frd``."""

    def __init__(self, gains: AttitudeGains | None = None) -> None:
        self.set_gains(gains or AttitudeGains())

    def set_gains(self, gains: AttitudeGains) -> None:
        """Take new gains; the yaw gain is rescaled by the yaw weight like PX4 does."""
        self.gains = gains
        self._yaw_w = clamp(gains.yaw_weight, 0.0, 1.0)
        yaw_p = gains.yaw_p / self._yaw_w if self._yaw_w > 1e-4 else gains.yaw_p
        self._k = (gains.roll_p, gains.pitch_p, yaw_p)
        self._lim = (gains.roll_rate_max, gains.pitch_rate_max, gains.yaw_rate_max)

    def update(self, q_ned_frd: Quat, q_sp_ned_frd: Quat, yaw_rate_ff_rad_s: float) -> Vec3:
        """Body-rate setpoint (FRD, rad/s) to turn attitude ``q_ned_frd`` into ``q_sp_ned_frd``.

        yaw_rate_ff_rad_s: world-frame yaw rate to add (NaN or 0 for none).
        """
        q = q_ned_frd
        qd = q_sp_ned_frd
        e_z = q_dcm_z(q)
        e_z_d = q_dcm_z(qd)
        qd_red = q_between(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            # Thrust axes exactly opposite: the reduced attitude is undefined, use the full one.
            qd_red = qd
        else:
            qd_red = q_mul(qd_red, q)
        q_mix = q_canonical(q_mul(q_conj(qd_red), qd))
        mw = clamp(q_mix[0], -1.0, 1.0)
        mz = clamp(q_mix[3], -1.0, 1.0)
        yw = self._yaw_w
        qd = q_mul(qd_red, (math.cos(yw * math.acos(mw)), 0.0, 0.0, math.sin(yw * math.asin(mz))))
        qe = q_canonical(q_mul(q_conj(q), qd))
        k = self._k
        r0 = 2.0 * qe[1] * k[0]
        r1 = 2.0 * qe[2] * k[1]
        r2 = 2.0 * qe[3] * k[2]
        if yaw_rate_ff_rad_s == yaw_rate_ff_rad_s and yaw_rate_ff_rad_s != 0.0:
            # World z axis in body coordinates: third row of R(q).
            w, x, y, z = q
            zb = (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
            r0 += zb[0] * yaw_rate_ff_rad_s
            r1 += zb[1] * yaw_rate_ff_rad_s
            r2 += zb[2] * yaw_rate_ff_rad_s
        lim = self._lim
        return (clamp(r0, -lim[0], lim[0]), clamp(r1, -lim[1], lim[1]), clamp(r2, -lim[2], lim[2]))


class RateControl:
    """Body-rate PID: ``update(w_sp, w, dt, landed) -> torque_norm_frd`` in [-1, 1]."""

    def __init__(self, gains: RateGains | None = None) -> None:
        self.gains = gains or RateGains()
        self._int = [0.0, 0.0, 0.0]
        self._w_prev: Vec3 | None = None
        self._acc = [0.0, 0.0, 0.0]

    def set_gains(self, gains: RateGains) -> None:
        """Take new gains (the integrator is kept)."""
        self.gains = gains

    def reset_integral(self) -> None:
        """Zero the integrator (PX4 does this while landed)."""
        self._int = [0.0, 0.0, 0.0]

    @property
    def integral(self) -> Vec3:
        """Current integrator state (normalised torque)."""
        return (self._int[0], self._int[1], self._int[2])

    def update(self, w_sp_frd: Vec3, w_frd: Vec3, dt_s: float, landed: bool) -> Vec3:
        """Normalised torque (FRD, each in [-1, 1]) from rate setpoint and rates (rad/s)."""
        g = self.gains
        if self._w_prev is None or dt_s <= 0.0:
            self._w_prev = w_frd
        alpha = 1.0
        if g.dterm_cutoff_hz > 0.0 and dt_s > 0.0:
            rc = 1.0 / (2.0 * math.pi * g.dterm_cutoff_hz)
            alpha = dt_s / (rc + dt_s)
        out = [0.0, 0.0, 0.0]
        wp = self._w_prev
        for i in range(3):
            raw_acc = (w_frd[i] - wp[i]) / dt_s if dt_s > 0.0 else 0.0
            self._acc[i] += alpha * (raw_acc - self._acc[i])
            err = w_sp_frd[i] - w_frd[i]
            u = g.p[i] * err + self._int[i] - g.d[i] * self._acc[i]
            out[i] = clamp(u, -1.0, 1.0)
            if not landed and dt_s > 0.0:
                # Integrate less when the error is large (PX4: zero at 400 deg/s).
                f = err / math.radians(400.0)
                f = max(0.0, 1.0 - f * f)
                new = self._int[i] + f * g.i[i] * err * dt_s
                lim = g.int_limit[i]
                if math.isfinite(new):
                    self._int[i] = clamp(new, -lim, lim)
        self._w_prev = w_frd
        if landed:
            self.reset_integral()
        return (out[0], out[1], out[2])
