"""The NMPC prediction model: signs of the NED/FRD dynamics, the CasADi/numpy twins, and
the attitude/thrust feed-forward."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sav_offboard.control.nmpc_model import (
    CostWeights,
    ModelParams,
    OcpSpec,
    continuous_dynamics,
    dynamics_np,
    feedforward,
    rk4_np,
    rk4_symbolic,
    symbolic_model,
)
from sav_offboard.frames import GRAVITY_M_S2 as G

MODEL = ModelParams()
WEIGHTS = CostWeights.from_diagonals(np.ones(8), np.ones(8), np.ones(3))


def _dv(roll: float, pitch: float, yaw: float, thrust: float,
        d_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.array([0, 0, 0, 0, 0, 0, roll, pitch], dtype=float)
    u = np.array([roll, pitch, thrust])
    return dynamics_np(x, u, np.array([yaw, *d_ned]), MODEL)[3:6]


def test_hover_is_an_equilibrium() -> None:
    np.testing.assert_allclose(_dv(0.0, 0.0, 0.3, G), 0.0, atol=1e-12)


def test_tilt_signs_in_ned_frd() -> None:
    # roll right (positive) accelerates east; pitch nose-up (positive) accelerates south
    assert _dv(0.2, 0.0, 0.0, G)[1] > 0.5
    assert _dv(0.0, 0.2, 0.0, G)[0] < -0.5
    # heading east (yaw 90 deg): nose-up now accelerates west
    dv = _dv(0.0, 0.2, math.pi / 2, G)
    assert dv[1] < -0.5 and abs(dv[0]) < 1e-12
    # thrust above hover climbs (negative z in NED)
    assert _dv(0.0, 0.0, 0.0, G + 1.0)[2] == pytest.approx(-1.0)


def test_disturbance_adds_to_the_acceleration() -> None:
    np.testing.assert_allclose(_dv(0.0, 0.0, 0.0, G, (0.1, -0.2, 0.5)), [0.1, -0.2, 0.5],
                               atol=1e-12)


def test_attitude_is_first_order() -> None:
    x = np.zeros(8)
    u = np.array([0.3, -0.2, G])
    dx = dynamics_np(x, u, np.zeros(4), MODEL)
    assert dx[6] == pytest.approx(0.3 / 0.152)
    assert dx[7] == pytest.approx(-0.2 / 0.141)


def test_casadi_and_numpy_models_agree() -> None:
    rng = np.random.default_rng(7)
    sym = symbolic_model(MODEL)
    ode = sym.ode()
    xs, us, ps = ca.SX.sym("x", 8), ca.SX.sym("u", 3), ca.SX.sym("p", 4)
    step = ca.Function("step", [xs, us, ps], [rk4_symbolic(ode, xs, us, ps, 0.05)])
    for _ in range(20):
        x = rng.uniform(-1, 1, 8)
        u = np.array([*rng.uniform(-0.7, 0.7, 2), rng.uniform(0, 20)])
        p = rng.uniform(-2, 2, 4)
        f_ca = np.asarray(ode(x, u, p)).ravel()
        np.testing.assert_allclose(f_ca, dynamics_np(x, u, p, MODEL), rtol=1e-12, atol=1e-12)
        direct = np.asarray(continuous_dynamics(ca.DM(x), ca.DM(u), ca.DM(p), MODEL)).ravel()
        np.testing.assert_allclose(direct, f_ca, atol=1e-12)
        np.testing.assert_allclose(np.asarray(step(x, u, p)).ravel(),
                                   rk4_np(x, u, p, 0.05, MODEL), rtol=1e-12, atol=1e-12)


def test_feedforward_realises_the_reference_acceleration() -> None:
    rng = np.random.default_rng(3)
    a_ned = rng.uniform(-3, 3, (50, 3))
    yaw = rng.uniform(-math.pi, math.pi, 50)
    d_ned = np.array([0.3, -0.4, 1.2])
    roll, pitch, thrust = feedforward(a_ned, yaw, d_ned, math.radians(60), 0.0, 30.0)
    for k in range(50):
        dv = _dv(roll[k], pitch[k], yaw[k], thrust[k], tuple(d_ned))
        np.testing.assert_allclose(dv, a_ned[k], atol=1e-9)


def test_feedforward_is_clipped_to_the_limits() -> None:
    a_ned = np.array([[30.0, 0.0, 0.0], [0.0, -30.0, 0.0], [0.0, 0.0, -40.0],
                      [0.0, 0.0, G]])  # the last is free fall: no thrust axis
    roll, pitch, thrust = feedforward(a_ned, np.zeros(4), np.zeros(3), math.radians(45),
                                      0.0, 20.0)
    assert np.all(np.abs(roll) <= math.radians(45) + 1e-12)
    assert np.all(np.abs(pitch) <= math.radians(45) + 1e-12)
    assert pitch[0] == pytest.approx(-math.radians(45))
    assert roll[1] == pytest.approx(-math.radians(45))
    assert thrust[2] == pytest.approx(20.0)
    assert (roll[3], pitch[3], thrust[3]) == (0.0, 0.0, 0.0)


def test_weights_from_config_order() -> None:
    w = CostWeights.from_diagonals(range(1, 9), range(11, 19), (20.0, 30.0, 40.0))
    # config input order is (thrust, roll_cmd, pitch_cmd); the model's is (roll, pitch, thrust)
    np.testing.assert_array_equal(w.stage, [1, 2, 3, 4, 5, 6, 7, 8, 30, 40, 20])
    assert w.W.shape == (11, 11) and w.W_e.shape == (8, 8)
    np.testing.assert_array_equal(np.diag(w.W_e), range(11, 19))


DRAG = ModelParams(drag_frd_1_s=(0.4, 0.5, 0.9))


def test_without_drag_the_model_is_the_papers() -> None:
    # zeros leave the term out of the expression: the default solver is the paper's
    assert str(symbolic_model(ModelParams(drag_frd_1_s=(0.0, 0.0, 0.0))).f_expl) == str(
        symbolic_model(MODEL).f_expl)
    assert "drag" not in OcpSpec(20, 0.05, MODEL, WEIGHTS, 0.7, 0.0, 20.0).digest_fields()
    assert "drag" in OcpSpec(20, 0.05, DRAG, WEIGHTS, 0.7, 0.0, 20.0).digest_fields()


def test_drag_opposes_the_velocity_per_body_axis() -> None:
    v = np.array([2.0, -1.0, 0.5])
    x = np.array([0, 0, 0, *v, 0.0, 0.0])
    u = np.array([0.0, 0.0, G])
    # level at yaw 0: FRD axes are NED's, so each axis is slowed by its own coefficient
    dv = dynamics_np(x, u, np.zeros(4), DRAG)[3:6]
    np.testing.assert_allclose(dv, -np.array(DRAG.drag_frd_1_s) * v, atol=1e-12)
    # heading east (yaw 90 deg): the north velocity is along the body's left-right axis
    x_n = np.array([0, 0, 0, 2.0, 0.0, 0.0, 0.0, 0.0])
    dv = dynamics_np(x_n, u, np.array([math.pi / 2, 0, 0, 0]), DRAG)[3:6]
    np.testing.assert_allclose(dv, [-0.5 * 2.0, 0.0, 0.0], atol=1e-12)
    # the same drag on every axis does not depend on the attitude
    iso = ModelParams(drag_frd_1_s=(0.8, 0.8, 0.8))
    x_t = np.array([0, 0, 0, *v, 0.3, -0.2])
    tilted = dynamics_np(x_t, np.array([0.3, -0.2, 0.0]), np.array([1.0, 0, 0, 0]), iso)[3:6]
    np.testing.assert_allclose(tilted, -0.8 * v + [0.0, 0.0, G], atol=1e-12)


def test_casadi_and_numpy_models_agree_with_drag() -> None:
    rng = np.random.default_rng(11)
    ode = symbolic_model(DRAG).ode()
    for _ in range(20):
        x = rng.uniform(-1, 1, 8) * [1, 1, 1, 3, 3, 3, 0.6, 0.6]
        u = np.array([*rng.uniform(-0.7, 0.7, 2), rng.uniform(0, 20)])
        p = rng.uniform(-2, 2, 4)
        np.testing.assert_allclose(np.asarray(ode(x, u, p)).ravel(), dynamics_np(x, u, p, DRAG),
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("drag", [(0.8, 0.8, 0.8), (0.4, 0.5, 0.9)])
def test_feedforward_with_drag_is_an_equilibrium_at_the_reference_velocity(
        drag: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(5)
    model = ModelParams(drag_frd_1_s=drag)
    a_ned = rng.uniform(-3, 3, (40, 3))
    v_ned = rng.uniform(-2.5, 2.5, (40, 3))
    yaw = rng.uniform(-math.pi, math.pi, 40)
    d_ned = np.array([0.3, -0.4, 1.2])
    roll, pitch, thrust = feedforward(a_ned, yaw, d_ned, math.radians(60), 0.0, 30.0,
                                      v_ned=v_ned, drag_frd_1_s=drag)
    # equal coefficients: exact; otherwise the fixed point from level is within 1e-4 m/s^2
    tol = 1e-9 if len(set(drag)) == 1 else 1e-4
    for k in range(40):
        x = np.array([0, 0, 0, *v_ned[k], roll[k], pitch[k]])
        u = np.array([roll[k], pitch[k], thrust[k]])
        dv = dynamics_np(x, u, np.array([yaw[k], *d_ned]), model)[3:6]
        np.testing.assert_allclose(dv, a_ned[k], atol=tol)
