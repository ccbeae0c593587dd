"""Steady wind plus gusts: a first-order Gauss-Markov process per NED axis.

This is the first-order (Dryden-like) turbulence shape: each axis is white noise
through a low-pass filter of time constant ``gust_time_constant_s``, scaled so that
its stationary standard deviation is ``gust_std_m_s``. The process is updated on a
fixed time grid (``update_period_s``), so the wind seen at a given time does not depend
on how the caller splits its steps; it is deterministic given the generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WindParams:
    """Wind in the world frame. Indoors (a motion-capture hall) the gusts are the
    vehicle's own recirculating downwash."""

    steady_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Mean wind velocity, m/s, NED (the direction the air moves to)."""
    gust_std_m_s: tuple[float, float, float] = (0.12, 0.12, 0.06)
    """Stationary standard deviation of the gusts per NED axis, m/s."""
    gust_time_constant_s: float = 1.5
    """Correlation time of the gusts, s."""
    update_period_s: float = 0.01
    """Grid on which the gust process advances, s (gusts are smooth at this scale)."""

    def __post_init__(self) -> None:
        if any(s < 0 for s in self.gust_std_m_s):
            raise ValueError("wind gust_std_m_s must be >= 0")
        if self.gust_time_constant_s <= 0:
            raise ValueError("wind gust_time_constant_s must be > 0")
        if self.update_period_s <= 0:
            raise ValueError("wind update_period_s must be > 0")

    @classmethod
    def calm(cls) -> WindParams:
        """No wind and no gusts."""
        return cls(steady_ned_m_s=(0.0, 0.0, 0.0), gust_std_m_s=(0.0, 0.0, 0.0))


class WindModel:
    """Wind velocity (NED, m/s) as a function of advancing time."""

    _BLOCK = 256

    def __init__(self, params: WindParams, rng: np.random.Generator) -> None:
        self._p = params
        self._rng = rng
        a = math.exp(-params.update_period_s / params.gust_time_constant_s)
        self._a = a
        self._b = tuple(s * math.sqrt(1.0 - a * a) for s in params.gust_std_m_s)
        self._active = any(s > 0 for s in params.gust_std_m_s)
        # Start from the stationary distribution, so there is no start-up transient.
        if self._active:
            g0 = rng.standard_normal(3)
            self._gust = [float(g0[i]) * params.gust_std_m_s[i] for i in range(3)]
        else:
            self._gust = [0.0, 0.0, 0.0]
        self._k_next = 1
        self._normals: list[float] = []
        self._i_normal = 0
        self._update_wind()

    def advance(self, t_s: float) -> tuple[float, float, float]:
        """Advance the gusts to time ``t_s`` (s, non-decreasing) and return the wind (NED, m/s)."""
        period = self._p.update_period_s
        while self._k_next * period <= t_s + 1e-12:
            self._k_next += 1
            if self._active:
                a = self._a
                g = self._gust
                for i in range(3):
                    g[i] = a * g[i] + self._b[i] * self._normal()
                self._update_wind()
        return self._wind

    @property
    def next_update_s(self) -> float:
        """Time (s) at which the gusts next change; the wind is constant before it."""
        return self._k_next * self._p.update_period_s - 1e-12

    @property
    def wind_ned_m_s(self) -> tuple[float, float, float]:
        """The wind now, m/s, NED."""
        return self._wind

    def _normal(self) -> float:
        # Normals come in blocks: one scalar draw per call from a Generator costs
        # about as much as a whole rigid-body substep.
        if self._i_normal >= len(self._normals):
            self._normals = self._rng.standard_normal(self._BLOCK).tolist()
            self._i_normal = 0
        v = self._normals[self._i_normal]
        self._i_normal += 1
        return v

    def _update_wind(self) -> None:
        s = self._p.steady_ned_m_s
        g = self._gust
        self._wind = (s[0] + g[0], s[1] + g[1], s[2] + g[2])
