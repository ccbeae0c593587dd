"""The identification fits on series made from known parameters, with noise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sav_offboard.sysid.fits import (
    GRAVITY_M_S2,
    Estimate,
    FitError,
    fit_attitude_lag,
    fit_horizontal,
    fit_latency,
    fit_vertical,
    least_squares,
    thrust_acc_ned,
)
from sav_offboard.sysid.report import Row

DT = 0.01
N = 4000


def lag_response(cmd: np.ndarray, tau_s: float, dead_steps: int = 0) -> np.ndarray:
    a = 1.0 - math.exp(-DT / tau_s)
    out = np.zeros(len(cmd))
    for k in range(len(cmd) - 1):
        out[k + 1] = out[k] + a * (cmd[max(0, k - dead_steps)] - out[k])
    return out


def smooth_noise(rng: np.random.Generator, n: int, std: float, width: int = 50) -> np.ndarray:
    x = rng.normal(0.0, 1.0, n + width)
    x = np.convolve(x, np.ones(width) / width, mode="valid")[:n]
    return x * std / x.std()


@pytest.mark.parametrize("tau_s", [0.1, 0.152, 0.3])
def test_attitude_lag_recovers_tau_with_a_bias_in_the_estimate(tau_s: float) -> None:
    rng = np.random.default_rng(1)
    cmd = smooth_noise(rng, N, math.radians(5.0))
    angle = lag_response(cmd, tau_s) + math.radians(1.5)  # a tilt error of the estimate
    angle += rng.normal(0.0, math.radians(0.01), N)
    lag = fit_attitude_lag(angle, cmd, np.ones(N, dtype=bool), DT, 0.0)
    assert lag.tau_s.value == pytest.approx(tau_s, rel=0.05)
    assert lag.tau_s.low <= tau_s <= lag.tau_s.high


def test_attitude_lag_finds_the_dead_time() -> None:
    rng = np.random.default_rng(2)
    cmd = smooth_noise(rng, N, math.radians(5.0), width=10)
    angle = lag_response(cmd, 0.12, dead_steps=4)
    lag = fit_attitude_lag(angle, cmd, np.ones(N, dtype=bool), DT)
    assert lag.dead_time_s == pytest.approx(0.04)
    assert lag.tau_s.value == pytest.approx(0.12, rel=0.02)


def test_an_angle_that_does_not_follow_its_command_is_refused() -> None:
    rng = np.random.default_rng(3)
    cmd = smooth_noise(rng, N, 0.1)
    with pytest.raises(FitError):
        fit_attitude_lag(-lag_response(cmd, 0.15), cmd, np.ones(N, dtype=bool), DT, 0.0)


def vertical_world(rng: np.random.Generator, hover: float, drag_d: float,
                   per_volt: float = 0.0) -> tuple[np.ndarray, ...]:
    """v_d from g - k(V) T cos + ... integrated; T varies around hover."""
    thrust = hover + smooth_noise(rng, N, 0.03, width=20)
    tilt_cos = np.cos(smooth_noise(rng, N, 0.1))
    volts = np.linspace(16.6, 15.4, N)
    hover_v = hover + per_volt * (volts - np.median(volts))
    k = GRAVITY_M_S2 / hover_v
    v = np.zeros(N)
    for i in range(N - 1):
        a = GRAVITY_M_S2 - k[i] * thrust[i] * tilt_cos[i] - drag_d * v[i]
        v[i + 1] = v[i] + a * DT
    return v + rng.normal(0.0, 0.002, N), thrust, tilt_cos, volts


def test_vertical_balance_recovers_hover_thrust_and_its_voltage_slope() -> None:
    rng = np.random.default_rng(4)
    v, thrust, tilt_cos, volts = vertical_world(rng, 0.62, 0.25, per_volt=-0.03)
    fit = fit_vertical(v, thrust, tilt_cos, np.ones(N, dtype=bool), DT, volts)
    assert fit.hover_thrust_norm.value == pytest.approx(0.62, rel=0.01)
    assert fit.hover_per_volt is not None
    assert fit.hover_per_volt.value == pytest.approx(-0.03, rel=0.15)
    assert fit.drag_d_per_s.value == pytest.approx(0.25, rel=0.1)


def test_a_steady_voltage_is_not_fitted() -> None:
    rng = np.random.default_rng(5)
    v, thrust, tilt_cos, _ = vertical_world(rng, 0.5, 0.2)
    fit = fit_vertical(v, thrust, tilt_cos, np.ones(N, dtype=bool), DT, np.full(N, 16.4))
    assert fit.hover_per_volt is None and fit.voltage_ref_v is None
    assert fit.hover_thrust_norm.value == pytest.approx(0.5, rel=0.01)


def test_horizontal_drag_per_axis_in_the_heading_frame() -> None:
    rng = np.random.default_rng(6)
    yaw = np.full(N, math.radians(30.0))
    drag = (0.8, 0.4)  # forward, right: 1/s
    z_b = np.zeros((N, 3))
    z_b[:, 0] = smooth_noise(rng, N, 0.15)
    z_b[:, 1] = smooth_noise(rng, N, 0.15)
    z_b[:, 2] = np.sqrt(1 - z_b[:, 0] ** 2 - z_b[:, 1] ** 2)
    thrust = np.full(N, 0.5)
    acc = thrust_acc_ned(GRAVITY_M_S2 / 0.5, thrust, z_b)
    c, s = math.cos(yaw[0]), math.sin(yaw[0])
    v = np.zeros((N, 3))
    for i in range(N - 1):
        fwd = c * v[i, 0] + s * v[i, 1]
        right = -s * v[i, 0] + c * v[i, 1]
        d_fwd, d_right = -drag[0] * fwd, -drag[1] * right
        drag_ned = np.array([c * d_fwd - s * d_right, s * d_fwd + c * d_right])
        v[i + 1, :2] = v[i, :2] + (acc[i, :2] + drag_ned + [0.05, -0.02]) * DT
    fit = fit_horizontal(v, acc, yaw, np.ones(N, dtype=bool), DT)
    assert fit.drag_per_s[0].value == pytest.approx(drag[0], rel=0.03)
    assert fit.drag_per_s[1].value == pytest.approx(drag[1], rel=0.03)


@pytest.mark.parametrize("latency_s", [0.004, 0.008, 0.025])
def test_latency_of_a_position_behind_the_velocity(latency_s: float) -> None:
    rng = np.random.default_rng(7)
    t = np.arange(N) * DT
    v = np.stack([smooth_noise(rng, N, 1.0, 30), smooth_noise(rng, N, 1.0, 30),
                  np.zeros(N)], axis=1)
    p_true = np.concatenate([np.zeros((1, 3)),
                             np.cumsum(0.5 * (v[1:] + v[:-1]), axis=0) * DT])  # trapezoids
    p_late = np.stack([np.interp(t - latency_s, t, p_true[:, j]) for j in range(3)], axis=1)
    p_late += rng.normal(0.0, 0.0003, p_late.shape)
    lat = fit_latency(p_late, v, np.ones(N, dtype=bool), DT)
    assert lat.latency_s.value == pytest.approx(latency_s, abs=0.001)
    assert lat.latency_s.low <= latency_s <= lat.latency_s.high


def test_too_few_rows_is_an_error_that_says_so() -> None:
    with pytest.raises(FitError, match="usable rows"):
        least_squares(np.ones((5, 2)), np.ones(5), DT)


def test_an_estimate_is_pinned_only_when_narrow_and_plausible() -> None:
    assert Row("x", Estimate(0.15, 0.14, 0.16), "s", 0.9, 0.0, 1.0).pinned
    assert not Row("x", Estimate(0.15, 0.05, 0.25), "s", 0.9, 0.0, 1.0).pinned
    assert not Row("x", Estimate(-0.1, -0.11, -0.09), "1/s", 0.9, 0.0, 5.0).pinned
    assert not Row("x", Estimate(0.15, math.nan, 0.16), "s", 0.9, 0.0, 1.0).pinned


def test_a_log_without_what_the_fits_need_names_the_file_and_the_missing(
        tmp_path: Path) -> None:
    import struct

    from pymavlink.dialects.v20 import common as mav

    from sav_offboard.sysid.series import SeriesError, load_series

    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "heartbeats.tlog"
    with open(path, "wb") as f:
        for i in range(200):
            msg = mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + i * 10_000) + msg.pack(enc))
    with pytest.raises(SeriesError,
                       match=r"heartbeats\.tlog: needs ATTITUDE and LOCAL_POSITION_NED"):
        load_series(path)
    with pytest.raises(SeriesError, match="not a flight directory"):
        load_series(tmp_path)
