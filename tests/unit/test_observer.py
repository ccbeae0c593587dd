"""EKF disturbance observer: convergence, dropouts, poisoned inputs, covariance, model."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sav_offboard.config.control import ObserverConfig
from sav_offboard.control.observer import (
    DisturbanceObserver,
    Measurement,
    ObserverEstimate,
    RejectReason,
    dynamics,
    jacobian,
    measurement,
    rk4_step,
    transition,
)
from sav_offboard.control.pid import attitude_from_thrust
from sav_offboard.errors import ObserverError
from sav_offboard.frames import GRAVITY_M_S2, euler_to_quat, quat_to_rotmat

G = GRAVITY_M_S2
DT = 0.01
HOVER = ObserverConfig().hover_thrust_norm
SIGMA_P_M = 5e-4  # mocap
SIGMA_V_M_S = 0.01  # FCU velocity
SIGMA_A_M_S2 = 0.1  # IMU specific force (the paper: "quite noisy")


@dataclasses.dataclass
class Flight:
    """Inputs the observer would see, and the truth behind them, per step."""

    t_s: np.ndarray
    q: list[np.ndarray]
    thrust_norm: np.ndarray
    z: list[Measurement]
    d_frd: np.ndarray  # truth (n, 3)
    p_ned: np.ndarray  # truth (n, 3)


def simulate(
    rng: np.random.Generator,
    duration_s: float,
    d_frd_of_t: Callable[[float], np.ndarray],
    drop: tuple[float, float, float] = (0.0, 0.0, 0.0),
    drag_frd_1_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Flight:
    """A point mass held near the origin by a crude PD (that ignores d), yawing slowly.

    The truth obeys the observer's own physics: world acceleration
    R (0, 0, -t_m) + R d_frd + g, IMU = (0, 0, -t_m) + d_frd. ``drop`` gives the chance
    that mocap, velocity and IMU samples are missing at a step. ``drag_frd_1_s`` adds
    linear drag -K R^T v (1/s per FRD axis) to the specific force, beside d_frd.
    """
    n = round(duration_s / DT)
    p = np.array([0.0, 0.0, -1.0])
    v = np.zeros(3)
    out_q, out_thr, out_z, out_d, out_p = [], [], [], [], []
    for k in range(n):
        t = k * DT
        d = np.asarray(d_frd_of_t(t), dtype=float)
        a_des = (
            -1.0 * (p - np.array([0.0, 0.0, -1.0]))
            - 1.5 * v
            + np.array([0.3 * math.sin(0.7 * t), 0.3 * math.cos(0.5 * t), 0.2 * math.sin(1.1 * t)])
        )
        thrust_vec = a_des - G * np.array([0.0, 0.0, 1.0])
        yaw = 0.4 * math.sin(0.2 * t)
        roll, pitch = attitude_from_thrust(thrust_vec, yaw)
        q = euler_to_quat(roll, pitch, yaw)
        r = quat_to_rotmat(q)
        thrust_norm = float(np.clip(np.linalg.norm(thrust_vec) / G * HOVER, 0.0, 1.0))
        t_m = thrust_norm / HOVER * G
        f_frd = np.array([0.0, 0.0, -t_m]) + d - np.asarray(drag_frd_1_s) * (r.T @ v)
        a = r @ f_frd + np.array([0.0, 0.0, G])
        p = p + v * DT + 0.5 * a * DT * DT
        v = v + a * DT
        z = Measurement(
            p_ned=None if rng.random() < drop[0] else p + rng.normal(0, SIGMA_P_M, 3),
            v_ned=None if rng.random() < drop[1] else v + rng.normal(0, SIGMA_V_M_S, 3),
            a_frd=None if rng.random() < drop[2] else f_frd + rng.normal(0, SIGMA_A_M_S2, 3),
        )
        out_q.append(q)
        out_thr.append(thrust_norm)
        out_z.append(z)
        out_d.append(d)
        out_p.append(p.copy())
    return Flight(
        np.arange(1, n + 1) * DT, out_q, np.array(out_thr), out_z, np.array(out_d), np.array(out_p)
    )


def run(
    flight: Flight,
    obs: DisturbanceObserver | None = None,
    z_override: dict[int, Measurement] | None = None,
) -> list[ObserverEstimate]:
    obs = obs or DisturbanceObserver()
    obs.reset(np.array([0.0, 0.0, -1.0]), np.zeros(3))
    z_override = z_override or {}
    return [
        obs.step(DT, q, thr, z_override.get(k, z))
        for k, (q, thr, z) in enumerate(zip(flight.q, flight.thrust_norm, flight.z, strict=True))
    ]


def d_err(flight: Flight, est: list[ObserverEstimate]) -> np.ndarray:
    return np.array([e.d_frd for e in est]) - flight.d_frd


D_CONST = np.array([0.3, -0.2, 0.9])


@pytest.mark.parametrize("d0_var", [1.0, 1e-7])
def test_converges_to_a_constant_disturbance_within_2_s(d0_var):
    # d0_var 1e-7: a filter already sure that d = 0 must move at its steady-state pace
    flight = simulate(np.random.default_rng(1), 10.0, lambda t: D_CONST)
    est = run(flight, DisturbanceObserver(ObserverConfig(d0_var_m2_s4=d0_var)))
    err = d_err(flight, est)
    if d0_var < 1e-3:
        assert np.abs(err[flight.t_s <= 0.3]).max() > 0.15  # it does start from zero...
    assert np.abs(err[flight.t_s >= 2.0]).max() < 0.1  # ...and is there within 2 s
    assert np.abs(err[flight.t_s >= 5.0].mean(axis=0)).max() < 0.02  # unbiased
    # the world-frame output is the same disturbance rotated
    for k in range(300, len(est), 97):
        r = quat_to_rotmat(flight.q[k])
        assert est[k].d_ned == pytest.approx(r @ est[k].d_frd, abs=1e-12)
        assert est[k].d_ned == pytest.approx(r @ D_CONST, abs=0.1)


def test_reads_zero_without_a_disturbance():
    flight = simulate(np.random.default_rng(2), 10.0, lambda t: np.zeros(3))
    est = run(flight)
    d = np.array([e.d_ned for e in est])
    # bound: IMU noise 0.1 m/s^2 through a gain of a few percent, plus margin
    assert np.abs(d[flight.t_s >= 1.0]).max() < 0.08
    assert np.std(d[flight.t_s >= 1.0], axis=0).max() < 0.03


def test_follows_a_grasp_step_with_the_right_sign():
    # a 161 g container taken by a 1.002 kg vehicle at t = 5 s (paper: about 1 m/s^2)
    m, dm = 1.002, 0.161
    d_z = G * dm / (m + dm)

    def d_of_t(t: float) -> np.ndarray:
        return np.array([0.0, 0.0, d_z if t >= 5.0 else 0.0])

    flight = simulate(np.random.default_rng(3), 10.0, d_of_t)
    est = run(flight)
    dz = np.array([e.d_frd[2] for e in est])
    t = flight.t_s
    assert np.abs(dz[(t > 2.0) & (t < 5.0)]).max() < 0.08  # nothing before the grasp
    assert dz[(t > 5.0) & (t < 5.05)].max() < 0.5 * d_z  # not instantaneous: filtered
    assert np.abs(dz[t >= 6.5] - d_z).max() < 0.1  # positive (down) and the right size
    assert np.all(np.abs(np.array([e.d_frd[:2] for e in est])[t > 2.0]) < 0.08)


def test_extra_mass_at_level_hover_reads_positive_down():
    # the IMU of a vehicle that is heavier than believed, at hover thrust, level
    m, dm = 1.002, 0.257
    obs = DisturbanceObserver()
    obs.reset(np.zeros(3), np.zeros(3))
    rng = np.random.default_rng(4)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    p, v = np.zeros(3), np.zeros(3)
    a_z = G * dm / (m + dm)
    for _ in range(300):
        p = p + v * DT + 0.5 * a_z * DT * DT * np.array([0, 0, 1.0])
        v = v + np.array([0, 0, a_z * DT])
        z = Measurement(p, v, np.array([0, 0, -G * m / (m + dm)]) + rng.normal(0, 0.1, 3))
        est = obs.step(DT, q, HOVER, z)
    assert est.d_frd[2] == pytest.approx(G * dm / (m + dm), abs=0.05)
    assert est.d_ned[2] == pytest.approx(G * dm / (m + dm), abs=0.05)


@pytest.mark.parametrize(
    "drop", [(0.3, 0.0, 0.0), (0.0, 0.3, 0.0), (0.0, 0.0, 0.3), (0.3, 0.3, 0.3)]
)
def test_still_converges_with_missing_measurements(drop):
    flight = simulate(np.random.default_rng(5), 8.0, lambda t: D_CONST, drop=drop)
    # and a complete mocap outage of one second
    for k in range(300, 400):
        flight.z[k] = dataclasses.replace(flight.z[k], p_ned=None)
    est = run(flight)
    err = d_err(flight, est)
    assert np.abs(err[flight.t_s >= 2.0]).max() < 0.12
    p_err = np.array([e.p_ned for e in est]) - flight.p_ned
    assert np.abs(p_err).max() < 0.02  # the outage is bridged by the prediction


def test_converges_from_the_imu_alone_and_without_it():
    # IMU only: d is measured directly
    flight = simulate(np.random.default_rng(6), 6.0, lambda t: D_CONST, drop=(1.0, 1.0, 0.0))
    assert np.abs(d_err(flight, run(flight))[flight.t_s >= 2.0]).max() < 0.1
    # no IMU: d is seen only through the velocity it produces (slower with the paper's Q)
    flight = simulate(np.random.default_rng(6), 20.0, lambda t: D_CONST, drop=(0.0, 0.0, 1.0))
    err = d_err(flight, run(flight))
    assert np.abs(err[0]).max() > 0.5
    assert np.abs(err[flight.t_s >= 15.0]).max() < 0.25


def test_poisoned_inputs_are_rejected_counted_and_harmless():
    rng = np.random.default_rng(7)
    flight = simulate(rng, 8.0, lambda t: D_CONST)
    clean = run(flight)
    poisons = [math.nan, math.inf, -math.inf, 1e9]
    blocks = {
        "p_ned": (RejectReason.POSITION_INVALID, RejectReason.POSITION_OUT_OF_RANGE),
        "v_ned": (RejectReason.VELOCITY_INVALID, RejectReason.VELOCITY_OUT_OF_RANGE),
        "a_frd": (RejectReason.ACCEL_INVALID, RejectReason.ACCEL_OUT_OF_RANGE),
    }
    expected = dict.fromkeys(RejectReason, 0)
    overrides: dict[int, Measurement] = {}
    for k in rng.choice(np.arange(100, len(flight.z)), size=120, replace=False):
        name = str(rng.choice(list(blocks)))
        bad = float(rng.choice(poisons))
        vec = np.array(getattr(flight.z[k], name), dtype=float)
        vec[int(rng.integers(3))] = bad
        overrides[int(k)] = dataclasses.replace(flight.z[k], **{name: vec})
        expected[blocks[name][1] if math.isfinite(bad) else blocks[name][0]] += 1
    # malformed blocks count as invalid too
    overrides[50] = dataclasses.replace(flight.z[50], p_ned=np.zeros(2))
    overrides[51] = dataclasses.replace(flight.z[51], a_frd="garbage")
    expected[RejectReason.POSITION_INVALID] += 1
    expected[RejectReason.ACCEL_INVALID] += 1

    obs = DisturbanceObserver()
    est = run(flight, obs, overrides)
    assert obs.rejection_counts == expected
    for k, e in enumerate(est):
        assert len(e.rejected) == (1 if k in overrides else 0)
        assert all(
            np.all(np.isfinite(a)) for a in (e.p_ned, e.v_ned, e.d_frd, e.d_ned, e.covariance_diag)
        )
    d_poisoned = np.array([e.d_frd for e in est])
    d_clean = np.array([e.d_frd for e in clean])
    assert np.abs(d_poisoned - d_clean).max() < 0.05
    assert np.abs(d_err(flight, est)[flight.t_s >= 2.0]).max() < 0.1


def test_bad_attitude_thrust_and_time_step_are_rejected():
    flight = simulate(np.random.default_rng(8), 4.0, lambda t: D_CONST)
    obs = DisturbanceObserver()
    obs.reset(np.array([0.0, 0.0, -1.0]), np.zeros(3))
    cases = {
        100: dict(q=np.array([math.nan, 0, 0, 0])),
        101: dict(q=np.array([2.0, 0, 0, 0])),  # not a unit quaternion
        102: dict(q=np.zeros(3)),  # malformed
        110: dict(thr=math.nan),
        111: dict(thr=1.5),
        112: dict(thr=-0.2),
        120: dict(dt=math.nan),
        121: dict(dt=-0.01),
        122: dict(dt=0.0),
    }
    got: dict[int, tuple[RejectReason, ...]] = {}
    for k, (q, thr, z) in enumerate(zip(flight.q, flight.thrust_norm, flight.z, strict=True)):
        c = cases.get(k, {})
        est = obs.step(c.get("dt", DT), c.get("q", q), c.get("thr", thr), z)
        got[k] = est.rejected
        assert np.all(np.isfinite(est.d_ned))
    for k in (100, 101, 102):
        assert got[k] == (RejectReason.BAD_ATTITUDE,)
    for k in (110, 111, 112):
        assert got[k] == (RejectReason.BAD_THRUST,)
    for k in (120, 121, 122):
        assert got[k] == (RejectReason.BAD_DT,)
    counts = obs.rejection_counts
    assert counts[RejectReason.BAD_ATTITUDE] == 3
    assert counts[RejectReason.BAD_THRUST] == 3
    assert counts[RejectReason.BAD_DT] == 3
    assert est.d_frd == pytest.approx(D_CONST, abs=0.1)


def test_long_step_is_cut_and_counted():
    cfg = ObserverConfig(max_dt_s=0.05)
    obs = DisturbanceObserver(cfg)
    obs.reset([0.0, 0.0, -1.0], [1.0, 0.5, 0.0], d_frd=[0.1, 0.2, 0.3])
    x0 = obs.state
    q = euler_to_quat(0.1, -0.2, 0.3)
    est = obs.step(2.0, q, 0.35, Measurement())
    assert est.rejected == (RejectReason.LONG_DT,)
    expected = rk4_step(x0, 0.05, quat_to_rotmat(q), 0.35 / HOVER * G)
    assert obs.state == pytest.approx(expected, abs=1e-12)


def test_prediction_is_rk4_of_the_model():
    obs = DisturbanceObserver()
    obs.reset([1.0, 2.0, -1.0], [0.5, -0.3, 0.2], d_frd=[0.4, -0.1, 0.7])
    rng = np.random.default_rng(9)
    for _ in range(20):
        q = euler_to_quat(*rng.uniform(-0.5, 0.5, 3))
        thr = float(rng.uniform(0.2, 0.5))
        dt = float(rng.uniform(0.002, 0.05))
        x0 = obs.state
        obs.step(dt, q, thr, Measurement())
        r = quat_to_rotmat(q)
        assert obs.state == pytest.approx(rk4_step(x0, dt, r, thr / HOVER * G), abs=1e-12)


def test_rk4_is_exact_for_held_inputs():
    rng = np.random.default_rng(10)
    x = rng.normal(size=9)
    r = quat_to_rotmat(euler_to_quat(0.3, -0.2, 1.0))
    t_m, dt = 9.0, 0.05
    a = r @ (x[6:9] - np.array([0, 0, t_m])) + np.array([0, 0, G])
    exact = np.concatenate([x[0:3] + x[3:6] * dt + 0.5 * a * dt * dt, x[3:6] + a * dt, x[6:9]])
    assert rk4_step(x, dt, r, t_m) == pytest.approx(exact, abs=1e-13)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(11)
    r = quat_to_rotmat(euler_to_quat(0.4, -0.3, 2.0))
    t_m, dt, eps = 10.3, 0.01, 1e-6
    for _ in range(5):
        x = rng.normal(size=9)
        fd_f = np.empty((9, 9))
        fd_phi = np.empty((9, 9))
        for j in range(9):
            e = np.zeros(9)
            e[j] = eps
            fd_f[:, j] = (dynamics(x + e, r, t_m) - dynamics(x - e, r, t_m)) / (2 * eps)
            fd_phi[:, j] = (rk4_step(x + e, dt, r, t_m) - rk4_step(x - e, dt, r, t_m)) / (2 * eps)
        assert jacobian(r) == pytest.approx(fd_f, abs=1e-7)
        assert transition(r, dt) == pytest.approx(fd_phi, abs=1e-7)
        assert transition(r, dt) == pytest.approx(
            np.eye(9) + jacobian(r) * dt + jacobian(r) @ jacobian(r) * dt * dt / 2, abs=1e-15
        )
    # the measurement model: H = I and h_a = (0, 0, -t_m) + d
    x = rng.normal(size=9)
    h = measurement(x, t_m)
    assert h[8] == pytest.approx(x[8] - t_m)
    for j in range(9):
        e = np.zeros(9)
        e[j] = eps
        assert (measurement(x + e, t_m) - measurement(x - e, t_m)) / (2 * eps) == pytest.approx(
            np.eye(9)[:, j], abs=1e-8
        )


def _textbook_update(x, p, z_rows, resid, r_diag):
    """Plain EKF update with an explicit H, for comparison."""
    h = np.eye(9)[z_rows]
    s = h @ p @ h.T + np.diag(r_diag[z_rows])
    k = p @ h.T @ np.linalg.inv(s)
    a = np.eye(9) - k @ h
    return x + k @ resid, a @ p @ a.T + k @ np.diag(r_diag[z_rows]) @ k.T


@pytest.mark.parametrize(
    "present", [(1, 1, 1), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1)]
)
def test_update_matches_a_textbook_kalman_update(present):
    rng = np.random.default_rng(12)
    obs = DisturbanceObserver()
    obs.reset([0.1, 0.2, -1.0], [0.0, 0.1, 0.0], d_frd=[0.1, 0.0, 0.5])
    q = euler_to_quat(0.2, 0.1, -0.5)
    thr = 0.33
    for _ in range(30):  # build some correlations
        obs.step(DT, q, thr, Measurement(v_ned=rng.normal(0, 0.1, 3)))
    # predict alone, then compare the update of the next step
    x_pred = rk4_step(obs.state, DT, quat_to_rotmat(q), thr / HOVER * G)
    phi = transition(quat_to_rotmat(q), DT)
    p_pred = phi @ obs.covariance @ phi.T + np.diag(obs.config.q_diag)
    zp, zv, za = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) - [0, 0, G]
    z = Measurement(
        zp if present[0] else None, zv if present[1] else None, za if present[2] else None
    )
    rows = [3 * b + i for b in range(3) if present[b] for i in range(3)]
    zeta = np.concatenate([zp, zv, za])
    resid = (zeta - measurement(x_pred, thr / HOVER * G))[rows]
    x_ref, p_ref = _textbook_update(x_pred, p_pred, rows, resid, obs.config.r_diag)
    obs.step(DT, q, thr, z)
    assert obs.state == pytest.approx(x_ref, rel=1e-8, abs=1e-12)
    assert obs.covariance == pytest.approx(p_ref, rel=1e-6, abs=1e-15)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_covariance_stays_symmetric_positive_definite(seed):
    rng = np.random.default_rng(seed)
    obs = DisturbanceObserver()
    obs.reset(rng.normal(size=3), rng.normal(size=3))
    for _ in range(400):
        q = euler_to_quat(*rng.uniform(-math.pi, math.pi, 3))
        dt = float(rng.choice([DT, rng.uniform(1e-4, 0.3)]))
        mask = rng.random(3) < 0.6
        z = Measurement(
            rng.normal(0, 5, 3) if mask[0] else None,
            rng.normal(0, 2, 3) if mask[1] else None,
            rng.normal(0, 3, 3) - [0, 0, G] if mask[2] else None,
        )
        obs.step(dt, q, float(rng.uniform(0, 1)), z)
        p = obs.covariance
        assert np.array_equal(p, p.T)
        assert np.linalg.eigvalsh(p).min() > 0.0
        assert np.all(np.isfinite(obs.state))


def test_world_output_is_clamped_but_the_state_is_not():
    obs = DisturbanceObserver(ObserverConfig(d_limit_m_s2=4.0))
    obs.reset(np.zeros(3), np.zeros(3), d_frd=[6.0, -1.0, -5.0])
    q = euler_to_quat(0.0, 0.0, math.pi / 2)  # yaw 90 deg: FRD x is NED y
    est = obs.step(DT, q, HOVER, Measurement())
    assert est.d_frd == pytest.approx([6.0, -1.0, -5.0])
    assert est.d_ned == pytest.approx([1.0, 4.0, -4.0])
    assert est.d_saturated
    obs.reset(np.zeros(3), np.zeros(3), d_frd=[1.0, -1.0, 2.0])
    est = obs.step(DT, q, HOVER, Measurement())
    assert est.d_ned == pytest.approx(quat_to_rotmat(q) @ est.d_frd, abs=1e-12)
    assert not est.d_saturated


def test_reset_rejects_non_finite_state():
    obs = DisturbanceObserver()
    with pytest.raises(ObserverError):
        obs.reset([math.nan, 0, 0], np.zeros(3))
    with pytest.raises(ObserverError):
        obs.reset(np.zeros(3), np.zeros(2))


def test_default_covariances_are_the_papers():
    cfg = ObserverConfig()
    assert cfg.q_diag == pytest.approx([0.01**2 / 2] * 6 + [0.01**4.2] * 2 + [0.01**3.5])
    assert cfg.r_diag == pytest.approx([0.01**4] * 6 + [0.01**2 / 2] * 3)


class _DenseEkf:
    """The observer's filter written the textbook way: full matrices, explicit H, inv(S)."""

    def __init__(self, cfg: ObserverConfig, x0: np.ndarray) -> None:
        self.cfg = cfg
        self.x = x0.astype(float)
        self.p = np.diag([cfg.p0_var_m2] * 3 + [cfg.v0_var_m2_s2] * 3 + [cfg.d0_var_m2_s4] * 3)

    def step(self, dt: float, q: np.ndarray, thrust_norm: float, z: Measurement) -> None:
        cfg = self.cfg
        r = quat_to_rotmat(q)
        t_m = thrust_norm / cfg.hover_thrust_norm * G
        f = np.zeros((9, 9))
        f[0:3, 3:6] = np.eye(3)
        f[3:6, 6:9] = r
        # x' = F x + c, affine with F^3 = 0: the exact discretisation of the held inputs
        c = np.concatenate([np.zeros(3), r @ [0.0, 0.0, -t_m] + [0.0, 0.0, G], np.zeros(3)])
        phi = np.eye(9) + f * dt + f @ f * dt**2 / 2
        gamma = np.eye(9) * dt + f * dt**2 / 2 + f @ f * dt**3 / 6
        self.x = phi @ self.x + gamma @ c
        self.p = phi @ self.p @ phi.T + np.diag(cfg.q_diag) * (dt / cfg.dt_s)
        # (measured value, first state row, offset of h): h_a = d + (0, 0, -t_m)
        blocks = [(z.p_ned, 0, [0.0] * 3), (z.v_ned, 3, [0.0] * 3), (z.a_frd, 6, [0, 0, -t_m])]
        present = [(value, first, off) for value, first, off in blocks if value is not None]
        if present:
            rows = [first + i for _, first, _ in present for i in range(3)]
            h = np.eye(9)[rows]
            zeta = np.concatenate([np.asarray(value, dtype=float) for value, _, _ in present])
            offset = np.concatenate([off for _, _, off in present])
            r_mat = np.diag(cfg.r_diag[rows])
            s = h @ self.p @ h.T + r_mat
            k = self.p @ h.T @ np.linalg.inv(s)
            self.x = self.x + k @ (zeta - (h @ self.x + offset))
            a = np.eye(9) - k @ h
            self.p = a @ self.p @ a.T + k @ r_mat @ k.T
        self.p = (self.p + self.p.T) / 2


