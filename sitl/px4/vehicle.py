"""The PX4 personality put together for a scenario: parameters, FCU, face.

Parameters: PX4's defaults, the SIH quadrotor airframe over them, then the scenario's
``fcu`` section (PX4 names). Each link is a PX4 MAVLink instance in its own mode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sitl.common.estimator import EstimatorConfig
from sitl.common.fmath import Vec3
from sitl.common.sensors import SensorNoise
from sitl.px4.ekf2 import px4_estimator_config
from sitl.px4.face import FaceConfig, Px4Face
from sitl.px4.fcu import FcuConfig, Px4Fcu
from sitl.px4.params import SIH_QUADX_AIRFRAME, ParamTable
from sitl.px4.streams import LinkMode


@dataclass(frozen=True)
class Px4Personality:
    """One simulated PX4 (a ``sitl.common.personality.Personality``)."""

    params: ParamTable
    fcu: Px4Fcu
    face: Px4Face
    boots_on_first_client: bool = False


def build_px4(
    fcu_section: Mapping[str, float],
    rng: np.random.Generator,
    sensor_noise: SensorNoise,
    start_p_ned: Vec3,
    start_yaw_rad: float,
    links: Sequence[LinkMode],
    first_heartbeat_s: float = 0.0,
    estimate_errors: bool = True,
) -> Px4Personality:
    """Parameters, FCU and MAVLink face of one PX4; ``links`` gives each link's mode,
    ``first_heartbeat_s`` the sim time its streams start (s); ``estimate_errors``: EKF2's
    estimate with the errors a real one showed (``sitl.px4.ekf2.px4_estimator_config``)."""
    params = ParamTable(overrides={**SIH_QUADX_AIRFRAME, **dict(fcu_section)})
    estimator = px4_estimator_config() if estimate_errors else EstimatorConfig()
    fcu = Px4Fcu(params, rng, FcuConfig(estimator=estimator, sensor_noise=sensor_noise),
                 start_p_ned=start_p_ned, start_yaw_rad=start_yaw_rad)
    face = Px4Face(fcu, FaceConfig(links=tuple(links), first_heartbeat_s=first_heartbeat_s))
    return Px4Personality(params, fcu, face)
