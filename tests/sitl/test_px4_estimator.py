"""The EKF2-like estimate: readiness, boot origin, external-vision fusion per EKF2_EV_CTRL."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.common.estimator import Estimator, VisionSample
from sitl.common.fmath import q_from_euler, q_yaw
from sitl.common.sensors import ImuSample
from sitl.px4.ekf2 import configure_ekf2, px4_estimator_config
from sitl.px4.params import ParamTable

LEVEL = (1.0, 0.0, 0.0, 0.0)
IMU = ImuSample(0.0, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0))


def run(est: Estimator, t0: float, t1: float, p=(0.0, 0.0, 0.0), q=LEVEL, vision=None,
        ev_period: float = 0.02) -> float:
    t = t0
    next_ev = t0
    while t < t1 - 1e-9:
        if vision is not None and t >= next_ev:
            est.on_vision(vision(t))
            next_ev += ev_period
        est.update(t, 0.004, p, (0.0, 0.0, 0.0), q, IMU, (0.0, 0.0, 0.0))
        t += 0.004
    return t


def make(ev_ctrl: int = 0, hgt_ref: int = 1, gps: bool = True, origin=(0.0, 0.0, 0.0),
         seed: int = 7) -> Estimator:
    p = ParamTable()
    p.set("EKF2_EV_CTRL", ev_ctrl)
    p.set("EKF2_HGT_REF", hgt_ref)
    if not gps:
        p.set("EKF2_GPS_CTRL", 0)
    est = Estimator(np.random.default_rng(seed), origin_ned=origin)
    configure_ekf2(est, p)
    return est


def test_ready_after_about_3_s() -> None:
    est = make()
    run(est, 0.0, 2.9)
    assert est.attitude_valid and not est.xy_valid
    run(est, 2.9, 3.1)
    assert est.xy_valid and est.z_valid


def test_local_origin_is_the_boot_position_and_error_is_small() -> None:
    est = make(origin=(2.0, -1.0, 0.0))
    run(est, 0.0, 6.0, p=(2.0, -1.0, 0.0))
    assert est.p_ned[0] == pytest.approx(0.0, abs=0.2)
    assert est.p_ned[1] == pytest.approx(0.0, abs=0.2)
    assert est.p_ned[2] == pytest.approx(0.0, abs=0.2)


def test_without_gps_or_vision_there_is_no_horizontal_position() -> None:
    est = make(gps=False)
    run(est, 0.0, 5.0)
    assert not est.xy_valid and est.z_valid


def test_vision_is_ignored_while_ev_ctrl_is_zero() -> None:
    est = make(ev_ctrl=0, origin=(0.0, 0.0, 0.0))
    run(est, 0.0, 5.0, vision=lambda t: VisionSample(t, (3.0, 4.0, -1.0), LEVEL, None))
    assert est.p_ned[0] == pytest.approx(0.0, abs=0.2)


def test_fused_vision_position_becomes_the_local_frame() -> None:
    # Vision says the vehicle is 3 m north, 4 m east, 1 m up of where the truth is.
    est = make(ev_ctrl=0b11, hgt_ref=3, gps=False)
    run(est, 0.0, 5.0, vision=lambda t: VisionSample(t, (3.0, 4.0, -1.0), LEVEL, None))
    assert est.p_ned == pytest.approx((3.0, 4.0, -1.0), abs=0.02)
    assert est.xy_valid and est.ev_fusing[:2] == (True, True)
    assert est.reset_counter >= 1


def test_fusion_stops_after_the_vision_timeout() -> None:
    est = make(ev_ctrl=0b1, gps=False)
    run(est, 0.0, 4.0, vision=lambda t: VisionSample(t, (1.0, 1.0, 0.0), LEVEL, None))
    assert est.xy_valid
    run(est, 4.0, 5.2)
    assert not est.ev_fusing[0] and not est.xy_valid


def test_vision_yaw_is_fused_with_bit_3_only() -> None:
    q_ev = q_from_euler(0.0, 0.0, math.radians(30))
    est = make(ev_ctrl=0b1000)
    run(est, 0.0, 4.0, vision=lambda t: VisionSample(t, None, q_ev, None))
    assert q_yaw(est.q_ned_frd) == pytest.approx(math.radians(30), abs=math.radians(1))
    est = make(ev_ctrl=0b0011)
    run(est, 0.0, 4.0, vision=lambda t: VisionSample(t, (0.0, 0.0, 0.0), q_ev, None))
    assert abs(q_yaw(est.q_ned_frd)) < math.radians(3)


def test_vision_velocity_with_bit_2() -> None:
    est = make(ev_ctrl=0b100)
    run(est, 0.0, 4.0, vision=lambda t: VisionSample(t, None, None, (0.5, 0.0, 0.0)))
    assert est.v_ned[0] == pytest.approx(0.5, abs=0.05)


def test_same_seed_same_estimate() -> None:
    a, b = make(seed=3), make(seed=3)
    run(a, 0.0, 2.0)
    run(b, 0.0, 2.0)
    assert a.p_ned == b.p_ned and a.q_ned_frd == b.q_ned_frd


def _seen(seed: int) -> Estimator:
    """An estimate with the errors EKF2 showed on SIH, vision fused."""
    p = ParamTable()
    p.set("EKF2_EV_CTRL", 15)
    p.set("EKF2_HGT_REF", 3)
    rng = np.random.default_rng(seed)
    est = Estimator(rng, px4_estimator_config(), error_rng=np.random.default_rng(seed + 100))
    configure_ekf2(est, p)
    return est


def _tilt_deg(q: tuple[float, float, float, float]) -> float:
    return math.degrees(2.0 * math.asin(min(1.0, math.hypot(q[1], q[2]))))


def test_the_seen_tilt_error_is_1_to_2_degrees_in_a_seeded_direction() -> None:
    tilts, directions = [], []
    for seed in range(12):
        est = _seen(seed)
        run(est, 0.0, 4.0)
        tilts.append(_tilt_deg(est.q_ned_frd))
        directions.append(math.atan2(est.q_ned_frd[2], est.q_ned_frd[1]))
        run(est, 4.0, 34.0)  # slowly varying: half a minute later it is still there
        assert abs(_tilt_deg(est.q_ned_frd) - tilts[-1]) < 0.5
    assert min(tilts) > 0.9 and max(tilts) < 2.3
    assert np.ptp(directions) > 2.0  # not one direction for every seed
    again = _seen(3)
    run(again, 0.0, 4.0)
    assert _tilt_deg(again.q_ned_frd) == tilts[3]


def _speeds(est: Estimator, t0: float, t1: float, on_ground: bool) -> list[float]:
    out, t = [], t0
    while t < t1 - 1e-9:
        est.update(t, 0.004, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), LEVEL, IMU, (0.0, 0.0, 0.0),
                   on_ground)
        out.append(math.sqrt(sum(v * v for v in est.v_ned)))
        t += 0.004
    return out


def test_the_velocity_is_as_noisy_on_the_ground_as_ekf2s_and_quiet_in_the_air() -> None:
    est = _seen(5)
    ground = np.array(_speeds(est, 0.0, 120.0, on_ground=True))
    # PX4 on SIH, standing still: 3-D speed p50 0.10-0.12 m/s, p90 0.16-0.27 m/s
    assert 0.09 < np.percentile(ground, 50) < 0.13
    assert 0.15 < np.percentile(ground, 90) < 0.27
    air = np.array(_speeds(est, 120.0, 130.0, on_ground=False))
    assert np.percentile(air[250:], 99) < 0.05  # gone a second after lift-off


def test_without_the_seen_errors_the_estimate_is_what_it_was() -> None:
    plain = Estimator(np.random.default_rng(9))
    with_rng = Estimator(np.random.default_rng(9), error_rng=np.random.default_rng(1))
    for est in (plain, with_rng):
        _speeds(est, 0.0, 5.0, on_ground=True)
    assert plain.q_ned_frd == with_rng.q_ned_frd and plain.v_ned == with_rng.v_ned
    assert _tilt_deg(plain.q_ned_frd) < 0.6
    with pytest.raises(ValueError, match="error_rng"):
        Estimator(np.random.default_rng(9), px4_estimator_config())