def _random_steps(rng: np.random.Generator, n: int, obs: DisturbanceObserver):
    """n valid (dt, q, thrust_norm, z) near the observer's own state, blocks dropped at random."""
    for _ in range(n):
        dt = DT if rng.random() < 0.7 else float(rng.uniform(1e-3, 0.1))
        q = euler_to_quat(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-math.pi, math.pi))
        thr = float(rng.uniform(0.1, 0.9))
        x = obs.state
        present = rng.random(3) < 0.7
        z = Measurement(
            x[0:3] + rng.normal(0, 0.01, 3) if present[0] else None,
            x[3:6] + rng.normal(0, 0.05, 3) if present[1] else None,
            x[6:9] - [0, 0, thr / HOVER * G] + rng.normal(0, 0.3, 3) if present[2] else None,
        )
        yield dt, q, thr, z


def test_step_matches_a_dense_textbook_ekf_over_random_steps():
    rng = np.random.default_rng(13)
    cfg = ObserverConfig()
    obs = DisturbanceObserver(cfg)
    x0 = np.concatenate([rng.normal(size=3), rng.normal(size=3), rng.normal(0, 0.5, 3)])
    obs.reset(x0[0:3], x0[3:6], d_frd=x0[6:9])
    ekf = _DenseEkf(cfg, x0)
    patterns = set()
    for dt, q, thr, z in _random_steps(rng, 400, obs):
        patterns.add(tuple(v is not None for v in (z.p_ned, z.v_ned, z.a_frd)))
        est = obs.step(dt, q, thr, z)
        ekf.step(dt, q, thr, z)
        assert est.rejected == ()
        assert obs.state == pytest.approx(ekf.x, rel=1e-10, abs=1e-12)
        # each covariance entry on the scale of its correlation: sigma_i sigma_j
        sd = np.sqrt(np.diag(ekf.p))
        assert np.all(np.abs(obs.covariance - ekf.p) <= 1e-11 * np.outer(sd, sd))
        assert np.array_equal(obs.covariance, obs.covariance.T)
        assert est.covariance_diag == pytest.approx(np.diag(ekf.p), rel=1e-11)
    assert len(patterns) == 8  # every combination of present blocks, the empty one included


