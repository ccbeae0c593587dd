"""PX4's EKF2 parameters applied to the shared estimate model (``sitl.common.estimator``)."""

from __future__ import annotations

import math
from dataclasses import replace

from sitl.common.estimator import Estimator, EstimatorConfig
from sitl.px4.params import ParamTable


def px4_estimator_config(base: EstimatorConfig | None = None) -> EstimatorConfig:
    """The shared estimate model with the errors a real EKF2 showed on PX4's SIH
    quadrotor with external vision fused and GPS off (PX4 main, December 2026; measured
    against SIH's truth, HIL_STATE_QUATERNION):

    - attitude: the roll estimate off by -1.65 to -2.06 degrees on average over a hover
      (pitch under 0.4): a tilt offset of 1 to 2 degrees, in a seeded direction, under
      the model's slow wander;
    - velocity on the ground (LOCAL_POSITION_NED, ODOMETRY): 3-D speed p50 0.10-0.12 m/s,
      p90 0.16-0.27 m/s while the vehicle stood still. Gauss-Markov noise of 0.07 m/s
      per axis gives p50 0.11 and p90 0.18 m/s (a Maxwell distribution: 1.54 and 2.50
      sigma); its time constant, 0.2 s, was not measured (a guess at the contact's).
    """
    return replace(
        base or EstimatorConfig(),
        tilt_offset_min_rad=math.radians(1.0),
        tilt_offset_max_rad=math.radians(2.0),
        ground_v_sigma_m_s=0.07,
        ground_v_tau_s=0.2,
    )


def configure_ekf2(estimator: Estimator, params: ParamTable) -> None:
    """Set the estimate's aiding from EKF2_EV_CTRL, EKF2_HGT_REF, the EKF2_EV?_NOISE
    noises, EKF2_GPS_CTRL with SYS_HAS_GPS and EKF2_BARO_CTRL with SYS_HAS_BARO."""
    estimator.configure_fusion(
        ev_ctrl=params.get_int("EKF2_EV_CTRL"),
        hgt_ref=params.get_int("EKF2_HGT_REF"),
        evp_noise_m=params.get("EKF2_EVP_NOISE"),
        evv_noise_m_s=params.get("EKF2_EVV_NOISE"),
        eva_noise_rad=params.get("EKF2_EVA_NOISE"),
        gps=bool(params.get_int("EKF2_GPS_CTRL") & 1) and params.get_int("SYS_HAS_GPS") > 0,
        baro=params.get_int("EKF2_BARO_CTRL") > 0 and params.get_int("SYS_HAS_BARO") > 0,
    )
