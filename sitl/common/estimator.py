"""The flight controllers' state estimate: the truth plus seeded, slowly wandering errors.

Not a filter: the estimate is the true state plus error processes shaped like EKF2's
behaviour, which is what a flight controller's client sees. Both autopilots run it; its
aiding is set in EKF2's terms (``configure_fusion``), from PX4's EKF2_* parameters
(``sitl.px4.ekf2``) or ArduPilot's EK3_* and VISO_* ones (``sitl.ardupilot.ekf``).

- Attitude is valid after ``attitude_ready_s``, the local position after
  ``position_ready_s`` (about 3 s, as a real PX4 SITL), and only while an aiding source
  is there: GPS (EKF2_GPS_CTRL bit 0 and SYS_HAS_GPS) or fused external vision for the
  horizontal position; baro, GPS or vision for height.
- Without vision the local frame's origin is where the vehicle booted and the error
  wanders (Gauss-Markov); the height starts with a boot transient of a few decimetres.
- External vision (VISION_POSITION_ESTIMATE, ODOMETRY with estimator type VISION, VIO,
  NAIVE or UNKNOWN) is fused per EKF2_EV_CTRL: bit 0 horizontal position, bit 1 vertical
  position, bit 2 velocity, bit 3 yaw. When fusion of a quantity starts the estimate is
  reset onto the vision value; then it follows vision with a time constant of
  EKF2_EVP_NOISE (or EVV/EVA) seconds per unit of noise. So with vision fused the local
  position is the vision frame. Height follows vision fully when EKF2_HGT_REF is 3
  (vision); otherwise vision only pulls it slowly (EKF2's height bias estimate).
  Fusion stops ``ev_timeout_s`` after the last sample. EKF2_EV_DELAY is stored but not
  modelled (samples are fused on arrival).
- Two errors a real EKF2 showed, each zero unless the config sets it (the PX4
  personality does: ``sitl.px4.ekf2.px4_estimator_config``), drawn from their own
  generator so that the other errors' streams stay as they were: a tilt offset of a
  seeded size and direction (under the slow Gauss-Markov tilt wander), and a velocity
  noise while the vehicle rests on the ground (Gauss-Markov, short time constant),
  which dies away with that time constant once it is off the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.common.fmath import Quat, Vec3, q_mul, q_normalize, q_yaw
from sitl.common.sensors import ImuSample


@dataclass(frozen=True)
class EstimatorConfig:
    """Timing (s) and error sizes (1-sigma: m, m/s, rad) of the estimate."""

    attitude_ready_s: float = 1.0
    position_ready_s: float = 3.0
    xy_sigma_m: float = 0.05
    xy_tau_s: float = 30.0
    xy_walk_unaided_m_sqrt_s: float = 0.1
    z_sigma_m: float = 0.05
    z_tau_s: float = 20.0
    z_boot_sigma_m: float = 0.4
    z_boot_tau_s: float = 1.2
    v_noise_m_s: float = 0.01
    tilt_sigma_rad: float = 0.003
    yaw_sigma_rad: float = 0.01
    att_tau_s: float = 60.0
    gyro_bias_tau_s: float = 10.0
    ev_timeout_s: float = 1.0
    ev_height_bias_tau_s: float = 5.0
    tilt_offset_min_rad: float = 0.0
    tilt_offset_max_rad: float = 0.0
    ground_v_sigma_m_s: float = 0.0
    ground_v_tau_s: float = 0.2

    @property
    def has_seen_errors(self) -> bool:
        """Whether the tilt offset or the ground velocity noise is on (they need the
        estimator's error generator)."""
        return self.tilt_offset_max_rad > 0.0 or self.ground_v_sigma_m_s > 0.0


@dataclass(frozen=True)
class VisionSample:
    """External vision as received. Any part may be None (not given or not finite)."""

    t_s: float
    p_ned: Vec3 | None
    q_ned_frd: Quat | None
    v_ned: Vec3 | None


def _gm_gain(a: float, sigma: float) -> float:
    """Gain of the driving noise of a first-order Gauss-Markov step with decay ``a`` and
    stationary standard deviation ``sigma``: x <- a x + gain n, n ~ N(0, 1)."""
    return sigma * math.sqrt(max(0.0, 1.0 - a * a))


class Estimator:
    """``update(t, dt, truth..., imu)`` then read ``p_ned``, ``v_ned``, ``q_ned_frd``, ``w_frd``."""

    def __init__(
        self,
        rng: np.random.Generator,
        config: EstimatorConfig | None = None,
        origin_ned: Vec3 = (0.0, 0.0, 0.0),
        error_rng: np.random.Generator | None = None,
    ) -> None:
        """rng: the generator of the error processes; error_rng: that of the tilt offset
        and the ground velocity noise (needed when the config sets them)."""
        self.config = c = config or EstimatorConfig()
        self._rng = rng
        if c.has_seen_errors and error_rng is None:
            raise ValueError("a tilt offset or ground velocity noise needs error_rng")
        self._error_rng = error_rng
        self._tilt_offset = (0.0, 0.0)
        if error_rng is not None and c.tilt_offset_max_rad > 0.0:
            size = float(error_rng.uniform(c.tilt_offset_min_rad, c.tilt_offset_max_rad))
            heading = float(error_rng.uniform(0.0, 2.0 * math.pi))
            self._tilt_offset = (size * math.cos(heading), size * math.sin(heading))
        self._e_vg = [0.0, 0.0, 0.0]
        self._vg_normals: list[float] = []
        self._i_vg = 0
        e = rng.standard_normal(8)
        # Local frame origin at the boot position: the error starts at -origin.
        self._origin = [-origin_ned[0], -origin_ned[1], -origin_ned[2]]
        self._e_p = [c.xy_sigma_m * float(e[0]), c.xy_sigma_m * float(e[1]), 0.0]
        self._e_z_boot = c.z_boot_sigma_m * float(e[2])
        self._e_v = [0.0, 0.0, 0.0]
        self._e_att = [c.tilt_sigma_rad * float(e[3]), c.tilt_sigma_rad * float(e[4]),
                       c.yaw_sigma_rad * float(e[5])]
        self._gyro_bias_est: Vec3 = (0.0, 0.0, 0.0)
        self._t = 0.0
        self._ev_ctrl = 0
        self._hgt_ref = 1
        self._evp_noise = 0.1
        self._evv_noise = 0.1
        self._eva_noise = 0.1
        self._gps = True
        self._baro = True
        self._pending: VisionSample | None = None
        self._ev_last: list[float | None] = [None, None, None, None]  # xy, z, vel, yaw
        self.reset_counter = 0
        self.ev_samples = 0
        self._dt_cached = -1.0
        self._a = (1.0, 1.0, 1.0, 1.0)
        self._gm_noise = (0.0, 0.0, 0.0, 0.0)
        self._normals: list[float] = []
        self._i_normal = 0
        self._ev_touched = False
        self.p_ned: Vec3 = (0.0, 0.0, 0.0)
        self.v_ned: Vec3 = (0.0, 0.0, 0.0)
        self.q_ned_frd: Quat = (1.0, 0.0, 0.0, 0.0)
        self.w_frd: Vec3 = (0.0, 0.0, 0.0)
        self.attitude_valid = False
        self.xy_valid = False
        self.z_valid = False

    def configure_fusion(
        self,
        *,
        ev_ctrl: int,
        hgt_ref: int,
        evp_noise_m: float,
        evv_noise_m_s: float,
        eva_noise_rad: float,
        gps: bool,
        baro: bool,
    ) -> None:
        """Set the aiding sources directly (any autopilot's parameters mapped to EKF2's
        terms): ev_ctrl as EKF2_EV_CTRL (bit 0 horizontal position, 1 vertical position,
        2 velocity, 3 yaw), hgt_ref as EKF2_HGT_REF (3: vision), vision noises (m, m/s,
        rad; the follow time constants, s), and whether GPS and the barometer aid."""
        self._ev_ctrl = int(ev_ctrl)
        self._hgt_ref = int(hgt_ref)
        self._evp_noise = float(evp_noise_m)
        self._evv_noise = float(evv_noise_m_s)
        self._eva_noise = float(eva_noise_rad)
        self._gps = bool(gps)
        self._baro = bool(baro)

    def on_vision(self, sample: VisionSample) -> None:
        """Queue an external-vision sample for fusion at the next update."""
        self._pending = sample
        self.ev_samples += 1

    @property
    def ev_fusing(self) -> tuple[bool, bool, bool, bool]:
        """Whether vision is being fused for (horizontal pos, vertical pos, velocity, yaw)."""
        t = self._t
        to = self.config.ev_timeout_s
        xy, z, vel, yaw = self._ev_last
        return (xy is not None and t - xy <= to, z is not None and t - z <= to,
                vel is not None and t - vel <= to, yaw is not None and t - yaw <= to)

    def update(
        self,
        t_s: float,
        dt_s: float,
        p_true_ned: Vec3,
        v_true_ned: Vec3,
        q_true_ned_frd: Quat,
        imu: ImuSample,
        gyro_bias_true_frd: Vec3,
        on_ground: bool = False,
    ) -> None:
        """Advance the estimate to ``t_s`` given the truth and the newest IMU sample;
        ``on_ground``: the vehicle rests on the floor or a surface (the truth's contact)."""
        c = self.config
        self._t = t_s
        n = self._next_normals()
        if dt_s != self._dt_cached:
            # Decay factors depend on dt only; the control period rarely changes.
            self._dt_cached = dt_s
            self._a = (math.exp(-dt_s / c.xy_tau_s), math.exp(-dt_s / c.z_tau_s),
                       math.exp(-dt_s / c.att_tau_s), math.exp(-dt_s / c.z_boot_tau_s))
            a_xy, a_z, a_att, _ = self._a
            # Driving-noise gains of the Gauss-Markov steps (see _gm_gain).
            self._gm_noise = (_gm_gain(a_xy, c.xy_sigma_m), _gm_gain(a_z, c.z_sigma_m),
                              _gm_gain(a_att, c.tilt_sigma_rad), _gm_gain(a_att, c.yaw_sigma_rad))
        a_xy, a_z, a_att, a_boot = self._a
        g_xy, g_z, g_tilt, g_yaw = self._gm_noise
        fusing = self.ev_fusing
        e_p = self._e_p
        if not fusing[0]:
            if self._gps:
                e_p[0] = a_xy * e_p[0] + g_xy * n[0]
                e_p[1] = a_xy * e_p[1] + g_xy * n[1]
            else:
                walk = c.xy_walk_unaided_m_sqrt_s * math.sqrt(dt_s)
                e_p[0] += walk * n[0]
                e_p[1] += walk * n[1]
        if not (fusing[1] and self._hgt_ref == 3):
            e_p[2] = a_z * e_p[2] + g_z * n[2]
        self._e_z_boot *= a_boot
        att = self._e_att
        att[0] = a_att * att[0] + g_tilt * n[3]
        att[1] = a_att * att[1] + g_tilt * n[4]
        if not fusing[3]:
            att[2] = a_att * att[2] + g_yaw * n[5]
        if not fusing[2]:
            self._e_v = [0.0, 0.0, 0.0]

        if self._pending is not None:
            self._fuse(self._pending, p_true_ned, v_true_ned, q_true_ned_frd)
            self._pending = None
            self._ev_touched = True

        if c.ground_v_sigma_m_s > 0.0:
            self._ground_velocity_noise(dt_s, on_ground)

        o = self._origin
        self.p_ned = (
            p_true_ned[0] + o[0] + self._e_p[0],
            p_true_ned[1] + o[1] + self._e_p[1],
            p_true_ned[2] + o[2] + self._e_p[2] + self._e_z_boot,
        )
        vn = c.v_noise_m_s
        vg = self._e_vg
        self.v_ned = (
            v_true_ned[0] + self._e_v[0] + vn * n[6] + vg[0],
            v_true_ned[1] + self._e_v[1] + vn * n[7] + vg[1],
            v_true_ned[2] + self._e_v[2] + vn * n[8] + vg[2],
        )
        # Tilt errors are a few degrees at most: a first-order rotation (normalised) is
        # exact to a small fraction of them.
        off = self._tilt_offset
        q_err = (1.0, 0.5 * (att[0] + off[0]), 0.5 * (att[1] + off[1]), 0.0)
        h = 0.5 * att[2]
        q_yaw_err = (math.cos(h), 0.0, 0.0, math.sin(h))
        self.q_ned_frd = q_normalize(q_mul(q_yaw_err, q_mul(q_true_ned_frd, q_err)))
        k = 1.0 - math.exp(-t_s / c.gyro_bias_tau_s)
        gb = gyro_bias_true_frd
        self._gyro_bias_est = (gb[0] * k, gb[1] * k, gb[2] * k)
        g = imu.gyro_frd
        self.w_frd = (g[0] - self._gyro_bias_est[0], g[1] - self._gyro_bias_est[1],
                      g[2] - self._gyro_bias_est[2])

        self.attitude_valid = t_s >= c.attitude_ready_s
        ready = t_s >= c.position_ready_s
        if self._ev_touched:
            fusing = self.ev_fusing
            self._ev_touched = False
        self.xy_valid = ready and (self._gps or fusing[0])
        self.z_valid = ready and (self._baro or self._gps or fusing[1])

    _NORMAL_BLOCK = 9 * 64
    """Normals drawn at once, a whole number of updates' worth (9 each): one draw of
    9 x 64 gives the same numbers in the same order as 64 draws of 9, for a fraction of
    the cost of a Generator call per update."""

    def _next_normals(self) -> list[float]:
        """The next 9 standard normals of this estimator's generator."""
        i = self._i_normal
        if i >= len(self._normals):
            self._normals = self._rng.standard_normal(self._NORMAL_BLOCK).tolist()
            i = 0
        self._i_normal = i + 9
        return self._normals[i:i + 9]

    def _ground_velocity_noise(self, dt_s: float, on_ground: bool) -> None:
        """Step the ground velocity noise (3 Gauss-Markov processes, m/s): driven while
        on the ground, decaying in the air."""
        c = self.config
        a = math.exp(-dt_s / c.ground_v_tau_s)
        e = self._e_vg
        if not on_ground:
            e[0] *= a
            e[1] *= a
            e[2] *= a
            return
        i = self._i_vg
        if i >= len(self._vg_normals):
            assert self._error_rng is not None
            self._vg_normals = self._error_rng.standard_normal(3 * 64).tolist()
            i = 0
        self._i_vg = i + 3
        n = self._vg_normals
        g = _gm_gain(a, c.ground_v_sigma_m_s)
        e[0] = a * e[0] + g * n[i]
        e[1] = a * e[1] + g * n[i + 1]
        e[2] = a * e[2] + g * n[i + 2]

    def _fuse(self, s: VisionSample, p_true: Vec3, v_true: Vec3, q_true: Quat) -> None:
        ctrl = self._ev_ctrl
        t = s.t_s
        was = self.ev_fusing
        if s.p_ned is not None and ctrl & 0b11:
            o = self._origin
            target = [s.p_ned[i] - p_true[i] - o[i] for i in range(3)]
            if ctrl & 0b01:
                if not was[0]:
                    # The local frame becomes the vision frame.
                    self._e_p[0] = target[0] + o[0]
                    self._e_p[1] = target[1] + o[1]
                    o[0] = o[1] = 0.0
                    self.reset_counter += 1
                else:
                    k = self._gain(t, 0, self._evp_noise)
                    self._e_p[0] += k * (target[0] - self._e_p[0])
                    self._e_p[1] += k * (target[1] - self._e_p[1])
                self._ev_last[0] = t
            if ctrl & 0b10:
                ez = self._e_p[2] + self._e_z_boot
                if self._hgt_ref == 3 and not was[1]:
                    self._e_p[2] = target[2] + o[2]
                    o[2] = 0.0
                    self._e_z_boot = 0.0
                    self.reset_counter += 1
                else:
                    tau = (
                        max(self._evp_noise, 0.01)
                        if self._hgt_ref == 3
                        else self.config.ev_height_bias_tau_s
                    )
                    k = self._gain_tau(t, 1, tau)
                    self._e_p[2] += k * (target[2] - ez)
                self._ev_last[1] = t
        if s.v_ned is not None and ctrl & 0b100:
            target_v = [s.v_ned[i] - v_true[i] for i in range(3)]
            k = self._gain(t, 2, self._evv_noise) if was[2] else 1.0
            for i in range(3):
                self._e_v[i] += k * (target_v[i] - self._e_v[i])
            self._ev_last[2] = t
        if s.q_ned_frd is not None and ctrl & 0b1000:
            dyaw = math.remainder(q_yaw(s.q_ned_frd) - q_yaw(q_true), 2 * math.pi)
            if not was[3]:
                self._e_att[2] = dyaw
                self.reset_counter += 1
            else:
                k = self._gain(t, 3, self._eva_noise)
                self._e_att[2] += k * math.remainder(dyaw - self._e_att[2], 2 * math.pi)
            self._ev_last[3] = t

    def _gain(self, t: float, idx: int, noise: float) -> float:
        return self._gain_tau(t, idx, max(noise, 0.01))

    def _gain_tau(self, t: float, idx: int, tau_s: float) -> float:
        last = self._ev_last[idx]
        dt = 0.02 if last is None else max(t - last, 1e-4)
        return 1.0 - math.exp(-dt / tau_s)