def test_public_solve_fallback_gives_the_same_filter(monkeypatch):
    import sav_offboard.control.observer as observer_module

    default_solve = observer_module._solve_into
    if default_solve is observer_module._solve_public:
        pytest.skip("this numpy has no private LAPACK solve: the fallback is the default")

    def run_with(solve):
        monkeypatch.setattr(observer_module, "_solve_into", solve)
        rng = np.random.default_rng(14)
        obs = DisturbanceObserver()
        out = []
        for dt, q, thr, z in _random_steps(rng, 150, obs):
            obs.step(dt, q, thr, z)
            out.append((obs.state, obs.covariance))
        return out

    fast = run_with(default_solve)
    public = run_with(observer_module._solve_public)
    for (x_f, p_f), (x_p, p_p) in zip(fast, public, strict=True):
        assert x_f == pytest.approx(x_p, rel=1e-12, abs=1e-14)
        assert p_f == pytest.approx(p_p, rel=1e-10, abs=1e-18)


def test_the_default_clamp_is_the_thrust_margin():
    # hover at 0.62 of full thrust: full thrust cancels 0.6 g beyond the weight
    obs = DisturbanceObserver(ObserverConfig(hover_thrust_norm=0.62))
    obs.reset(np.zeros(3), np.zeros(3), d_frd=[0.0, 0.0, 9.0])
    est = obs.step(DT, euler_to_quat(0.0, 0.0, 0.0), 0.62, Measurement())
    assert est.d_ned[2] == pytest.approx(G / 0.62 - G)
    assert est.d_saturated


