"""The mocap gate's innovation check against the IMU's prediction, on fake time: a clean
flight with a biased, noisy accelerometer is taken whole; a jump, a drift and a frozen
pose of a moving vehicle are rejected as innovations and the truth is taken again after
them; without a fresh IMU the gate is the jump check alone."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sav_offboard.frames import GRAVITY_M_S2
from sav_offboard.links.mocap_gate import SETTLE_S, GateLimits, MocapGate, Verdict
from sav_offboard.links.mocap_inertial import (
    InertialLimits,
    InertialPrediction,
    accel_ned_m_s2,
)

BRIDGE = (1, 197)
Q = np.array([1.0, 0.0, 0.0, 0.0])
PERIOD_S = 1 / 120
T0_S = 10.0


def _truth(t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle swinging 0.6 m north-south at 0.5 rad/s and climbing 0.5 m over 4 s
    from T0_S + 4 s: position (3,) m and acceleration (3,) m/s^2, NED."""
    w = 0.5
    p = np.array([0.6 * math.sin(w * t_s), 0.0, -1.0])
    a = np.array([-0.6 * w * w * math.sin(w * t_s), 0.0, 0.0])
    tc = t_s - T0_S - 4.0
    if 0.0 < tc < 4.0:  # a smooth climb: d = -0.5 (tc/4 - sin(2 pi tc/4) / 2 pi)
        k = 2 * math.pi / 4.0
        p[2] -= 0.5 * (tc / 4.0 - math.sin(k * tc) / (2 * math.pi))
        a[2] -= 0.5 * (k * math.sin(k * tc) / (2 * math.pi)) * k
    elif tc >= 4.0:
        p[2] -= 0.5
    return p, a


Offset = Callable[[float, np.ndarray], np.ndarray]


def _fly(gate: MocapGate, t_end_s: float, fault: Offset | None = None,
         imu: bool = True) -> dict[float, Verdict]:  # fmt: skip
    """Poses of ``_truth`` at 120 Hz (0.5 mm noise) from T0_S to t_end_s, the IMU's
    acceleration with a 0.05 m/s^2 bias and 0.35 m/s^2 of noise; ``fault(t, p)``
    replaces the reported position. The verdict at each time."""
    rng = np.random.default_rng(5)
    bias = np.array([0.05, -0.03, 0.05])
    out = {}
    n = round((t_end_s - T0_S) / PERIOD_S)
    for i in range(n):
        t_s = T0_S + i * PERIOD_S
        p, a = _truth(t_s)
        z = p + rng.normal(0.0, 0.0005, 3)
        if fault is not None:
            z = fault(t_s, z)
        a_imu = a + bias + rng.normal(0.0, 0.35, 3)
        a_frd = a_imu - np.array([0.0, 0.0, GRAVITY_M_S2])  # level: specific force
        if imu:
            gate.observe_imu(t_s - 0.001, accel_ned_m_s2(a_frd, Q))
        out[t_s] = gate.judge(BRIDGE, z, Q, t_s + 100.0, t_s)
    return out


def _rejected_in(verdicts: dict[float, Verdict], a_s: float, b_s: float) -> list[Verdict]:
    return [v for t, v in verdicts.items() if a_s <= t < b_s and v is not Verdict.ACCEPTED]


def test_accel_ned_of_a_level_vehicle_at_rest_is_zero() -> None:
    a = accel_ned_m_s2(np.array([0.0, 0.0, -GRAVITY_M_S2]), Q)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)
    # nose up 90 degrees the body's -z (the thrust) points south: hover thrust then
    # accelerates south at g, and gravity pulls down
    q_pitch = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
    a = accel_ned_m_s2(np.array([0.0, 0.0, -GRAVITY_M_S2]), q_pitch)
    np.testing.assert_allclose(a, [-GRAVITY_M_S2, 0.0, GRAVITY_M_S2], atol=1e-9)


def test_a_clean_flight_with_a_biased_noisy_imu_is_taken_whole() -> None:
    gate = MocapGate()
    verdicts = _fly(gate, T0_S + 30.0)
    assert gate.rejected == 0, gate.counts
    assert len(verdicts) == gate.counts[Verdict.ACCEPTED]
    assert gate.max_innovation_m < 0.03


def test_a_jump_is_rejected_for_its_three_seconds_and_the_truth_taken_after() -> None:
    def jump(t_s: float, z: np.ndarray) -> np.ndarray:
        return z + (np.array([0.5, 0.0, 0.0]) if 20.0 <= t_s < 23.0 else 0.0)

    gate = MocapGate()
    verdicts = _fly(gate, 26.0, jump)
    assert _rejected_in(verdicts, 10.0, 20.0) == []
    during = [v for t, v in verdicts.items() if 20.0 <= t < 23.0]
    assert set(during) == {Verdict.INNOVATION, Verdict.JUMP}
    assert _rejected_in(verdicts, 23.1, 26.0) == []  # the truth again


