"""The stuck controller: a command that contradicts the reference, found once per episode."""

from __future__ import annotations

from sav_offboard.core.stuck import HOLD_S, StuckDetector


def run(det: StuckDetector, seconds: float, below_m: float, climb_m_s: float,
        thrust: float, t0: float = 0.0) -> list[float]:
    fired = []
    n = round(seconds / 0.01)
    for k in range(n):
        t = t0 + k * 0.01
        if det.step(t, below_m, climb_m_s, thrust):
            fired.append(t)
    return fired


def test_zero_thrust_a_metre_below_the_reference_is_found_once() -> None:
    det = StuckDetector()
    fired = run(det, 2.0, below_m=1.0, climb_m_s=0.0, thrust=0.0)
    assert len(fired) == 1 and abs(fired[0] - HOLD_S) < 0.011
    assert det.episodes == 1


def test_a_new_episode_after_a_sane_command() -> None:
    det = StuckDetector()
    run(det, 1.0, 1.0, 0.0, 0.0)
    run(det, 0.5, 1.0, 0.0, 9.8, t0=1.0)  # thrust back: the episode ends
    assert len(run(det, 1.0, 1.0, 0.0, 0.0, t0=1.5)) == 1
    assert det.episodes == 2


def test_a_descent_to_the_reference_or_a_climb_is_not_stuck() -> None:
    det = StuckDetector()
    assert run(det, 2.0, below_m=-1.0, climb_m_s=-0.5, thrust=2.0) == []  # above: descending
    assert run(det, 2.0, below_m=1.0, climb_m_s=0.8, thrust=2.0) == []  # coasting up to it
    assert run(det, 2.0, below_m=1.0, climb_m_s=0.0, thrust=9.0) == []  # thrusting
    assert run(det, 2.0, below_m=0.1, climb_m_s=0.0, thrust=0.0) == []  # close enough


def test_a_short_dip_in_thrust_is_not_stuck() -> None:
    det = StuckDetector()
    assert run(det, HOLD_S * 0.5, 1.0, 0.0, 0.0) == []
    det.clear()
    assert run(det, HOLD_S * 0.5, 1.0, 0.0, 0.0, t0=1.0) == []
