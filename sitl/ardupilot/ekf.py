"""EKF3 as ArduCopter runs it indoors: the shared estimate model with EK3's sources.

The estimate itself is ``sitl.common.estimator.Estimator`` (truth plus seeded error
processes; the local frame becomes the vision frame when position fusion starts). What
is ArduPilot's here:

- sources from EK3_SRC1_*: POSXY 6 fuses external navigation horizontally, POSZ 6 takes
  the height from it (else the barometer, which is also the fallback), VELXY/VELZ 6 its
  velocity, YAW 6 its heading; GPS (3) is never available (no receiver indoors);
- external navigation reaches EKF3 only with VISO_TYPE != 0 at boot (ArduPilot creates
  the visual-odometry backend at start-up) and only once the EKF origin is set
  (SET_GPS_GLOBAL_ORIGIN or MAV_CMD_DO_SET_GLOBAL_ORIGIN): before that samples are
  counted and dropped, and there is no local position (LOCAL_POSITION_NED is not sent);
- ODOMETRY is taken only in frame LOCAL_FRD (20) with child BODY_FRD (12); quality -1
  (or below VISO_QUAL_MIN) drops a sample.

Times: attitude after tilt alignment, height after the EKF has run a second more.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sitl.ardupilot.params import ApParamTable
from sitl.common.estimator import Estimator, EstimatorConfig, VisionSample
from sitl.common.fmath import Vec3
from sitl.common.sensors import ImuSample

EXTNAV = 6


@dataclass(frozen=True)
class GlobalOrigin:
    """The EKF origin: latitude, longitude (deg) and altitude (m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


class ApEkf:
    """EKF3's outputs: ``p_ned``, ``v_ned``, ``q_ned_frd``, ``w_frd`` and their validity."""

    def __init__(self, rng: np.random.Generator, config: EstimatorConfig,
                 start_p_ned: Vec3) -> None:
        self.est = Estimator(rng, config, origin_ned=start_p_ned)
        self.origin: GlobalOrigin | None = None
        self.viso_enabled = False
        self.qual_min = 0
        self.samples_dropped = 0
        self.samples_fused = 0
        self.using_extnav = False

    def configure(self, p: ApParamTable) -> None:
        """Read EK3_SRC1_*, VISO_* (VISO_TYPE as it was at boot) and noises."""
        posxy = p.get_int("EK3_SRC1_POSXY") == EXTNAV
        posz = p.get_int("EK3_SRC1_POSZ") == EXTNAV
        vel = EXTNAV in (p.get_int("EK3_SRC1_VELXY"), p.get_int("EK3_SRC1_VELZ"))
        yaw = p.get_int("EK3_SRC1_YAW") == EXTNAV
        self.viso_enabled = p.effective("VISO_TYPE") != 0
        self.qual_min = p.get_int("VISO_QUAL_MIN")
        self.est.configure_fusion(
            ev_ctrl=int(posxy) | int(posz) << 1 | int(vel) << 2 | int(yaw) << 3,
            hgt_ref=3 if posz else 1,
            evp_noise_m=max(p.get("VISO_POS_M_NSE"), 0.01),
            evv_noise_m_s=max(p.get("VISO_VEL_M_NSE"), 0.01),
            eva_noise_rad=max(p.get("VISO_YAW_M_NSE"), 0.05),
            gps=False,
            baro=True,
        )

    def on_vision(self, sample: VisionSample, quality: int = 0) -> bool:
        """Offer an external-navigation sample; True if it goes to the EKF."""
        if not self.viso_enabled or self.origin is None or quality < max(self.qual_min, 0):
            self.samples_dropped += 1
            return False
        self.samples_fused += 1
        self.est.on_vision(sample)
        return True

    def update(self, t_s: float, dt_s: float, p: Vec3, v: Vec3, q: tuple[float, ...],
               imu: ImuSample, gyro_bias_frd: Vec3, on_ground: bool = False) -> None:
        """Advance to ``t_s`` (s since boot) with the truth and the raw IMU sample
        (``on_ground``: the vehicle rests on the floor or a surface)."""
        self.est.update(t_s, dt_s, p, v, q, imu, gyro_bias_frd,  # type: ignore[arg-type]
                        on_ground)
        self.using_extnav = any(self.est.ev_fusing)

    @property
    def attitude_ok(self) -> bool:
        """Attitude valid (tilt alignment done)."""
        return self.est.attitude_valid

    @property
    def position_ok(self) -> bool:
        """A horizontal position (relative or absolute): ArduCopter's position_ok()."""
        return self.est.xy_valid and self.origin is not None

    @property
    def altitude_ok(self) -> bool:
        """A height estimate: ekf_alt_ok()."""
        return self.est.z_valid


def ardupilot_estimator_config(base: EstimatorConfig | None = None) -> EstimatorConfig:
    """EKF3's start-up times over the shared model's error sizes: attitude at tilt
    alignment (2.6 s), height a second later."""
    return replace(base or EstimatorConfig(), attitude_ready_s=2.6, position_ready_s=3.6)
