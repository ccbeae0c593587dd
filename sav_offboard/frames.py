"""Frames and rotations.

Conventions (see docs/design.md): world frame NED, body frame FRD, quaternions as
``(w, x, y, z)`` with ``q_ned_frd`` rotating FRD vectors into NED, Euler angles
ZYX (yaw, pitch, roll) in radians. Pure numpy, no state.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

GRAVITY_M_S2 = 9.80665
"""Standard gravity, m/s^2 (positive number; in NED gravity is ``+g`` on z)."""


def quat_normalize(q: npt.ArrayLike) -> FloatArray:
    """Return the unit quaternion of ``q`` (shape (4,), w first); sign kept."""
    qa = np.asarray(q, dtype=np.float64)
    n = float(np.linalg.norm(qa))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {qa!r} has no direction")
    return qa / n


def quat_multiply(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` of two quaternions (w, x, y, z); shape (4,)."""
    aw, ax, ay, az = np.asarray(a, dtype=np.float64)
    bw, bx, by, bz = np.asarray(b, dtype=np.float64)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: npt.ArrayLike) -> FloatArray:
    """Conjugate (the inverse of a unit quaternion); shape (4,)."""
    w, x, y, z = np.asarray(q, dtype=np.float64)
    return np.array([w, -x, -y, -z])


def quat_to_rotmat(q: npt.ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) of unit quaternion ``q_a_b``: ``v_a = R @ v_b``."""
    w, x, y, z = np.asarray(q, dtype=np.float64)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_rotate(q: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
    """Rotate vector ``v`` (3,) from frame b into frame a with ``q_a_b``."""
    return quat_to_rotmat(q) @ np.asarray(v, dtype=np.float64)


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Quaternion ``q_ned_frd`` (w, x, y, z) of ZYX Euler angles in radians."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_to_euler(q: npt.ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in radians of ``q_ned_frd``."""
    w, x, y, z = np.asarray(q, dtype=np.float64)
    sin_pitch = 2 * (w * y - z * x)
    if abs(sin_pitch) >= 1.0 - 1e-12:
        # Gimbal lock: only yaw - sign * roll is defined; put it all in yaw.
        pitch = math.copysign(math.pi / 2, sin_pitch)
        yaw = -math.copysign(1.0, sin_pitch) * 2 * math.atan2(x, w)
        return 0.0, pitch, wrap_pi(yaw)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi
