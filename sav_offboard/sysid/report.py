"""What identification found, for people and for the daemon.

``table(ident)`` prints each estimate with its 95 % interval and the fit's R^2, and marks
the ones the flights do not pin down (interval wider than ``MAX_REL_HALF_WIDTH`` of the
value, or a value outside what a multicopter can have); ``overlay(ident, mass_kg)`` is
the config overlay the daemon loads beside its file (``--overlay``), with only the
values that are pinned down; ``figure(ident, series, path)`` the goodness of fit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2
from sav_offboard.sysid.fits import Estimate
from sav_offboard.sysid.identify import Identification
from sav_offboard.sysid.series import DT_S, FlightSeries

MAX_REL_HALF_WIDTH = 0.10
"""An estimate whose 95 % interval's half width is more than this share of its value is
not pinned down by the flights (fly more, or with more motion) and is left out."""


@dataclass(frozen=True)
class Row:
    """One line of the table: name, estimate, unit, R^2 of its fit, plausible range,
    and whether the overlay carries it (the others are reported only)."""

    name: str
    estimate: Estimate
    unit: str
    r2: float
    low: float
    high: float
    in_overlay: bool = True

    @property
    def pinned(self) -> bool:
        """Pinned down: inside its plausible range with a narrow enough interval."""
        e = self.estimate
        if not (math.isfinite(e.value) and self.low <= e.value <= self.high):
            return False
        if not (math.isfinite(e.low) and math.isfinite(e.high)):
            return False
        return e.half_width <= MAX_REL_HALF_WIDTH * abs(e.value)


def rows(ident: Identification) -> list[Row]:
    """The table's rows, in the order printed."""
    v, h = ident.vertical, ident.horizontal
    out = [
        Row("hover thrust", v.hover_thrust_norm, "(0..1)", v.fit.r2, 0.05, 0.95),
        Row("roll time constant", ident.roll.tau_s, "s", ident.roll.fit.r2, 0.02, 1.0),
        Row("pitch time constant", ident.pitch.tau_s, "s", ident.pitch.fit.r2, 0.02, 1.0),
        Row("drag forward / mass", h.drag_per_s[0], "1/s", h.fits[0].r2, 0.0, 5.0),
        Row("drag right / mass", h.drag_per_s[1], "1/s", h.fits[1].r2, 0.0, 5.0),
        # in the overlay when pinned, 0 there otherwise (a climb and a descent rarely pin
        # it): reported like the values that only inform
        Row("drag down / mass", v.drag_d_per_s, "1/s", v.fit.r2, 0.0, 5.0, in_overlay=False),
    ]
    if v.hover_per_volt is not None:
        out.insert(1, Row("hover thrust per volt", v.hover_per_volt, "1/V", v.fit.r2,
                          -0.5, 0.0, in_overlay=False))
    if ident.latency is not None:
        out.append(Row("mocap latency", ident.latency.latency_s, "s", ident.latency.r2,
                       0.0, 0.5, in_overlay=False))
    return out


def table(ident: Identification) -> str:
    """The estimates as aligned text lines, one per row, the unpinned ones marked."""
    lines = [f"flights: {len(ident.flights)}, {ident.rows_in_air * DT_S:.1f} s in the air "
             f"(position: {ident.position_source})",
             f"{'':24s} {'estimate':>10s} {'95 % interval':>22s}  {'R^2':>5s}"]
    for r in rows(ident):
        e = r.estimate
        mark = ""
        if not r.pinned:
            mark = "  not pinned down" + (": left out of the overlay" if r.in_overlay else "")
        lines.append(f"{r.name:24s} {e.value:10.4f} [{e.low:9.4f}, {e.high:9.4f}] "
                     f"{r.unit:6s} {r.r2:5.2f}{mark}")
    rd, pd = ident.roll_with_dead_time, ident.pitch_with_dead_time
    lines.append(f"with a dead time: roll {rd.tau_s.value:.3f} s after "
                 f"{rd.dead_time_s * 1e3:.0f} ms, pitch {pd.tau_s.value:.3f} s after "
                 f"{pd.dead_time_s * 1e3:.0f} ms; thrust behind its command "
                 f"{ident.vertical.thrust_delay_s * 1e3:.0f} ms")
    return "\n".join(lines)


