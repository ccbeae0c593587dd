"""The land detector: PX4's thresholds and its three confirmed stages."""

from __future__ import annotations

from sitl.px4.land_detector import LandDetector

STILL = (0.0, 0.0, 0.0)


def run(det: LandDetector, thrust: float, t0: float, t1: float, climb_ctl: bool = False,
        v=STILL) -> float | None:
    """Time the detector first says landed, or None."""
    t = t0
    while t <= t1 + 1e-9:
        if det.update(t, True, thrust, v, STILL, climb_ctl).landed:
            return t
        t += 0.004
    return None


def airborne(det: LandDetector, t: float) -> None:
    det.reset_landed(0.0)
    assert not det.update(t, True, 0.5, (0.0, 0.0, -0.8), STILL, False).landed


def test_thrust_005_lands_in_about_3_s() -> None:
    det = LandDetector()
    airborne(det, 1.0)
    t = run(det, 0.05, 1.004, 10.0)
    assert t is not None
    assert 2.9 <= t - 1.0 <= 3.1


def test_thrust_01_is_never_landed_in_attitude_mode() -> None:
    det = LandDetector()
    airborne(det, 1.0)
    assert run(det, 0.1, 1.004, 20.0) is None


def test_climb_rate_control_uses_the_hover_based_threshold() -> None:
    det = LandDetector()
    airborne(det, 1.0)
    assert run(det, 0.15, 1.004, 10.0, climb_ctl=True) is not None


def test_moving_is_not_landed() -> None:
    det = LandDetector()
    airborne(det, 1.0)
    assert run(det, 0.05, 1.004, 10.0, v=(0.0, 0.0, 0.5)) is None


def test_take_off_is_detected_at_once_and_disarmed_is_landed() -> None:
    det = LandDetector()
    det.reset_landed(0.0)
    assert det.update(0.004, True, 0.05, STILL, STILL, False).landed
    assert not det.update(0.008, True, 0.3, STILL, STILL, False).landed
    assert det.update(0.012, False, 0.3, STILL, STILL, False).landed
