"""The ArduCopter personality put together for a scenario: parameters, FCU, face.

Parameter layers, later ones winning: ArduCopter's defaults, this simulator's vehicle
(``SITL_VEHICLE_DEFAULTS``, like ArduPilot SITL's ``copter.parm``), each ``--defaults``
file in order (ArduPilot SITL's ``--defaults``), then the scenario's ``fcu`` section
(PX4 names; ArduCopter names are taken as they are, MPC_THR_HOVER becomes
MOT_THST_HOVER, other PX4 parameters do not apply). The scenario comes last because it
describes the simulated airframe: a parameter file written for the real vehicle (the
SAV's hovers at 0.31) does not change where this one hovers, nor what an ArduCopter on
it would have learnt (MOT_HOVER_LEARN). A name that neither autopilot knows is an error;
an unknown name in a defaults file is skipped, as ArduPilot skips it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from sitl.ardupilot.face import ApFaceConfig, ArduPilotFace
from sitl.ardupilot.fcu import ApFcuConfig, ArduCopterFcu
from sitl.ardupilot.params import (
    PX4_EQUIVALENTS,
    SITL_VEHICLE_DEFAULTS,
    ApParamError,
    ApParamTable,
)
from sitl.ardupilot.parm import read_parm
from sitl.px4.fmath import Vec3
from sitl.px4.params import PX4_PARAMS
from sitl.px4.sensors import SensorNoise

log = logging.getLogger("sitl.ardupilot")

_PX4_NAMES = frozenset(d.name for d in PX4_PARAMS)


def scenario_overrides(fcu: Mapping[str, float], known: ApParamTable) -> dict[str, float]:
    """The ArduCopter values a scenario's ``fcu`` section stands for; ApParamError for a
    name neither ArduCopter nor PX4 has."""
    out: dict[str, float] = {}
    for name, value in fcu.items():
        if name in known:
            out[name] = value
        elif name in PX4_EQUIVALENTS:
            out[PX4_EQUIVALENTS[name]] = value
        elif name in _PX4_NAMES:
            log.debug("scenario fcu.%s: a PX4 parameter, not used by ArduCopter", name)
        else:
            raise ApParamError(f"scenario fcu.{name}: not a parameter of ArduCopter or PX4")
    return out


def defaults_overrides(paths: Sequence[str | Path], known: ApParamTable) -> dict[str, float]:
    """Values of the .parm files in order; unknown names are logged and skipped."""
    out: dict[str, float] = {}
    for path in paths:
        for name, value in read_parm(path).items():
            if name in known:
                out[name] = value
            else:
                log.warning("%s: %s is not a parameter here, ignored", path, name)
    return out


def ardupilot_params(fcu: Mapping[str, float], defaults: Sequence[str | Path] = ()
                     ) -> ApParamTable:
    """The parameter table of a freshly built vehicle (see the module docstring)."""
    base = ApParamTable()
    return ApParamTable(overrides=[SITL_VEHICLE_DEFAULTS, defaults_overrides(defaults, base),
                                   scenario_overrides(fcu, base)])


def build_ardupilot(
    fcu_section: Mapping[str, float],
    rng: np.random.Generator,
    sensor_noise: SensorNoise,
    start_p_ned: Vec3,
    start_yaw_rad: float,
    serials: Sequence[int],
    defaults: Sequence[str | Path] = (),
) -> tuple[ApParamTable, ArduCopterFcu, ArduPilotFace]:
    """Parameters, FCU and MAVLink face of one ArduCopter; ``serials`` gives each link's
    SERIALn number."""
    params = ardupilot_params(fcu_section, defaults)
    fcu = ArduCopterFcu(params, rng, ApFcuConfig(sensor_noise=sensor_noise),
                        start_p_ned=start_p_ned, start_yaw_rad=start_yaw_rad)
    face = ArduPilotFace(fcu, ApFaceConfig(serials=tuple(serials),
                                           system_id=params.get_int("MAV_SYSID")))
    return params, fcu, face
