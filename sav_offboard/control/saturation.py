"""Thrust saturation: what the vehicle can push, and what gives way when it cannot.

The thrust a command can ask for is ``thrust_acc_max(hover)``: full collective
(normalised 1.0) stands for ``g / hover_thrust_norm`` of mass-normalised thrust (the
hover-thrust model of ``thrust_norm_from_acc``). A command beyond it is cut to it with
the vertical part kept first and the tilt giving way (``prioritise_vertical``), as PX4's
position controller does: PositionControl::_velocityControl saturates the vertical
thrust first and allows the horizontal only what is left of the maximum
(src/modules/mc_pos_control/PositionControl/PositionControl.cpp, "Get allowed
horizontal thrust after prioritizing vertical control"). A vehicle near its thrust
limit then keeps its height and lets its horizontal tracking lag, instead of tilting
and sinking.
"""

from __future__ import annotations

import math


def thrust_acc_max(hover_thrust_norm: float, g_m_s2: float) -> float:
    """Mass-normalised thrust at full collective, m/s^2: g / hover (hover in 0..1)."""
    return g_m_s2 / hover_thrust_norm


def prioritise_vertical(roll_rad: float, pitch_rad: float, thrust_acc_m_s2: float,
                        thrust_max_m_s2: float) -> tuple[float, float, float]:
    """(roll, pitch, thrust) with the thrust cut to thrust_max_m_s2: its vertical part
    (along the world's up, T cos(roll) cos(pitch)) kept up to the maximum, the tilt
    reduced so that the rest fits, in the same direction. Unchanged when it fits.

    Angles ZYX Euler in rad (yaw does not enter), thrusts mass-normalised, m/s^2.
    """
    if thrust_acc_m_s2 <= thrust_max_m_s2:
        return roll_rad, pitch_rad, thrust_acc_m_s2
    # the thrust direction in the yaw frame: z_b = (cr sp, -sr, cr cp) up to sign
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    up = thrust_acc_m_s2 * cr * cp
    if up >= thrust_max_m_s2 or up <= 0.0:
        return 0.0, 0.0, thrust_max_m_s2
    horizontal = math.sqrt(max(thrust_max_m_s2**2 - up * up, 0.0))
    hx, hy = thrust_acc_m_s2 * cr * sp, -thrust_acc_m_s2 * sr  # forward, right (yaw frame)
    scale = horizontal / math.hypot(hx, hy)
    hx, hy = hx * scale, hy * scale
    # back to ZYX angles of the thrust vector (hx, hy, up) of norm thrust_max
    new_roll = math.asin(max(-1.0, min(1.0, -hy / thrust_max_m_s2)))
    new_pitch = math.atan2(hx, up)
    return new_roll, new_pitch, thrust_max_m_s2
