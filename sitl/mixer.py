"""The quad-X mixer: collective thrust and body torques to four motor commands.

PX4 motor order and geometry (quad_x): 1 front-right CCW, 2 rear-left CCW,
3 front-left CW, 4 rear-right CW. Without saturation the motor commands are

    u_i = thrust + a * (ROLL_i * roll + PITCH_i * pitch) + YAW_i * yaw

with a = sqrt(1/2) (PX4's normalisation of an X quad), ROLL = (-1, +1, +1, -1)
(the left rotors roll the body right-side down), PITCH = (+1, -1, +1, -1) (front
rotors pitch the nose up), YAW = (+1, +1, -1, -1) (CCW rotors yaw clockwise seen
from above, positive in FRD).

Saturation: roll and pitch keep their direction (scaled down together only if their
spread alone exceeds the range), then yaw is reduced, and the collective thrust is
what gets cut or raised to fit the result into [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Sequence

ROLL_MIX: tuple[float, float, float, float] = (-1.0, 1.0, 1.0, -1.0)
PITCH_MIX: tuple[float, float, float, float] = (1.0, -1.0, 1.0, -1.0)
YAW_MIX: tuple[float, float, float, float] = (1.0, 1.0, -1.0, -1.0)
RP_SCALE = math.sqrt(0.5)


def mix_quad_x(
    thrust_norm: float, torque_norm_frd: Sequence[float], raise_thrust: bool = True
) -> tuple[float, float, float, float]:
    """Motor commands in [0, 1] (PX4 order) for a collective and body torques.

    thrust_norm: collective thrust, normalised, clamped to [0, 1].
    torque_norm_frd: (roll, pitch, yaw) torque demands, normalised, clamped to [-1, 1].
    raise_thrust: when False the collective is only ever cut (PX4 without air mode):
    at low thrust the torques are scaled down instead of raising the collective.
    Non-finite inputs count as zero.
    """
    t = _clamp(thrust_norm, 0.0, 1.0)
    roll = _clamp(torque_norm_frd[0], -1.0, 1.0)
    pitch = _clamp(torque_norm_frd[1], -1.0, 1.0)
    yaw = _clamp(torque_norm_frd[2], -1.0, 1.0)

    rp = [RP_SCALE * (ROLL_MIX[i] * roll + PITCH_MIX[i] * pitch) for i in range(4)]
    span = max(rp) - min(rp)
    if span > 1.0:
        rp = [v / span for v in rp]
        span = 1.0

    yw = [YAW_MIX[i] * yaw for i in range(4)]
    # Largest yaw fraction k for which the spread of rp + k*yw still fits in [0, 1].
    k = 1.0
    for i in range(4):
        for j in range(4):
            dy = yw[i] - yw[j]
            if dy > 1e-12:
                k = min(k, max(0.0, (1.0 - (rp[i] - rp[j])) / dy))
    diff = [rp[i] + k * yw[i] for i in range(4)]

    lo, hi = min(diff), max(diff)
    if raise_thrust:
        t = min(max(t, -lo), 1.0 - hi)
    else:
        t = min(t, 1.0 - hi)
        if t + lo < 0.0:
            s = t / -lo if lo < 0.0 else 0.0
            diff = [v * s for v in diff]
    out = [_clamp(t + v, 0.0, 1.0) for v in diff]
    return out[0], out[1], out[2], out[3]


def torque_of_motors(u: Sequence[float]) -> tuple[float, float, float, float]:
    """The (thrust, roll, pitch, yaw) a command set stands for, inverting the mixer's
    linear part: thrust is the mean, torques in the mixer's normalised units."""
    thrust = sum(u) / 4.0
    roll = sum(ROLL_MIX[i] * u[i] for i in range(4)) / (4.0 * RP_SCALE)
    pitch = sum(PITCH_MIX[i] * u[i] for i in range(4)) / (4.0 * RP_SCALE)
    yaw = sum(YAW_MIX[i] * u[i] for i in range(4)) / 4.0
    return thrust, roll, pitch, yaw


def _clamp(x: float, lo: float, hi: float) -> float:
    x = float(x)
    if not math.isfinite(x):
        return 0.0 if lo <= 0.0 <= hi else lo
    return lo if x < lo else hi if x > hi else x
