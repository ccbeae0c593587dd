"""Where the IMU says the vehicle is: a prediction of the mocap pose that does not come
from the mocap, for gating it by innovation.

A flight stack does not believe external vision on its own word: PX4's EKF2 fuses a
vision position only when its innovation against the IMU-driven prediction passes
``EKF2_EV_GATE`` standard deviations (src/modules/ekf2/EKF/aid_sources/external_vision/
ev_pos_control.cpp, ``updateEvPosFusion`` / ``fuseHorizontalPosition``), and ArduPilot's
EKF3 likewise (``EK3_POS_I_GATE``, AP_NavEKF3_PosVelFusion.cpp ``FuseVelPosNED``). A
frozen tracker, a jump or a slow drift of the reported position is then at odds with the
accelerometer, which felt no such motion.

``InertialPrediction`` is that prediction, per NED axis: position and velocity driven by
the FCU's accelerometer (HIGHRES_IMU's specific force, rotated by the FCU's attitude, plus
gravity), less an accelerometer bias estimate, corrected by each accepted pose with
fixed gains (a complementary filter: poles at ``-bandwidth_rad_s`` twice for position
and velocity, at ``-bias_bandwidth_rad_s`` for the bias). Between accepted poses it runs
on the IMU alone. ``innovation_m(p_ned)`` is the distance of a pose from it; the gate
allows ``gate_m`` plus ``walk_m_s1_5 t^1.5`` after ``t`` s without an accepted pose
(the prediction's own error growing: 0.33 m after 3 s, so a 0.5 m jump lasting 3 s is
rejected throughout, and the truth after it taken again). A slow drift is caught as the
prediction follows the mocap only at ``bandwidth_rad_s`` (w): a 0.2 m/s drift shows as
an innovation of about ``0.2 t exp(-w t)`` m, 2 cm after 0.2 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2, FloatArray, quat_to_rotmat

_G_NED_M_S2 = np.array([0.0, 0.0, GRAVITY_M_S2])


@dataclass(frozen=True)
class InertialLimits:
    """How far the mocap may stray from the IMU's prediction."""

    gate_m: float = 0.02
    """The innovation allowed right after an accepted pose, m (0: no inertial gate)."""
    walk_m_s1_5: float = 0.06
    """How fast the prediction's error grows while no pose is accepted, m/s^1.5: the
    gate widens by ``walk_m_s1_5 t^1.5`` after t s. The accelerometer's white noise
    integrated twice walks as ``sigma_a sqrt(dt / 3) t^1.5``; 0.06 is 3 sigma of
    0.35 m/s^2 sampled at 100 Hz."""
    bandwidth_rad_s: float = 3.0
    """How fast the prediction follows the mocap, rad/s (slower catches slower drifts,
    but needs a better accelerometer)."""
    bias_bandwidth_rad_s: float = 0.5
    """How fast the accelerometer bias estimate follows, rad/s."""
    imu_stale_s: float = 0.1
    """An IMU sample or attitude older than this is not used: the gate falls back to
    the jump check alone and the prediction starts afresh at the next pose, s."""
    max_step_s: float = 0.05
    """Longer steps between samples are integrated with the acceleration held for at
    most this long, s (a late IMU sample is not extrapolated)."""


def accel_ned_m_s2(a_frd_m_s2: FloatArray, q_ned_frd: FloatArray) -> FloatArray:
    """The acceleration in NED (3,) m/s^2 from the accelerometer's specific force
    a_frd_m_s2 (3,) m/s^2 body FRD and the attitude q_ned_frd (4,) w first."""
    a: FloatArray = quat_to_rotmat(q_ned_frd) @ np.asarray(a_frd_m_s2, float) + _G_NED_M_S2
    return a


class InertialPrediction:
    """The IMU-driven prediction of the vehicle's position, NED, m (see the module)."""

    def __init__(self, limits: InertialLimits) -> None:
        self.limits = limits
        w, wb = limits.bandwidth_rad_s, limits.bias_bandwidth_rad_s
        # (s + w)^2 (s + wb) = s^3 + k_p s^2 + k_v s + k_b: the error's dynamics
        self._k_p, self._k_v, self._k_b = 2 * w + wb, w * w + 2 * w * wb, w * w * wb
        self.p_ned_m = np.zeros(3)
        self.v_ned_m_s = np.zeros(3)
        self.b_ned_m_s2 = np.zeros(3)
        self.ready = False
        """Started at an accepted pose with the IMU fresh since."""
        self._t_s = 0.0
        self._t_fused_s = 0.0
        self.max_innovation_m = 0.0
        """The largest innovation of an accepted pose since the start, m (kept by the
        gate)."""

    def stop(self) -> None:
        """The IMU went stale: the prediction starts afresh at the next pose."""
        self.ready = False

    def start(self, p_ned_m: FloatArray, t_s: float, v_ned_m_s: FloatArray | None = None
              ) -> None:  # fmt: skip
        """Start at a pose p_ned_m (3,) m NED at t_s (s), with the velocity v_ned_m_s (3,)
        m/s if known (else the last estimate, zero at first)."""
        self.p_ned_m = np.array(p_ned_m, dtype=float)
        if v_ned_m_s is not None:
            self.v_ned_m_s = np.array(v_ned_m_s, dtype=float)
        self._t_s = self._t_fused_s = t_s
        self.ready = True

    def propagate(self, t_s: float, a_ned_m_s2: FloatArray) -> None:
        """Advance to t_s (s) with the acceleration a_ned_m_s2 (3,) m/s^2 NED held."""
        dt_s = t_s - self._t_s
        if not self.ready or dt_s <= 0.0:
            return
        a = np.asarray(a_ned_m_s2) - self.b_ned_m_s2
        held_s = min(dt_s, self.limits.max_step_s)
        self.p_ned_m = self.p_ned_m + self.v_ned_m_s * dt_s + 0.5 * a * held_s * held_s \
            + a * held_s * (dt_s - held_s)
        self.v_ned_m_s = self.v_ned_m_s + a * held_s
        self._t_s = t_s

    def innovation_m(self, p_ned_m: FloatArray) -> float:
        """The horizontal distance of a pose p_ned_m (3,) m NED from the prediction, m.
        Not the height: a touchdown's impact, which a sampled accelerometer misses,
        would throw the vertical prediction off just when the mocap is needed most (the
        height is the frozen check's and the speed limit's)."""
        e = np.asarray(p_ned_m) - self.p_ned_m
        return math.hypot(float(e[0]), float(e[1]))

    def allowed_m(self, t_s: float) -> float:
        """The innovation allowed at t_s (s): the gate widened by the time since the
        last accepted pose, m."""
        lim = self.limits
        t = max(t_s - self._t_fused_s, 0.0)
        return lim.gate_m + lim.walk_m_s1_5 * t * math.sqrt(t)

    def fuse(self, p_ned_m: FloatArray, t_s: float) -> None:
        """Correct the prediction by an accepted pose p_ned_m (3,) m NED at t_s (s)."""
        e = np.asarray(p_ned_m) - self.p_ned_m
        dt_s = min(max(t_s - self._t_fused_s, 0.0), self.limits.max_step_s)
        self.p_ned_m = self.p_ned_m + self._k_p * dt_s * e
        self.v_ned_m_s = self.v_ned_m_s + self._k_v * dt_s * e
        self.b_ned_m_s2 = self.b_ned_m_s2 - self._k_b * dt_s * e
        self._t_fused_s = t_s
