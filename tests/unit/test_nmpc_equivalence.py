"""Both backends solve the same OCP: their real-time iterations agree step by step, and
iterated to convergence on one problem they reach the IPOPT optimum of the same NLP.

Tolerances: converged first input and whole trajectories within 1e-5 (rad, m/s^2, m,
m/s) of IPOPT (tol 1e-10); single RTI steps from the same warm start within 1e-4 of each
other (the QP solvers' own tolerances, about 1e-6, dominate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sav_offboard.config.control import NmpcConfig
from sav_offboard.control.nmpc import Nmpc
from sav_offboard.control.nmpc_casadi import CasadiIpopt
from sav_offboard.control.nmpc_model import ModelParams, rk4_np
from sav_offboard.control.reference import Circle
from sav_offboard.control.types import VehicleState
from sav_offboard.frames import euler_to_quat

CONVERGED_TOL = 1e-5
RTI_TOL = 1e-4


@pytest.fixture(scope="module")
def controllers() -> dict[str, Nmpc]:
    return {"acados": Nmpc(None, "acados"), "casadi-osqp": Nmpc(None, "casadi"),
            "casadi-qrqp": Nmpc(None, "casadi", qp_solver="qrqp")}


def _problem() -> tuple[VehicleState, object, np.ndarray]:
    """Off the circle, moving, tilted, yawed, with a disturbance; pitch hits its bound."""
    state = VehicleState(np.array([1.0, -1.0, -0.5]), np.array([0.5, 0.2, 0.1]),
                         euler_to_quat(0.05, -0.05, 0.3))
    ref = Circle((0.0, 0.0, 0.0), 1.8, 2.0, altitude_m=1.0, yaw_rad=0.3)
    return state, ref.horizon(4.0, 21, 0.05), np.array([0.2, -0.1, 0.8])


def test_converged_rti_matches_ipopt(controllers: dict[str, Nmpc]) -> None:
    state, horizon, d_ned = _problem()
    ipopt = CasadiIpopt(controllers["acados"].spec)
    for name, nmpc in controllers.items():
        nmpc.reset()
        assert nmpc.prepare(state, horizon, d_ned) == ""
        # no shift: each call is one more Gauss-Newton SQP iteration on the same problem
        for _ in range(30):
            ok, detail = nmpc.backend.step(0.0)
            assert ok, f"{name}: {detail}"
    ref = controllers["acados"].backend
    ipopt.x0[:], ipopt.y_ref[:], ipopt.params[:] = ref.x0, ref.y_ref, ref.params
    ipopt.u_init[:] = ref.u_init
    converged, status = ipopt.solve()
    assert converged, status
    # the problem is a real test of the bounds: pitch is at its 45 degree limit
    assert ipopt.u0[1] == pytest.approx(math.radians(45.0), abs=1e-7)
    for name, nmpc in controllers.items():
        b = nmpc.backend
        np.testing.assert_allclose(b.u0, ipopt.u0, atol=CONVERGED_TOL, err_msg=name)
        np.testing.assert_allclose(b.u_traj, ipopt.u_traj, atol=CONVERGED_TOL, err_msg=name)
        np.testing.assert_allclose(b.x_traj, ipopt.x_traj, atol=CONVERGED_TOL, err_msg=name)


def test_single_rti_steps_agree_between_backends(controllers: dict[str, Nmpc]) -> None:
    state, horizon, d_ned = _problem()
    for nmpc in controllers.values():
        nmpc.reset()
    for _ in range(3):
        for nmpc in controllers.values():
            assert nmpc.prepare(state, horizon, d_ned) == ""
            assert nmpc.backend.step(0.2)[0]
        u_acados = controllers["acados"].backend.u_traj
        for name in ("casadi-osqp", "casadi-qrqp"):
            np.testing.assert_allclose(controllers[name].backend.u_traj, u_acados,
                                       atol=RTI_TOL, err_msg=name)


def test_commands_of_both_backends_agree_in_closed_loop(controllers: dict[str, Nmpc]) -> None:
    """One plant flown by the acados commands; the CasADi controller sees the same states
    (and its own warm start) and must command the same within RTI_TOL at every step."""
    ref = Circle((0.0, 0.0, 0.0), 1.8, 2.0, altitude_m=1.0)
    a, c = controllers["acados"], controllers["casadi-osqp"]
    a.reset()
    c.reset()
    model = ModelParams()
    x = np.zeros(8)
    x[0:3] = ref.sample(0.0).p_ned
    for k in range(300):
        state = VehicleState(x[0:3].copy(), x[3:6].copy(), euler_to_quat(x[6], x[7], 0.0))
        horizon = ref.horizon(k * 0.01, 21, 0.05)
        cmd_a, cmd_c = a.solve(state, horizon), c.solve(state, horizon)
        assert cmd_a.ok and cmd_c.ok
        for field in ("roll_rad", "pitch_rad", "yaw_rad", "thrust_acc_m_s2", "thrust_norm"):
            assert getattr(cmd_a, field) == pytest.approx(getattr(cmd_c, field), abs=RTI_TOL)
        u = np.array([cmd_a.roll_rad, cmd_a.pitch_rad, cmd_a.thrust_acc_m_s2])
        x = rk4_np(x, u, np.zeros(4), 0.01, model)


@pytest.mark.parametrize("name", ["acados", "casadi-qrqp", "casadi-osqp"])
def test_shifted_warm_start_keeps_rti_near_the_optimum(controllers: dict[str, Nmpc],
                                                       name: str) -> None:
    """One iteration per 10 ms step stays within 2e-4 of the converged optimum on the
    circle because the warm start is the previous solution moved forward by 10 ms (an
    unshifted warm start is 5e-4 off here, a whole-stage shift 3e-3)."""
    nmpc = controllers[name]
    nmpc.reset()
    ipopt = CasadiIpopt(nmpc.spec)
    ref = Circle((0.0, 0.0, 0.0), 1.8, 2.0, altitude_m=1.0)
    model = ModelParams()
    x = np.zeros(8)
    x[0:3] = ref.sample(0.0).p_ned
    gaps = []
    for k in range(400):
        state = VehicleState(x[0:3].copy(), x[3:6].copy(), euler_to_quat(x[6], x[7], 0.0))
        cmd = nmpc.solve(state, ref.horizon(k * 0.01, 21, 0.05))
        assert cmd.ok
        if k % 20 == 5:
            b = nmpc.backend
            ipopt.x0[:], ipopt.y_ref[:], ipopt.params[:] = b.x0, b.y_ref, b.params
            ipopt.u_init[:] = b.u_init
            assert ipopt.solve()[0]
            gaps.append(float(np.abs(b.u0 - ipopt.u0).max()))
        u = np.array([cmd.roll_rad, cmd.pitch_rad, cmd.thrust_acc_m_s2])
        x = rk4_np(x, u, np.zeros(4), 0.01, model)
    assert max(gaps) < 2e-4, gaps


def test_with_drag_both_backends_reach_the_ipopt_optimum_of_their_own_problem(
    controllers: dict[str, Nmpc],
) -> None:
    """The drag term is compiled into the acados solver: another library than the
    paper's model, and both backends converge to the IPOPT optimum of the drag OCP."""
    config = NmpcConfig(drag_frd_1_s=(0.5, 0.6, 0.9))
    drag = {"acados": Nmpc(config, "acados"), "casadi-osqp": Nmpc(config, "casadi")}
    assert drag["acados"].backend.library_path != controllers["acados"].backend.library_path
    state, horizon, d_ned = _problem()
    for name, nmpc in drag.items():
        assert nmpc.prepare(state, horizon, d_ned) == ""
        for _ in range(30):
            ok, detail = nmpc.backend.step(0.0)
            assert ok, f"{name}: {detail}"
    ref = drag["acados"].backend
    ipopt = CasadiIpopt(drag["acados"].spec)
    ipopt.x0[:], ipopt.y_ref[:], ipopt.params[:] = ref.x0, ref.y_ref, ref.params
    ipopt.u_init[:] = ref.u_init
    converged, status = ipopt.solve()
    assert converged, status
    for name, nmpc in drag.items():
        np.testing.assert_allclose(nmpc.backend.u_traj, ipopt.u_traj, atol=CONVERGED_TOL,
                                   err_msg=name)
    # and the drag changes the answer: the paper's model would fly another first input
    plain = controllers["acados"]
    plain.reset()
    assert plain.prepare(state, horizon, d_ned) == ""
    for _ in range(30):
        assert plain.backend.step(0.0)[0]
    assert np.abs(plain.backend.u0 - ref.u0).max() > 0.01
