"""What the vehicle truly did in a run, for judging a flight by the simulator's truth.

``TruthRecorder.observe(t_s, p_ned, v_ned)`` at each control step (sim time, the plant's
true position and velocity, NED m and m/s); ``summary()`` gives the touchdowns (the
downward speed at each return to the floor, or to a surface it comes to rest on), the
extremes of the flight (height, distance from the start) and a track at ``track_hz`` for
comparing with a flight log. Pure: no clock, fed plain floats.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

AIRBORNE_M = 0.05
"""Above the start height by this much: in the air (a touchdown is counted after it)."""
ON_FLOOR_M = 0.01
"""Within this of the start height (the vehicle resting on its legs): on the floor."""
ASCENT_END_M = 0.05
"""The first ascent (the take-off) ends when the vehicle is this far below its highest
point so far, m (the first descent: a landing or a move down)."""


@dataclass
class TruthRecorder:
    """The run's truth. start_z_ned_m: the vehicle's resting height (the first sample's)."""

    track_hz: float = 10.0
    start_ned_m: tuple[float, float, float] | None = None
    touchdown_speeds_m_s: list[float] = field(default_factory=list)
    max_height_m: float = 0.0
    max_distance_m: float = 0.0
    takeoff_max_climb_m_s: float = 0.0
    track: list[tuple[float, float, float, float]] = field(default_factory=list)
    hover_track: list[tuple[float, float]] = field(default_factory=list)
    _airborne: bool = False
    _max_down_m_s: float = 0.0
    _next_track_s: float = 0.0
    _ascending: bool = True

    def observe(self, t_s: float, p_ned: tuple[float, float, float],
                v_ned: tuple[float, float, float], raised_m: float = 0.0,
                hover_thrust: Callable[[], float] | None = None) -> None:
        """One sample at sim time ``t_s`` (s): true position (m) and velocity (m/s), NED;
        ``raised_m``: how far the surface under the vehicle is above the floor (a table),
        m: a touchdown there is a touchdown too. ``hover_thrust``: the true hover thrust
        now (normalised; asked for only at the track's rate while in the air, the
        vehicle's mass and battery as they are)."""
        if self.start_ned_m is None:
            self.start_ned_m = (float(p_ned[0]), float(p_ned[1]), float(p_ned[2]))
        x0, y0, z0 = self.start_ned_m
        height_m = z0 - p_ned[2]
        self.max_height_m = max(self.max_height_m, height_m)
        if self._ascending:
            # the take-off's jump off the floor and its climb, before the first descent
            self.takeoff_max_climb_m_s = max(self.takeoff_max_climb_m_s, -float(v_ned[2]))
            self._ascending = height_m > self.max_height_m - ASCENT_END_M
        dist = math.sqrt((p_ned[0] - x0) ** 2 + (p_ned[1] - y0) ** 2 + height_m**2)
        self.max_distance_m = max(self.max_distance_m, dist)
        clearance_m = height_m - raised_m
        if clearance_m > AIRBORNE_M:
            self._airborne = True
        if self._airborne:
            # The touchdown's speed: the fastest descent in the last few cm, the floor's
            # contact having slowed it by the time the vehicle rests.
            if clearance_m < AIRBORNE_M:
                self._max_down_m_s = max(self._max_down_m_s, float(v_ned[2]))
            else:
                self._max_down_m_s = 0.0
            if clearance_m <= ON_FLOOR_M:
                self.touchdown_speeds_m_s.append(round(self._max_down_m_s, 4))
                self._airborne, self._max_down_m_s = False, 0.0
        if t_s + 1e-9 >= self._next_track_s:
            if hover_thrust is not None and self._airborne:
                with contextlib.suppress(ValueError):  # a vehicle that cannot hover here
                    self.hover_track.append((round(t_s, 3), round(hover_thrust(), 5)))
            self.track.append((round(t_s, 3), round(float(p_ned[0]), 4),
                               round(float(p_ned[1]), 4), round(float(p_ned[2]), 4)))
            self._next_track_s = t_s + 1.0 / self.track_hz

    def summary(self) -> dict[str, Any]:
        """JSON-ready: touchdown_speeds_m_s, max_height_m, max_distance_m (from the start,
        m), takeoff_max_climb_m_s (the fastest true climb before the first descent of
        ``ASCENT_END_M``, m/s), in_air_at_end, track [[t_s, x, y, z], ...] (NED m),
        hover_thrust_track [[t_s, hover thrust normalised], ...] in the air."""
        return {
            "touchdown_speeds_m_s": list(self.touchdown_speeds_m_s),
            "max_height_m": round(self.max_height_m, 4),
            "max_distance_m": round(self.max_distance_m, 4),
            "takeoff_max_climb_m_s": round(self.takeoff_max_climb_m_s, 4),
            "in_air_at_end": self._airborne,
            "track": [list(row) for row in self.track],
            "hover_thrust_track": [list(row) for row in self.hover_track],
        }
