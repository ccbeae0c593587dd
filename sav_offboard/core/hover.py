"""The hover thrust as measured, not as configured: from the take-off's lift-off, and as
the vertical disturbance the controllers and the observer carry it in.

A vehicle heavier or lighter than its hover-thrust parameter says hovers at another
thrust. The controllers model the thrust as ``thrust_norm / hover_thrust_norm * g`` with
the configured hover thrust, so the error shows as a steady vertical disturbance
``d_z = g * (true / configured - 1)`` (NED, down positive: a heavy vehicle's pulls down),
the one the observer learns in flight. On the ground nothing is learnt; the take-off
ramps the thrust until mocap sees the vehicle rise and takes the thrust then, less what
the ramp added since the thrust passed the weight (``liftoff_hover_thrust``).
"""

from __future__ import annotations

import math

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2, FloatArray


def liftoff_hover_thrust(
    thrust_norm: float, rate_norm_s: float, height_m: float, g_m_s2: float = GRAVITY_M_S2
) -> float:
    """The hover thrust (normalised) of a vehicle seen ``height_m`` (m) off the floor
    while its thrust ramps at ``rate_norm_s`` (normalised per s) and is ``thrust_norm``.

    Past the weight, the excess thrust grows as ``rate * t``, so the height grows as
    ``g * rate * t**3 / (6 * hover)``: the ramp crossed the weight ``t`` seconds before it
    was seen, ``t = (6 * hover * height / (g * rate)) ** (1/3)``, and ``rate * t`` of the
    thrust is excess. (Two fixed-point rounds: ``t`` depends on the hover thrust itself.)
    """
    hover = thrust_norm
    if rate_norm_s <= 0.0 or height_m <= 0.0:
        return hover
    for _ in range(2):
        t_s = (6.0 * hover * height_m / (g_m_s2 * rate_norm_s)) ** (1.0 / 3.0)
        hover = thrust_norm - rate_norm_s * t_s
    return max(hover, 0.5 * thrust_norm)


def hover_disturbance_ned(
    hover_norm: float, configured_norm: float, g_m_s2: float = GRAVITY_M_S2
) -> FloatArray:
    """The disturbance (3,) m/s^2 NED that makes a controller built for
    ``configured_norm`` hover at ``hover_norm`` (level, vertical only)."""
    return np.array([0.0, 0.0, g_m_s2 * (hover_norm / configured_norm - 1.0)])


def hover_thrust_of(d_z_ned_m_s2: float, configured_norm: float,
                    g_m_s2: float = GRAVITY_M_S2) -> float:
    """The hover thrust (normalised) a vertical disturbance d_z (m/s^2, NED) stands for:
    the inverse of ``hover_disturbance_ned`` (NaN in, NaN out)."""
    if not math.isfinite(d_z_ned_m_s2):
        return math.nan
    return configured_norm * (1.0 + d_z_ned_m_s2 / g_m_s2)
