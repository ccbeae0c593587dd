"""All the fits on one or more flights: ``identify(series) -> Identification``.

Several flights are fitted as one: their series are joined end to end with a gap of
rows the fits may not use, wide enough that no smoothing or difference reaches across.
Order of the fits: the vertical balance first (its thrust gain k is the horizontal
fits' input), then drag, the latency of the position and the attitude lags.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2
from sav_offboard.sysid.fits import (
    AttitudeLag,
    Horizontal,
    Latency,
    Vertical,
    delayed,
    fit_attitude_lag,
    fit_horizontal,
    fit_latency,
    fit_vertical,
    thrust_acc_ned,
)
from sav_offboard.sysid.series import DT_S, FlightSeries

_GAP_ROWS = 50
"""Rows of nothing between two joined flights (0.5 s: wider than any window)."""


@dataclass(frozen=True)
class Identification:
    """What the flights say about the vehicle (see each fit's docstring for units)."""

    flights: tuple[str, ...]
    rows_in_air: int
    vertical: Vertical
    horizontal: Horizontal
    latency: Latency | None
    """None when the position is the autopilot's own estimate (no delay to find)."""
    roll: AttitudeLag
    """The roll's lag as the NMPC models it (no dead time)."""
    pitch: AttitudeLag
    roll_with_dead_time: AttitudeLag
    """The roll's lag with the dead time that fits best beside it."""
    pitch_with_dead_time: AttitudeLag
    position_source: str

    def drag_n_s_m(self, mass_kg: float) -> tuple[float, float, float]:
        """Linear drag forward, right and down, N per m/s, for a vehicle of mass_kg."""
        fwd, right = self.horizontal.drag_per_s
        return (fwd.value * mass_kg, right.value * mass_kg,
                self.vertical.drag_d_per_s.value * mass_kg)

    def as_dict(self) -> dict[str, Any]:
        """The estimates as plain data: value, 95 % interval, unit; fits' R^2."""
        def est(e: Any, unit: str) -> dict[str, Any]:
            return {"value": e.value, "ci95": [e.low, e.high], "unit": unit}

        v, h = self.vertical, self.horizontal
        out: dict[str, Any] = {
            "flights": list(self.flights),
            "rows_in_air": self.rows_in_air,
            "hover_thrust_norm": est(v.hover_thrust_norm, "normalised"),
            "tau_roll_s": est(self.roll.tau_s, "s"),
            "tau_pitch_s": est(self.pitch.tau_s, "s"),
            "with_dead_time": {
                "roll": {"tau_s": self.roll_with_dead_time.tau_s.value,
                         "dead_time_s": self.roll_with_dead_time.dead_time_s},
                "pitch": {"tau_s": self.pitch_with_dead_time.tau_s.value,
                          "dead_time_s": self.pitch_with_dead_time.dead_time_s}},
            "thrust_delay_s": v.thrust_delay_s,
            "drag_forward_per_s": est(h.drag_per_s[0], "1/s"),
            "drag_right_per_s": est(h.drag_per_s[1], "1/s"),
            "drag_down_per_s": est(v.drag_d_per_s, "1/s"),
            "position_source": self.position_source,
            "r2": {"vertical": v.fit.r2, "forward": h.fits[0].r2, "right": h.fits[1].r2,
                   "roll": self.roll.fit.r2, "pitch": self.pitch.fit.r2,
                   "latency": self.latency.r2 if self.latency else None},
        }
        if self.latency is not None:
            out["position_latency_s"] = est(self.latency.latency_s, "s")
        if v.hover_per_volt is not None:
            out["hover_thrust_per_volt"] = est(v.hover_per_volt, "1/V")
            out["voltage_ref_v"] = v.voltage_ref_v
        return out


def _join(series: Sequence[FlightSeries]) -> dict[str, Any]:
    """The flights' arrays end to end, a gap of unusable rows between them."""
    names = ("p_ned_m", "v_ned_m_s", "roll_rad", "pitch_rad", "yaw_rad", "z_body_ned",
             "cmd_roll_rad", "cmd_pitch_rad", "thrust_norm", "air")
    out: dict[str, list[Any]] = {n: [] for n in names}
    out["voltage_v"] = []
    with_volts = all(s.voltage_v is not None for s in series)
    for i, s in enumerate(series):
        for n in names:
            x = getattr(s, n)
            out[n].append(x)
            if i < len(series) - 1:
                gap = np.zeros((_GAP_ROWS, *x.shape[1:]), dtype=x.dtype)
                if n != "air":  # hold the last value: no step for a filter to ring on
                    gap[:] = x[-1]
                out[n].append(gap)
        if with_volts:
            assert s.voltage_v is not None
            out["voltage_v"].append(s.voltage_v)
            if i < len(series) - 1:
                out["voltage_v"].append(np.full(_GAP_ROWS, s.voltage_v[-1]))
    joined: dict[str, Any] = {n: np.concatenate(v) for n, v in out.items() if v}
    joined.setdefault("voltage_v", None)
    return joined


def identify(series: Sequence[FlightSeries]) -> Identification:
    """Every fit on the flights ``series`` together. Raises FitError when they hold too
    little flight for a fit (fewer rows in the air than it needs)."""
    j = _join(series)
    air = j["air"]
    tilt_cos = np.cos(j["roll_rad"]) * np.cos(j["pitch_rad"])
    vertical = fit_vertical(j["v_ned_m_s"][:, 2], j["thrust_norm"], tilt_cos, air, DT_S,
                            j["voltage_v"])
    k = GRAVITY_M_S2 / vertical.hover_thrust_norm.value
    thrust = delayed(j["thrust_norm"], round(vertical.thrust_delay_s / DT_S))
    thrust_acc = thrust_acc_ned(k, thrust, j["z_body_ned"])
    horizontal = fit_horizontal(j["v_ned_m_s"], thrust_acc, j["yaw_rad"], air, DT_S)
    latency = None
    if all(s.position_is_mocap for s in series):
        latency = fit_latency(j["p_ned_m"], j["v_ned_m_s"], air, DT_S)
    # The NMPC's model is a lag with no dead time: its tau is fitted so; the pair with a
    # dead time is what the loop looks like at higher frequencies (reported beside).
    roll = fit_attitude_lag(j["roll_rad"], j["cmd_roll_rad"], air, DT_S, 0.0)
    pitch = fit_attitude_lag(j["pitch_rad"], j["cmd_pitch_rad"], air, DT_S, 0.0)
    roll_d = fit_attitude_lag(j["roll_rad"], j["cmd_roll_rad"], air, DT_S)
    pitch_d = fit_attitude_lag(j["pitch_rad"], j["cmd_pitch_rad"], air, DT_S)
    return Identification(
        flights=tuple(str(s.path) for s in series), rows_in_air=int(air.sum()),
        vertical=vertical, horizontal=horizontal, latency=latency, roll=roll, pitch=pitch,
        roll_with_dead_time=roll_d, pitch_with_dead_time=pitch_d,
        position_source=series[0].position_source,
    )
