"""CasADi backend of the NMPC: multiple shooting, ``sqpmethod`` with one QP per step.

The OCP of :mod:`nmpc_model` is transcribed with SX symbols: decision vector
w = [x_0, u_0, x_1, u_1, ..., x_N], parameter vector [x0 (8), y_ref ((N+1) x 11),
stage parameters ((N+1) x 4)], dynamics as equality constraints
``x_{k+1} = RK4(x_k, u_k, p_k)`` and the initial state as ``x_0 = x0``. The Hessian is the
Gauss-Newton one (the cost's Hessian; constraint curvature dropped), as in the acados
backend, so that one ``sqpmethod`` iteration without line search is a real-time iteration.

:class:`CasadiRti` runs one QP per call, warm-started by the shifted previous solution,
with osqp by default. qrqp (CasADi's active-set solver) was about 20 % faster here, but on
a far climb (thrust saturated) it returned roll/pitch far outside their bounds while
reporting success; ``sqpmethod`` does not surface QP failures in its return status, so the
front's finite/bound checks are what guards this backend. :class:`CasadiIpopt` solves the
same OCP to convergence with IPOPT and is the reference the tests compare against. Both
evaluate through a CasADi function buffer over numpy arrays, so no DM conversion happens
per call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from sav_offboard.control.nmpc_model import (
    NP,
    NU,
    NX,
    NY,
    OcpSpec,
    rk4_symbolic,
    stage_cost_symbolic,
    symbolic_model,
    terminal_cost_symbolic,
)

QP_SOLVERS = ("osqp", "qrqp")
_OK_RETURN = ("Maximum_Iterations_Exceeded",)


@dataclass(frozen=True)
class _Transcription:
    nlp: dict[str, ca.SX]
    gn_hessian: ca.Function
    n_w: int
    n_g: int
    n_p: int


def transcribe(spec: OcpSpec) -> _Transcription:
    """The multiple-shooting NLP of the OCP and its Gauss-Newton Hessian function."""
    n = spec.horizon_steps
    dt = spec.stage_dt_s
    ode = symbolic_model(spec.model).ode()
    xs = [ca.SX.sym(f"x{k}", NX) for k in range(n + 1)]
    us = [ca.SX.sym(f"u{k}", NU) for k in range(n)]
    x0 = ca.SX.sym("x0", NX)
    y_ref = ca.SX.sym("y_ref", NY, n + 1)
    params = ca.SX.sym("params", NP, n + 1)
    sub_dt = dt / spec.rk4_steps

    w: list[ca.SX] = []
    g: list[ca.SX] = [xs[0] - x0]
    cost: Any = 0
    for k in range(n):
        w += [xs[k], us[k]]
        cost += dt * stage_cost_symbolic(xs[k], us[k], y_ref[:, k], spec.weights.stage)
        x_next = xs[k]
        for _ in range(spec.rk4_steps):
            x_next = rk4_symbolic(ode, x_next, us[k], params[:, k], sub_dt)
        g.append(xs[k + 1] - x_next)
    w.append(xs[n])
    cost += terminal_cost_symbolic(xs[n], y_ref[:NX, n], spec.weights.terminal)

    w_all, g_all = ca.vertcat(*w), ca.vertcat(*g)
    p_all = ca.vertcat(x0, ca.vec(y_ref), ca.vec(params))
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g_all.shape[0])
    hess, _ = ca.hessian(cost, w_all)
    gn = ca.Function(
        "sav_gn_hessian",
        [w_all, p_all, lam_f, lam_g],
        [ca.triu(lam_f * hess)],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )
    return _Transcription(
        nlp={"x": w_all, "p": p_all, "f": cost, "g": g_all},
        gn_hessian=gn,
        n_w=w_all.shape[0],
        n_g=g_all.shape[0],
        n_p=p_all.shape[0],
    )


class _BufferedNlp:
    """An nlpsol over fixed numpy arrays: fill the views, call :meth:`evaluate`."""

    def __init__(self, spec: OcpSpec, solver: ca.Function, tr: _Transcription) -> None:
        n = spec.horizon_steps
        self.spec = spec
        self._solver = solver
        # one spare input row at the end makes the decision vector a (N+1, NX+NU) grid
        self._guess = np.zeros((n + 1) * (NX + NU))
        self._sol = np.zeros((n + 1) * (NX + NU))
        self._pvec = np.zeros(tr.n_p)
        lbw = np.full((n + 1, NX + NU), -np.inf)
        ubw = np.full((n + 1, NX + NU), np.inf)
        lbw[:, NX:] = spec.u_lower
        ubw[:, NX:] = spec.u_upper
        self._lbw = lbw.ravel()[: tr.n_w].copy()
        self._ubw = ubw.ravel()[: tr.n_w].copy()
        self._lbg = np.zeros(tr.n_g)
        self._ubg = np.zeros(tr.n_g)
        self._lam_x0 = np.zeros(tr.n_w)
        self._lam_g0 = np.zeros(tr.n_g)
        self._f = np.zeros(1)
        self._g = np.zeros(tr.n_g)
        self._lam_x = np.zeros(tr.n_w)
        self._lam_g = np.zeros(tr.n_g)
        self._lam_p = np.zeros(tr.n_p)

        self.x0 = self._pvec[:NX]
        self.y_ref = self._pvec[NX : NX + (n + 1) * NY].reshape(n + 1, NY)
        self.params = self._pvec[NX + (n + 1) * NY :].reshape(n + 1, NP)
        self.u_init = np.zeros(NU)
        sol = self._sol.reshape(n + 1, NX + NU)
        self._sol_grid = sol
        self._guess_grid = self._guess.reshape(n + 1, NX + NU)
        self.x_traj = sol[:, :NX]
        self.u_traj = sol[:n, NX:]
        self.u0 = sol[0, NX:]

        self._buf, self._eval = solver.buffer()
        ins = [
            self._guess[: tr.n_w],
            self._pvec,
            self._lbw,
            self._ubw,
            self._lbg,
            self._ubg,
            self._lam_x0,
            self._lam_g0,
        ]
        outs = [self._sol[: tr.n_w], self._f, self._g, self._lam_x, self._lam_g, self._lam_p]
        # the binding takes (index, memoryview) and reads the size from the view; the
        # stubs list the C++ signature with an explicit size
        for i, a in enumerate(ins):
            self._buf.set_arg(i, a.data)  # type: ignore[call-arg]
        for i, a in enumerate(outs):
            self._buf.set_res(i, a.data)  # type: ignore[call-arg]

    def init_guess(self) -> None:
        """Guess x0 at every node and u_init at every stage, multipliers zero."""
        self._guess_grid[:, :NX] = self.x0
        self._guess_grid[:, NX:] = self.u_init
        self._lam_x0[:] = 0.0
        self._lam_g0[:] = 0.0

    def shift_guess(self, fraction: float) -> None:
        """Guess = previous solution moved forward by ``fraction`` of a stage; last duplicated."""
        sol = self._sol_grid
        sol[-1, NX:] = sol[-2, NX:]
        np.subtract(sol[1:], sol[:-1], out=self._guess_grid[:-1])
        self._guess_grid[:-1] *= fraction
        self._guess_grid[:-1] += sol[:-1]
        self._guess_grid[-1] = sol[-1]
        self._guess_grid[0, :NX] = self.x0
        self._lam_x0[:] = self._lam_x
        self._lam_g0[:] = self._lam_g

    def evaluate(self) -> dict[str, Any]:
        """Run the solver on the buffers; return its statistics."""
        self._eval()
        stats: dict[str, Any] = self._buf.stats()
        return stats


class CasadiRti:
    """Real-time iteration with CasADi: ``sqpmethod``, ``max_iter`` QPs per call (1: RTI)."""

    name = "casadi"

    def __init__(self, spec: OcpSpec, qp_solver: str = "osqp", max_iter: int = 1) -> None:
        if qp_solver not in QP_SOLVERS:
            raise ValueError(f"qp_solver must be one of {QP_SOLVERS}, got {qp_solver!r}")
        tr = transcribe(spec)
        if qp_solver == "osqp":
            qp_opts: dict[str, Any] = {
                "osqp": {
                    "verbose": False,
                    "eps_abs": 1e-6,
                    "eps_rel": 1e-6,
                    "polish": False,
                    "max_iter": 4000,
                },
                "warm_start_primal": True,
                "warm_start_dual": True,
            }
        else:
            qp_opts = {"print_iter": False, "print_header": False, "print_info": False}
        qp_opts.update({"error_on_fail": False, "print_time": False})
        solver = ca.nlpsol(
            "sav_rti",
            "sqpmethod",
            tr.nlp,
            {
                "qpsol": qp_solver,
                "qpsol_options": qp_opts,
                "hess_lag": tr.gn_hessian,
                "max_iter": max_iter,
                "max_iter_ls": 0,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "print_time": False,
                "error_on_fail": False,
            },
        )
        self.qp_solver = qp_solver
        self.spec = spec
        self._nlp = _BufferedNlp(spec, solver, tr)
        self.x0, self.y_ref, self.params = self._nlp.x0, self._nlp.y_ref, self._nlp.params
        self.u_init = self._nlp.u_init
        self.u0, self.x_traj, self.u_traj = self._nlp.u0, self._nlp.x_traj, self._nlp.u_traj
        self._needs_init = True

    def step(self, shift_fraction: float) -> tuple[bool, str]:
        """One SQP iteration from the shifted warm start (see AcadosRti.step)."""
        if self._needs_init:
            self._nlp.init_guess()
        else:
            self._nlp.shift_guess(shift_fraction)
        stats = self._nlp.evaluate()
        self._needs_init = False
        status = str(stats.get("return_status", "unknown"))
        if stats.get("success", False) or status in _OK_RETURN:
            return True, ""
        return False, f"casadi sqpmethod/{self.qp_solver}: {status}"

    def reset(self) -> None:
        """Forget the iterate; the next step starts from x0 and u_init."""
        self._needs_init = True


class CasadiIpopt:
    """The same OCP solved to convergence by IPOPT (reference for tests), cold or warm."""

    name = "ipopt"

    def __init__(self, spec: OcpSpec, tol: float = 1e-10) -> None:
        tr = transcribe(spec)
        solver = ca.nlpsol(
            "sav_ipopt",
            "ipopt",
            tr.nlp,
            {
                "ipopt": {"tol": tol, "print_level": 0, "sb": "yes", "max_iter": 500},
                "print_time": False,
                "error_on_fail": False,
            },
        )
        self.spec = spec
        self._nlp = _BufferedNlp(spec, solver, tr)
        self.x0, self.y_ref, self.params = self._nlp.x0, self._nlp.y_ref, self._nlp.params
        self.u_init = self._nlp.u_init
        self.u0, self.x_traj, self.u_traj = self._nlp.u0, self._nlp.x_traj, self._nlp.u_traj

    def solve(self) -> tuple[bool, str]:
        """Solve from x0 everywhere / u_init; returns (converged, IPOPT return status)."""
        self._nlp.init_guess()
        stats = self._nlp.evaluate()
        return bool(stats.get("success", False)), str(stats.get("return_status", ""))
