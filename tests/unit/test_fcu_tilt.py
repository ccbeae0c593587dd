"""The FCU's tilt error against mocap's, measured and carried into the setpoint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sav_offboard.control.types import AttitudeThrustCommand
from sav_offboard.core.fcu_tilt import LIMIT_RAD, FcuTiltError
from sav_offboard.frames import euler_to_quat, quat_multiply, quat_to_euler

DT_S = 0.01


def _rotvec_quat(x: float, y: float) -> np.ndarray:
    a = math.hypot(x, y)
    return np.array([math.cos(a / 2), x / a * math.sin(a / 2), y / a * math.sin(a / 2), 0.0])


def test_the_fcus_own_tilt_error_is_measured_and_the_vehicle_then_flies_the_command() -> None:
    # The FCU's estimate: the truth turned by 1.8 degrees of roll and -0.4 of pitch.
    q_err = _rotvec_quat(math.radians(1.8), math.radians(-0.4))
    tilt = FcuTiltError()
    rng = np.random.default_rng(2)
    for k in range(500):  # 5 s of a manoeuvring vehicle, mocap a little noisy
        q_true = euler_to_quat(0.2 * math.sin(k * 0.01), 0.1 * math.cos(k * 0.02), 0.7)
        q_mocap = quat_multiply(q_true, _rotvec_quat(*rng.normal(0.0, math.radians(0.15), 2)))
        tilt.update(DT_S, q_mocap, quat_multiply(q_true, q_err))
    assert np.degrees(tilt.error_frd) == pytest.approx([1.8, -0.4], abs=0.1)
    cmd = AttitudeThrustCommand(0.1, -0.05, 0.7, 0.42, 9.0, solve_time_s=3e-4)
    sent = tilt.correct(cmd)
    assert (sent.thrust_norm, sent.thrust_acc_m_s2, sent.solve_time_s) == (0.42, 9.0, 3e-4)
    # The FCU brings its estimate to the setpoint sent: the truth is then the command.
    q_true_held = quat_multiply(sent.q_ned_frd, np.array([q_err[0], *(-q_err[1:])]))
    assert quat_to_euler(q_true_held) == pytest.approx((0.1, -0.05, 0.7), abs=math.radians(0.1))


def test_the_error_is_held_while_either_attitude_is_missing_and_is_bounded() -> None:
    tilt = FcuTiltError()
    level = np.array([1.0, 0.0, 0.0, 0.0])
    tilt.update(DT_S, level, _rotvec_quat(math.radians(1.0), 0.0))
    held = tilt.error_frd.copy()
    tilt.update(DT_S, None, level)
    tilt.update(DT_S, level, None)
    assert np.array_equal(tilt.error_frd, held)
    for _ in range(3000):  # a wildly wrong FCU estimate is believed only up to the limit
        tilt.update(DT_S, level, _rotvec_quat(math.radians(30.0), 0.0))
    assert tilt.error_frd[0] == pytest.approx(LIMIT_RAD)


def test_no_error_seen_leaves_the_command_alone() -> None:
    cmd = AttitudeThrustCommand(0.1, -0.05, 0.7, 0.42, 9.0)
    assert FcuTiltError().correct(cmd) is cmd
