"""A PX4-like multicopter land detector.

Three stages, each confirmed for LNDMC_TRIG_TIME before the next can start (so about
3 s from touch-down to "landed" at the default 1 s): ground contact (low thrust, no
vertical or horizontal motion), maybe landed (minimal thrust and low rotation), landed.
Leaving any stage is immediate, which is how PX4 detects a take-off at once.

The thrust thresholds follow PX4: ground contact needs thrust below
MPC_THR_MIN + 0.3 (MPC_THR_HOVER - MPC_THR_MIN); "minimal" thrust is
MPC_MANTHR_MIN + 0.01 when the vertical speed is not controlled (offboard attitude,
stabilized) and MPC_THR_MIN + 0.1 (MPC_THR_HOVER - MPC_THR_MIN) when it is. So an
offboard thrust of 0.05 on the ground lands, 0.1 does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.px4.fmath import Vec3
from sitl.px4.params import ParamTable


@dataclass(frozen=True)
class LandDetectorParams:
    """Thresholds: thrust normalised, speeds m/s, rotation rad/s, trigger time s."""

    thr_min: float = 0.12
    thr_hover: float = 0.5
    man_thr_min: float = 0.08
    land_speed: float = 0.7
    z_vel_max: float = 0.5
    xy_vel_max: float = 1.5
    rot_max_rad_s: float = math.radians(20.0)
    trig_time_s: float = 1.0

    @classmethod
    def from_params(cls, p: ParamTable) -> LandDetectorParams:
        """From MPC_THR_MIN, MPC_THR_HOVER, MPC_MANTHR_MIN, MPC_LAND_SPEED, LNDMC_TRIG_TIME."""
        return cls(
            thr_min=p.get("MPC_THR_MIN"),
            thr_hover=p.get("MPC_THR_HOVER"),
            man_thr_min=p.get("MPC_MANTHR_MIN"),
            land_speed=p.get("MPC_LAND_SPEED"),
            trig_time_s=p.get("LNDMC_TRIG_TIME"),
        )


@dataclass(frozen=True)
class LandState:
    """The detector's output: landed implies maybe_landed implies ground_contact."""

    landed: bool
    maybe_landed: bool
    ground_contact: bool


class LandDetector:
    """``update(t_s, armed, thrust, v_ned, w_frd, climb_rate_controlled) -> LandState``."""

    def __init__(self, params: LandDetectorParams | None = None) -> None:
        self.params = params or LandDetectorParams()
        self._since: list[float | None] = [None, None, None]
        self._state = LandState(True, True, True)

    @property
    def state(self) -> LandState:
        """The last output."""
        return self._state

    def reset_landed(self, t_s: float) -> None:
        """Start in the landed state (on arming, like PX4's detector after disarmed)."""
        self._since = [-math.inf, -math.inf, -math.inf]
        self._state = LandState(True, True, True)

    def update(
        self,
        t_s: float,
        armed: bool,
        thrust_norm: float,
        v_ned: Vec3,
        w_frd: Vec3,
        climb_rate_controlled: bool,
    ) -> LandState:
        """Advance to ``t_s``. Disarmed is always landed."""
        p = self.params
        if not armed:
            self.reset_landed(t_s)
            return self._state
        max_climb = min(0.9 * max(p.land_speed, 0.1) * 0.5, p.z_vel_max)
        vertical = abs(v_ned[2]) > max_climb
        horizontal = math.hypot(v_ned[0], v_ned[1]) > p.xy_vel_max
        low_thr = thrust_norm <= p.thr_min + (p.thr_hover - p.thr_min) * 0.3
        contact = low_thr and not vertical and not horizontal
        if climb_rate_controlled:
            minimal = thrust_norm <= p.thr_min + (p.thr_hover - p.thr_min) * 0.1
        else:
            minimal = thrust_norm <= p.man_thr_min + 0.01
        rot = math.sqrt(w_frd[0] ** 2 + w_frd[1] ** 2 + w_frd[2] ** 2)
        maybe = minimal and rot < p.rot_max_rad_s

        raw = (contact, maybe, True)
        confirmed = [False, False, False]
        for i in range(3):
            if not raw[i] or (i > 0 and not confirmed[i - 1]):
                self._since[i] = None
                continue
            since = self._since[i]
            if since is None:
                since = t_s
                self._since[i] = since
            confirmed[i] = t_s - since >= p.trig_time_s - 1e-9
        self._state = LandState(confirmed[2], confirmed[1], confirmed[0])
        return self._state