def test_with_the_drag_configured_d_is_the_disturbance_beyond_it():
    drag = (2.0, 1.5, 1.0)

    def d_of_t(t: float) -> np.ndarray:
        return D_CONST if t < 5.0 else D_CONST + np.array([0.0, 0.0, 0.5])

    flight = simulate(np.random.default_rng(6), 10.0, d_of_t, drag_frd_1_s=drag)
    late = (flight.t_s >= 2.0) & ((flight.t_s < 5.0) | (flight.t_s >= 7.0))
    with_drag = d_err(flight, run(flight, DisturbanceObserver(ObserverConfig(drag_frd_1_s=drag))))
    assert np.abs(with_drag[late]).max() < 0.1
    assert np.abs(with_drag[flight.t_s >= 7.0].mean(axis=0)).max() < 0.02
    # without it, the drag is part of the disturbance it reads
    without = d_err(flight, run(flight))
    assert np.abs(without[late]).max() > 0.2


def test_drag_zero_is_the_observer_without_drag():
    flight = simulate(np.random.default_rng(4), 3.0, lambda t: D_CONST)
    a = run(flight)
    b = run(flight, DisturbanceObserver(ObserverConfig(drag_frd_1_s=(0.0, 0.0, 0.0))))
    assert all(np.array_equal(x.d_frd, y.d_frd) for x, y in zip(a, b, strict=True))