def overlay(ident: Identification, mass_kg: float) -> dict[str, Any]:
    """The daemon config overlay of the pinned-down values: ``fcu.hover_thrust``,
    ``control.nmpc.tau_phi_s`` / ``tau_theta_s``, ``control.vehicle.drag_frd_n_s_m``
    (per unit mass times mass_kg, kg: the config's vehicle mass)."""
    by_name = {r.name: r for r in rows(ident)}
    out: dict[str, Any] = {"version": 1}
    fcu: dict[str, Any] = {}
    nmpc: dict[str, Any] = {}
    vehicle: dict[str, Any] = {}
    if by_name["hover thrust"].pinned:
        fcu["hover_thrust"] = round(ident.vertical.hover_thrust_norm.value, 4)
    if by_name["roll time constant"].pinned:
        nmpc["tau_phi_s"] = round(ident.roll.tau_s.value, 4)
    if by_name["pitch time constant"].pinned:
        nmpc["tau_theta_s"] = round(ident.pitch.tau_s.value, 4)
    drag = [by_name["drag forward / mass"], by_name["drag right / mass"],
            by_name["drag down / mass"]]
    if drag[0].pinned and drag[1].pinned:
        down = drag[2].estimate.value if drag[2].pinned else 0.0
        vehicle["drag_frd_n_s_m"] = [round(drag[0].estimate.value * mass_kg, 4),
                                  round(drag[1].estimate.value * mass_kg, 4),
                                  round(down * mass_kg, 4)]
    if fcu:
        out["fcu"] = fcu
    control: dict[str, Any] = {}
    if vehicle:
        control["vehicle"] = vehicle
    if nmpc:
        control["nmpc"] = nmpc
    if control:
        out["control"] = control
    return out


def overlay_yaml(ident: Identification, mass_kg: float) -> str:
    """``overlay`` as a YAML document with a comment of where it came from."""
    import yaml

    head = ["# sav-offboard sysid: identified from", *(f"#   {f}" for f in ident.flights),
            f"# with the vehicle's mass {mass_kg} kg (control.vehicle.mass_kg)",
            "# load it beside the config: sav-offboard --config FILE --overlay THIS"]
    return "\n".join(head) + "\n" + yaml.safe_dump(overlay(ident, mass_kg), sort_keys=False)


def figure(ident: Identification, series: Sequence[FlightSeries], path: Path) -> Path:
    """The fit of each model on the first flight, as a PNG at ``path``: the roll and
    pitch simulated from their commands by the identified lags against the logged ones,
    and the vertical thrust balance, fitted against measured."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    s = series[0]
    fig = Figure(figsize=(10.0, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    t = s.t_s - s.t_s[0]
    for ax, name, angle, cmd, lag in (
        (axes[0], "roll", s.roll_rad, s.cmd_roll_rad, ident.roll),
        (axes[1], "pitch", s.pitch_rad, s.cmd_pitch_rad, ident.pitch),
    ):
        sim = _simulate_lag(angle, cmd, s.air, lag.tau_s.value, 0)
        ax.plot(t, np.degrees(np.where(s.air, angle, np.nan)), lw=0.8, label="logged")
        ax.plot(t, np.degrees(sim), lw=0.8, label=f"model, tau {lag.tau_s.value:.3f} s")
        ax.set_ylabel(f"{name}, deg")
        ax.set_title(f"{name}: R^2 {lag.fit.r2:.2f} (of one step's change)", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
    v = ident.vertical
    k = GRAVITY_M_S2 / v.hover_thrust_norm.value
    tz = s.thrust_norm * np.cos(s.roll_rad) * np.cos(s.pitch_rad)
    from sav_offboard.sysid.fits import delayed, derivative, smooth

    a_d = derivative(smooth(s.v_ned_m_s[:, 2], DT_S), DT_S)
    tz_d = smooth(delayed(tz, round(v.thrust_delay_s / DT_S)), DT_S)
    fitted = k * tz_d + v.drag_d_per_s.value * smooth(s.v_ned_m_s[:, 2], DT_S)
    axes[2].plot(t, np.where(s.air, GRAVITY_M_S2 - a_d, np.nan), lw=0.6, label="g - a_d, logged")
    axes[2].plot(t, np.where(s.air, fitted, np.nan), lw=0.8,
                 label=f"model, hover thrust {v.hover_thrust_norm.value:.3f}")
    axes[2].set_ylabel("m/s^2")
    axes[2].set_xlabel(f"t, s ({s.path.name})")
    axes[2].set_title(f"vertical balance: R^2 {v.fit.r2:.2f}", fontsize=9)
    axes[2].legend(loc="upper right", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _simulate_lag(angle: np.ndarray, cmd: np.ndarray, air: np.ndarray, tau_s: float,
                  dead_steps: int) -> np.ndarray:
    """The first-order lag driven by cmd, restarted from the logged angle at each start
    of a stretch in the air; NaN outside them (rad)."""
    out = np.full(len(angle), np.nan)
    a = 1.0 - math.exp(-DT_S / tau_s) if tau_s > 0 else 1.0
    x = math.nan
    for k in range(len(angle)):
        if not air[k]:
            x = math.nan
            continue
        if not math.isfinite(x):
            x = float(angle[k])
        out[k] = x
        x += a * (float(cmd[max(0, k - dead_steps)]) - x)
    return out