def test_the_same_jump_without_the_imu_is_taken_once_the_speed_limit_allows() -> None:
    def jump(t_s: float, z: np.ndarray) -> np.ndarray:
        return z + (np.array([0.5, 0.0, 0.0]) if 20.0 <= t_s < 23.0 else 0.0)

    gate = MocapGate()
    verdicts = _fly(gate, 23.0, jump, imu=False)
    rejected = _rejected_in(verdicts, 20.0, 23.0)
    assert set(rejected) == {Verdict.JUMP} and len(rejected) < 10  # about 45 ms


def test_a_drift_of_0_2_m_s_is_rejected_before_it_is_10_cm_off() -> None:
    def drift(t_s: float, z: np.ndarray) -> np.ndarray:
        return z + (np.array([0.2 * (t_s - 20.0), 0.0, 0.0]) if 20.0 <= t_s < 23.0 else 0.0)

    gate = MocapGate()
    verdicts = _fly(gate, 26.0, drift)
    first = min(t for t, v in verdicts.items() if v is not Verdict.ACCEPTED)
    assert 20.0 < first < 20.5, first  # 0.2 m/s x 0.5 s: 10 cm
    assert set(_rejected_in(verdicts, first, 23.0)) == {Verdict.INNOVATION}
    assert all(v is not Verdict.ACCEPTED for t, v in verdicts.items() if first <= t < 23.0)
    assert _rejected_in(verdicts, 23.5, 26.0) == []


def test_a_stuck_tracker_that_adds_noise_is_rejected_though_never_bit_identical() -> None:
    t_stuck_s = 8 * math.pi  # the swing at its fastest, 0.3 m/s north
    stuck: list[np.ndarray] = []
    rng = np.random.default_rng(9)

    def freeze(t_s: float, z: np.ndarray) -> np.ndarray:
        if t_stuck_s <= t_s < t_stuck_s + 3.0:  # the last pose, noise added afresh
            if not stuck:
                stuck.append(z)
            return stuck[0] + rng.normal(0.0, 0.0005, 3)
        return z

    gate = MocapGate()
    verdicts = _fly(gate, t_stuck_s + 3.0, freeze)
    first = min(t for t, v in verdicts.items() if v is not Verdict.ACCEPTED)
    assert t_stuck_s < first < t_stuck_s + 0.3, first - t_stuck_s
    assert set(_rejected_in(verdicts, first, t_stuck_s + 3.0)) == {Verdict.INNOVATION}
    assert gate.counts[Verdict.FROZEN] == 0


def test_the_prediction_is_not_judged_while_it_settles_after_a_start() -> None:
    gate = MocapGate(GateLimits(frozen_count=0))
    p, _ = _truth(T0_S)
    off_10_cm = p + np.array([0.1, 0.0, 0.0])

    def judge(t_s: float, z: np.ndarray) -> Verdict:
        gate.observe_imu(t_s - 0.001, np.zeros(3))  # at rest
        return gate.judge(BRIDGE, z, Q, 100.0 + t_s - T0_S, t_s)

    assert judge(T0_S, p) is Verdict.ACCEPTED
    assert judge(T0_S + 0.05, p) is Verdict.ACCEPTED
    assert judge(T0_S + 0.1, off_10_cm) is Verdict.ACCEPTED  # settling: not judged
    n = round(SETTLE_S / 0.05)
    for i in range(n):
        assert judge(T0_S + 0.15 + 0.05 * i, p) is Verdict.ACCEPTED
    assert judge(T0_S + 0.15 + 0.05 * n, off_10_cm) is Verdict.INNOVATION


def test_without_a_fresh_imu_sample_the_innovation_is_not_judged() -> None:
    gate = MocapGate(GateLimits(frozen_count=0))
    p, _ = _truth(T0_S)
    for i in range(int(SETTLE_S * 120) + 10):
        t_s = T0_S + i * PERIOD_S
        gate.observe_imu(t_s, np.zeros(3))
        assert gate.judge(BRIDGE, p, Q, 100.0 + t_s, t_s) is Verdict.ACCEPTED
    t_s += 0.2  # the IMU silent for 0.2 s: a pose 50 cm off is judged by the speed alone
    assert gate.judge(BRIDGE, p + np.array([0.5, 0, 0]), Q, 100.0 + t_s, t_s) is \
        Verdict.ACCEPTED


def test_the_gate_widens_with_the_time_since_the_last_pose_taken() -> None:
    pred = InertialPrediction(InertialLimits(gate_m=0.05, walk_m_s1_5=0.06))
    pred.start(np.zeros(3), 0.0)
    assert pred.allowed_m(0.0) == 0.05
    assert math.isclose(pred.allowed_m(4.0), 0.05 + 0.06 * 8.0)


def test_a_constant_acceleration_is_integrated_exactly() -> None:
    pred = InertialPrediction(InertialLimits())
    pred.start(np.zeros(3), 0.0, v_ned_m_s=np.array([1.0, 0.0, 0.0]))
    for k in range(1, 101):
        pred.propagate(k * 0.01, np.array([0.0, 0.0, -2.0]))
    np.testing.assert_allclose(pred.p_ned_m, [1.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(pred.v_ned_m_s, [1.0, 0.0, -2.0], atol=1e-12)
